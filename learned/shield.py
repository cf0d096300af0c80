"""A path shield for the ``pathrl`` planner (an option outside the paper's method).

PathRL's remaining static failures (docs/NOTES.md, *The path shield*) are paths the policy
plans into obstacles it can see: the footprint's clearance along the planned poses reaches 0
from a start 0.16-0.36 m clear, one to three options before the crash, while the follower
tracks the paths to within 5 mm. The shield checks each path before the follower gets it:

1. The policy's (deterministic) path, continued beyond its end along the arc of its end
   curvature for ``horizon`` [m] (what the follower drives toward when the next path comes
   late, and a proxy for "not pointed into a wall at the hand-over"), is kept if the
   footprint stays at least ``margin`` [m] from every observed static obstacle and wall along
   it (and, with ``shield_agents``, from the moving agents held where they are seen; off by
   default: among other robots that check made success worse, docs/NOTES.md).
2. Otherwise candidate actions are scored: ``samples`` draws from the policy's own squashed
   Gaussian (seeded per episode, so an episode is reproducible) plus the 3x3x3 grid of the
   action cube's corners, edge midpoints and centre. Among the candidates whose extended path
   stays ``margin`` clear, the one the critic values most (the smaller of SAC's two Q heads)
   is chosen; if none is clear, the one with the largest clearance.

This is the classical "safety shield" of safe RL (Alshiekh et al. 2018) with the critic as
the fallback ranking. Tables must name it (``pathrl:shield=true``): it changes the method, and
the policy alone is what the paper's PathRL rows measure.
"""

from __future__ import annotations

import itertools

import numpy as np

from navkit.geometry import FloatArray

GRID_LEVELS = (-1.0, 0.0, 1.0)
"""Per-dimension levels of the fixed candidate grid (27 actions)."""


_GRID: FloatArray = np.array(list(itertools.product(GRID_LEVELS, repeat=3)), dtype=np.float32)
_GRID.flags.writeable = False


def grid_actions() -> FloatArray:
    """The 3x3x3 candidate grid over [-1, 1]^3, (27, 3) (one read-only array)."""
    return _GRID


def sample_actions(
    mean: FloatArray, log_std: FloatArray, n: int, rng: np.random.Generator
) -> FloatArray:
    """``n`` draws ``tanh(mean + exp(log_std) * eps)`` of SAC's squashed Gaussian, (n, 3);
    ``mean`` and ``log_std`` are the actor's pre-squash parameters (3,)."""
    eps = rng.standard_normal((n, len(mean)))
    return np.tanh(mean[None, :] + np.exp(log_std)[None, :] * eps).astype(np.float32)


def arc_extensions(end_poses: FloatArray, kappas: FloatArray, length: float, n: int) -> FloatArray:
    """Poses (K, n, 3) [m, m, rad] at arc lengths ``length * i / n``, i = 1..n, beyond each
    of K path ends (end poses (K, 3)) along the circle of its curvature ``kappas`` (K,) [1/m]
    (straight below 1e-6): the follower's ``arc`` extension
    (:meth:`navkit.paths.PathTracker.extended_point`), for many paths at once."""
    x, y, th = (end_poses[:, i : i + 1] for i in range(3))
    k = kappas[:, None]
    s = length * np.arange(1, n + 1)[None, :] / n
    straight = np.abs(k) < 1e-6
    k_safe = np.where(straight, 1.0, k)
    ths = th + k * s
    out = np.empty((len(end_poses), n, 3))
    out[..., 0] = np.where(straight, x + s * np.cos(th), x + (np.sin(ths) - np.sin(th)) / k_safe)
    out[..., 1] = np.where(straight, y + s * np.sin(th), y - (np.cos(ths) - np.cos(th)) / k_safe)
    out[..., 2] = ths
    return out


def choose(q_values: FloatArray, clearances: FloatArray, margin: float) -> int:
    """Index of the candidate to drive: the highest ``q_values`` among those with
    ``clearances >= margin`` [m]; the largest clearance if none qualifies."""
    ok = clearances >= margin
    if ok.any():
        return int(np.flatnonzero(ok)[np.argmax(q_values[ok])])
    return int(np.argmax(clearances))
