"""PathRL's semi-discrete action: a cubic Bézier path in front of the robot.

The paper (PathRL, Method, "Action Space") fits the path by a Bézier curve through the
robot's current position ``P0 = (0, 0)`` and ``n = 3`` control points at fixed longitudinal
coordinates ``l_i = i * d`` (``d = 0.4/3`` m) in the robot frame (x forward, y left); the
policy chooses only their lateral offsets ``h_i = a_i * h_max`` with ``a in [-1, 1]^3``::

    B(t) = (1-t)^3 P0 + 3 (1-t)^2 t P1 + 3 (1-t) t^2 P2 + t^3 P3,   t in [0, 1]

Because the longitudinal coordinates are equally spaced, ``x(t) = 3 d t`` is linear, so
``B' = (3d, y')``, ``B'' = (0, y'')`` and the curvature is
``k(t) = |B' x B''| / |B'|^3 = 3 d |y''(t)| / (9 d^2 + y'(t)^2)^(3/2)``.

Choice of ``h_max`` (the paper's footnote: "Dynamic constraints (acceleration, curvature) are
satisfied by forcibly limiting planning parameters within reasonable ranges"). The path is
for the rear-axle reference point, whose largest curvature is ``tan(max_steer) / wheelbase``
= tan(0.785) / 0.2 = 5.0 1/m for the default :class:`navkit.robot.RobotConfig`. We require
*every* path in the action box to satisfy ``max_t k(t) <= 5``. :func:`box_max_curvature`
evaluates the worst case over the box (dense grid over actions and ``t`` then local
refinement); it is monotone in ``h_max`` (nested boxes) and :func:`feasible_h_max` bisects
on it: the bound is ``h_max* = 0.0548`` m (worst action ``(-1, 1, 1)``, peak at ``t = 0``).
We use ``H_MAX = 0.054`` m, 1.5 % below it (worst case 4.94 1/m). ``tests/test_bezier.py``
checks the bound on a dense action sample plus the box vertices and that ``h_max = 0.056``
already violates it.

Second-difference action map (``action_map="second_difference"``). The box above is a
small part of the feasible set: it caps the turn of one path at about 39 degrees, so an
obstacle that appears straight ahead at 0.5 m is hard to miss at 0.6 m/s. Since
``y''(t) = 6 [(1-t) s1 + t s2]`` is linear in ``t`` with the second differences
``s1 = h2 - 2 h1`` and ``s2 = h3 - 2 h2 + h1`` of the lateral offsets (``h0 = 0``), and the
denominator is at least ``(3d)^3``, every path satisfies
``max_t k(t) <= 18 d max(|s1|, |s2|) / (27 d^3) = 2 s_max / (3 d^2)`` whatever ``h1``. The
map ``h1 = a1 h_max``, ``s1 = a2 s_max``, ``s2 = a3 s_max`` (a parallelotope in ``h``, still
three lateral offsets and still odd, so mirroring an action mirrors the path) is therefore
feasible with ``S_MAX = 0.13`` m: ``2 * 0.13 / (3 d^2) = 4.875 <= 5`` 1/m, the analytic bound
``tests/test_bezier.py`` checks. It reaches ``h3 = 0.55`` m and an end heading of 67 degrees,
with ``h1`` (the start tangent, as in the box) kept within ``h_max``.

Steering-relative action map (``action_map="steering_relative"``). With the two
maps above a path's start curvature ``k(0) = (2/3) d s1 / (d^2 + h1^2)^(3/2)`` and its start
tangent depend on the action alone, so every hand-over from one path to the next can jump the
steering: in the shipped model 42 % of the summed steering change happened at the hand-over
step (mean jump 0.13 rad against 0.03 within a path). This map makes the path continue the
robot's current front-wheel angle ``delta`` (curvature ``k_now = tan(delta) / L``)::

    h1 = a1 h1_rel                                      (a small start-tangent offset)
    s1 = clip(1.5 (d^2 + h1^2)^(3/2) / d * (k_now + a2 k_jump), -s_max, s_max)
    s2 = clip(s1 + 2 a3 s_max, -s_max, s_max)

so ``a2 = 0`` starts the path exactly at the current curvature (``k(0) = k_now`` while it
is within the bound) and ``a2 = +-1`` allows a jump of ``k_jump`` [1/m]; ``a3`` sets the
end curvature anywhere in the feasible range (``a3 = 0`` keeps the start curvature: about
an arc). Since ``|s1|, |s2| <= s_max``, the ``second_difference`` bound
``2 s_max / (3 d^2)`` holds for every action and steering (tested). It is odd in
``(a, k_now)`` jointly, so the mirror augmentation negates the steering observation too.

Rewards (paper, "Reward Function"): ``r_curvature = -eps1 * sum_{i=0..N} k(i/N)`` with
``N = 100`` and ``eps1 = 0.4``; ``r_straight = eps2 * (L_min - L)`` with ``eps2 = 200`` and
``L_min = 3 d = 0.4`` m the length of the straight path (the shortest path in the box); the
length ``L`` is measured by dense sampling (:data:`LENGTH_SAMPLES` chords).
"""

from __future__ import annotations

import itertools
import math
from typing import Literal

import numpy as np
from scipy.optimize import minimize

from navkit.config import ConfigError
from navkit.geometry import FloatArray

D_LONG: float = 0.4 / 3.0
"""Longitudinal spacing ``d`` [m] of the control points (the paper's value)."""
N_CTRL: int = 3
"""Number of policy-chosen control points (``n``)."""
H_MAX: float = 0.054
"""Lateral range ``h_max`` [m] of the control points: every path in the action box has
curvature <= 5 1/m (the default robot's limit); see the module docstring."""
S_MAX: float = 0.13
"""Second-difference range ``s_max`` [m] of the ``second_difference`` action map: every path
has curvature <= ``2 s_max / (3 d^2)`` = 4.875 1/m; see the module docstring."""
H1_REL: float = 0.01
"""Range [m] of the first lateral offset in the ``steering_relative`` map (a start-tangent
offset of at most 4.3 degrees)."""
K_JUMP: float = 0.75
"""Largest start-curvature change [1/m] against the current steering in the
``steering_relative`` map (a front-wheel angle change of about 0.15 rad at L = 0.2 m)."""
ACTION_MAPS: tuple[str, ...] = ("box", "second_difference", "steering_relative")
"""Known maps from the normalised action to the lateral offsets."""
ActionMap = Literal["box", "second_difference", "steering_relative"]
N_CURVATURE: int = 100
"""``N``: the curvature sum runs over ``t = i / N``, ``i = 0..N``."""
LENGTH_SAMPLES: int = 1000
"""Chords used to measure the path length."""


def _check_action(action: FloatArray) -> FloatArray:
    a = np.asarray(action, dtype=float)
    if a.shape[-1:] != (N_CTRL,):
        raise ConfigError(f"action: expected {N_CTRL} values, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise ConfigError(f"action: must be finite, got {a}")
    return a


def lateral_offsets(
    a: FloatArray,
    h_max: float = H_MAX,
    action_map: str = "box",
    s_max: float = S_MAX,
    kappa_now: float = 0.0,
    h1_rel: float = H1_REL,
    k_jump: float = K_JUMP,
    d: float = D_LONG,
) -> FloatArray:
    """Lateral offsets ``(h1, h2, h3)`` [m] of a clipped action under ``action_map``;
    ``kappa_now`` [1/m] (signed, the robot's current path curvature), ``h1_rel`` [m] and
    ``k_jump`` [1/m] only matter to ``steering_relative``."""
    if action_map == "box":
        return a * h_max
    if action_map in ("second_difference", "steering_relative"):
        if action_map == "second_difference":
            h1 = a[0] * h_max
            s1, s2 = a[1] * s_max, a[2] * s_max
        else:
            h1 = a[0] * h1_rel
            c = (d * d + h1 * h1) ** 1.5 / d
            s1 = min(max(1.5 * c * (kappa_now + a[1] * k_jump), -s_max), s_max)
            s2 = min(max(s1 + 2.0 * a[2] * s_max, -s_max), s_max)
        h2 = 2.0 * h1 + s1
        h3 = 2.0 * h2 - h1 + s2
        return np.array([h1, h2, h3])
    raise ConfigError(f"action_map: unknown {action_map!r}; known: {list(ACTION_MAPS)}")


def control_points(
    action: FloatArray,
    h_max: float = H_MAX,
    d: float = D_LONG,
    action_map: str = "box",
    s_max: float = S_MAX,
    kappa_now: float = 0.0,
    h1_rel: float = H1_REL,
    k_jump: float = K_JUMP,
) -> FloatArray:
    """The four Bézier control points ``(4, 2)`` [m] in the robot frame for ``action``
    (``kappa_now`` [1/m]: the robot's current curvature, for ``steering_relative``).

    The action is clipped to ``[-1, 1]`` (SAC's squashed output already is)."""
    a = np.clip(_check_action(action), -1.0, 1.0)
    if not math.isfinite(kappa_now):
        raise ConfigError(f"kappa_now: must be finite, got {kappa_now}")
    pts = np.zeros((N_CTRL + 1, 2))
    pts[1:, 0] = d * np.arange(1, N_CTRL + 1)
    pts[1:, 1] = lateral_offsets(a, h_max, action_map, s_max, kappa_now, h1_rel, k_jump, d)
    return pts


def evaluate(ctrl: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``B(t)``, ``B'(t)``, ``B''(t)`` as ``(len(t), 2)`` arrays for control points ``ctrl``."""
    t = np.asarray(t, dtype=float)[:, None]
    p0, p1, p2, p3 = (np.asarray(ctrl, dtype=float)[i] for i in range(4))
    u = 1.0 - t
    b = u**3 * p0 + 3 * u**2 * t * p1 + 3 * u * t**2 * p2 + t**3 * p3
    db = 3 * u**2 * (p1 - p0) + 6 * u * t * (p2 - p1) + 3 * t**2 * (p3 - p2)
    ddb = 6 * u * (p2 - 2 * p1 + p0) + 6 * t * (p3 - 2 * p2 + p1)
    return b, db, ddb


def curvature(ctrl: FloatArray, t: FloatArray) -> FloatArray:
    """Unsigned curvature ``k(t) = |B' x B''| / |B'|^3`` [1/m]."""
    _, db, ddb = evaluate(ctrl, t)
    cross = db[:, 0] * ddb[:, 1] - db[:, 1] * ddb[:, 0]
    speed = np.hypot(db[:, 0], db[:, 1])
    return np.abs(cross) / np.maximum(speed, 1e-12) ** 3


def path_length(ctrl: FloatArray, samples: int = LENGTH_SAMPLES) -> float:
    """Arc length [m] by summing ``samples`` chords."""
    b, _, _ = evaluate(ctrl, np.linspace(0.0, 1.0, samples + 1))
    return float(np.hypot(*np.diff(b, axis=0).T).sum())


def curvature_reward(ctrl: FloatArray, eps1: float = 0.4, n: int = N_CURVATURE) -> float:
    """``r_curvature = -eps1 * sum_{i=0..n} k(i/n)`` (paper, eq. for r^curvature)."""
    return -eps1 * float(curvature(ctrl, np.linspace(0.0, 1.0, n + 1)).sum())


def straight_reward(ctrl: FloatArray, eps2: float = 200.0, l_min: float = 0.4) -> float:
    """``r_straight = eps2 * (L_min - L)`` (paper, eq. for r^straight); <= 0 in the box."""
    return eps2 * (l_min - path_length(ctrl))


def world_poses(ctrl: FloatArray, pose: FloatArray, samples: int = 41) -> FloatArray:
    """The path as world-frame poses ``(samples, 3)`` [m, m, rad] from robot ``pose``
    ``(x, y, theta)``: points at equal ``t`` steps, heading = tangent direction."""
    b, db, _ = evaluate(ctrl, np.linspace(0.0, 1.0, samples))
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    out = np.empty((samples, 3))
    out[:, 0] = x + c * b[:, 0] - s * b[:, 1]
    out[:, 1] = y + s * b[:, 0] + c * b[:, 1]
    out[:, 2] = th + np.arctan2(db[:, 1], db[:, 0])
    return out


def world_poses_batch(ctrls: FloatArray, pose: FloatArray, samples: int = 16) -> FloatArray:
    """:func:`world_poses` of ``K`` paths at once: control points ``(K, 4, 2)`` -> poses
    ``(K, samples, 3)`` (one Bernstein matrix product instead of K evaluations)."""
    t = np.linspace(0.0, 1.0, samples)[:, None]
    u = 1.0 - t
    basis = np.concatenate([u**3, 3 * u**2 * t, 3 * u * t**2, t**3], axis=1)  # (S, 4)
    dbasis = np.concatenate(
        [-3 * u**2, 3 * u**2 - 6 * u * t, 6 * u * t - 3 * t**2, 3 * t**2], axis=1
    )
    b = np.einsum("sj,kjd->ksd", basis, ctrls)
    db = np.einsum("sj,kjd->ksd", dbasis, ctrls)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    out = np.empty((*b.shape[:2], 3))
    out[..., 0] = x + c * b[..., 0] - s * b[..., 1]
    out[..., 1] = y + s * b[..., 0] + c * b[..., 1]
    out[..., 2] = th + np.arctan2(db[..., 1], db[..., 0])
    return out


def end_curvature(ctrls: FloatArray) -> FloatArray:
    """Signed curvature [1/m] at ``t = 1`` of each path ``(K, 4, 2)`` -> ``(K,)`` (positive
    turning left): ``B'(1) = 3 (p3 - p2)``, ``B''(1) = 6 (p3 - 2 p2 + p1)``."""
    db = 3.0 * (ctrls[:, 3] - ctrls[:, 2])
    ddb = 6.0 * (ctrls[:, 3] - 2.0 * ctrls[:, 2] + ctrls[:, 1])
    cross = db[:, 0] * ddb[:, 1] - db[:, 1] * ddb[:, 0]
    return np.asarray(cross / np.maximum(np.hypot(db[:, 0], db[:, 1]), 1e-12) ** 3)


def max_curvature(
    action: FloatArray,
    h_max: float = H_MAX,
    samples: int = 401,
    action_map: str = "box",
    kappa_now: float = 0.0,
) -> float:
    """Largest curvature [1/m] along the path of ``action`` (dense ``t`` grid)."""
    ctrl = control_points(action, h_max, action_map=action_map, kappa_now=kappa_now)
    return float(curvature(ctrl, np.linspace(0, 1, samples)).max())


def second_difference_bound(s_max: float = S_MAX, d: float = D_LONG) -> float:
    """Analytic curvature bound [1/m] of the ``second_difference`` map: ``2 s_max/(3 d^2)``."""
    return 2.0 * s_max / (3.0 * d * d)


def box_max_curvature(h_max: float, grid: int = 11) -> tuple[float, FloatArray]:
    """Worst-case curvature [1/m] over the whole action box ``[-1, 1]^3`` and its action.

    A ``grid^3`` lattice of actions (vertices included) is scanned on a dense ``t`` grid,
    then the best few are refined with bounded L-BFGS-B (a local optimisation)."""
    g = np.linspace(-1.0, 1.0, grid)
    cands = [(max_curvature(np.array(a), h_max), np.array(a)) for a in itertools.product(g, g, g)]
    cands.sort(key=lambda c: -c[0])
    best_k, best_a = cands[0]
    for _, a0 in cands[:5]:
        res = minimize(
            lambda a: -max_curvature(a, h_max, 2001),
            a0,
            method="L-BFGS-B",
            bounds=[(-1.0, 1.0)] * N_CTRL,
        )
        if -res.fun > best_k:
            best_k, best_a = float(-res.fun), np.asarray(res.x)
    return best_k, best_a


def feasible_h_max(k_limit: float, lo: float = 1e-3, hi: float = 0.5, tol: float = 1e-4) -> float:
    """Largest ``h_max`` [m] (within ``tol``) whose whole action box has curvature
    <= ``k_limit`` [1/m], by bisection on :func:`box_max_curvature`."""
    if k_limit <= 0:
        raise ConfigError(f"k_limit: must be positive, got {k_limit}")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if box_max_curvature(mid, grid=7)[0] <= k_limit:
            lo = mid
        else:
            hi = mid
    return lo
