"""Social-force pedestrians (Helbing and Molnar 1995, extended per Moussaid et al. 2009).

Every agent ``i`` is a unit-mass particle driven by the sum of accelerations [m/s^2]

* goal attraction with relaxation time ``tau`` (Helbing and Molnar 1995, eq. 2):
  ``f_goal = (v0_i e_i - v_i) / tau``, ``e_i`` the unit vector to the current goal and
  ``v0_i`` the preferred speed (reduced linearly within ``arrival_radius`` of a final
  goal so that agents stop on it);
* agent-agent repulsion from every other agent and every planner-driven robot
  (``ctx.others``), one of

  - ``interaction="moussaid"`` (default; Moussaid, Helbing, Garnier, Johansson, Combe,
    Theraulaz, "Experimental study of the behavioural mechanisms underlying
    self-organization in human crowds", Proc. R. Soc. B 276, 2009, eqs. 3-5): with
    ``e_ij`` the unit vector from ``j`` to ``i``, the interaction vector
    ``D = lambda (v_j - v_i) + e_ij``, ``t = D / |D|``, ``B = gamma |D|`` and ``theta``
    the signed angle from ``e_ij`` to ``t`` in [-pi, pi),
    ``f = A exp(-d/B) [exp(-(n' B theta)^2) t - sign(theta) exp(-(n B theta)^2) t_left]``
    where ``t_left`` is ``t`` turned by +90 degrees: a deceleration along the interaction
    direction and a turn away from it, anisotropic by construction;
  - ``interaction="helbing"`` (Helbing and Molnar 1995, eqs. 3-5): the elliptical
    potential ``V(b) = V0 exp(-b / sigma)`` with semi-minor axis
    ``2b = sqrt((|r| + |r - s e_j|)^2 - s^2)``, ``r = x_i - x_j``, ``s = |v_j| dt_step``,
    ``e_j`` the other's desired direction; the force is the analytic ``-grad_r V``
    weighted by the field of view (1 within ``fov_angle_deg`` of ``e_i``, else
    ``fov_weight``);

* obstacle repulsion from every circle, rectangle and arena wall: ``U exp(-g / R) n``
  with ``g`` the gap between the agent's disc and the obstacle's nearest point (negative
  when overlapping), ``n`` the unit normal pointing away from the obstacle, ignored beyond
  ``obstacle_cutoff``. (Helbing and Molnar's ``U0 exp(-|r_iB|/R)`` potential; written as a
  force as in pysocialforce's ``ObstacleForce``, but per obstacle from its nearest point
  rather than summed over points sampled along its outline.)

Integration is semi-implicit Euler as in pysocialforce: ``v <- cap(v + dt f)``,
``x <- x + dt v``, the speed capped at ``max_speed_factor * v0_i`` (Helbing and Molnar's
``v_max = 1.3 v0``).

Two backends compute the same step bit for bit (tested, and by the replay-equality test):

* ``backend="numpy"``: the reference, vectorised over all agent pairs and agent-obstacle
  pairs in numpy (:func:`moussaid_force`, :func:`helbing_force`, :func:`obstacle_force`).
* ``backend="numba"`` (default): three compiled kernels over the same pairs, one agent at
  a time, with every float operation of the reference in its order and numpy's pairwise
  summation order for the sums over agents and obstacles (:func:`_nb_sum`). The
  transcendental functions are numpy's own, called once per step on flat arrays between
  the kernels (``np.arctan2`` on the pairs' angle arguments, ``np.exp`` on all exponents):
  numpy's SIMD ``exp`` and ``arctan2`` differ from the C library's, which compiled code
  calls, in the last bit for a few percent of arguments. A crowd of a few agents steps in
  a few microseconds instead of 80. The ``helbing`` interaction runs in numpy under
  either backend.

Differences from pysocialforce 1.1.2 (the test oracle, see tests/test_crowds_sfm.py):
its Moussaid angle ``theta`` is the unwrapped difference of two ``atan2`` values (so a
pair whose angles straddle +-pi gets a vanishing force); its obstacle force sums over
points sampled every 0.1 m along line obstacles (so it depends on the sampling); its
desired speed is 1.3 times the initial speed; its agents stop dead within 0.5 m of their
goal; and there is no wall or robot term. Parameters can be set to match it otherwise.

Units: positions and radii [m], velocities [m/s], accelerations [m/s^2], times [s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from navkit.agents import AgentContext, AgentGroup, AgentSpec
from navkit.config import ConfigError, require
from navkit.crowds.orca import _bounds_key, _make_params
from navkit.geometry import FloatArray

_TINY = 1e-12


@dataclass(frozen=True)
class SocialForceParams:
    """Social force parameters; defaults from the cited papers (see the module docstring)."""

    relaxation_time: float = 0.5
    """tau [s] of the goal attraction (Helbing and Molnar 1995; Moussaid 2009: 0.5 s)."""
    max_speed_factor: float = 1.3
    """Speed limit as a multiple of each agent's preferred speed (HM95: 1.3)."""
    interaction: Literal["moussaid", "helbing"] = "moussaid"
    """Agent-agent force model."""
    agent_strength: float = 4.5
    """Moussaid A [m/s^2] (Moussaid 2009 fit: 4.5; pysocialforce uses 5.1)."""
    lambda_importance: float = 2.0
    """Moussaid lambda: weight of the relative velocity in the interaction vector [s/m]."""
    gamma: float = 0.35
    """Moussaid gamma: range of the interaction, B = gamma |D| [m]."""
    n: float = 2.0
    """Moussaid n: angular width of the turning term."""
    n_prime: float = 3.0
    """Moussaid n': angular width of the deceleration term."""
    helbing_v0: float = 2.1
    """HM95 V0 [m^2/s^2] of the elliptical potential."""
    helbing_sigma: float = 0.3
    """HM95 sigma [m]."""
    helbing_step_time: float = 2.0
    """HM95 step time dt [s] of the ellipse (about 2 s; pysocialforce uses its sim step)."""
    fov_angle_deg: float = 100.0
    """HM95 half field-of-view angle phi [deg] (2 phi = 200 deg)."""
    fov_weight: float = 0.5
    """HM95 weight c of interactions from behind."""
    obstacle_strength: float = 10.0
    """Obstacle repulsion U [m/s^2] at contact (pysocialforce ObstacleForce factor 10)."""
    obstacle_range: float = 0.2
    """Obstacle repulsion decay length R [m] (HM95, pysocialforce: 0.2 m)."""
    obstacle_cutoff: float = 3.0
    """Gap [m] beyond which an obstacle exerts no force (pysocialforce: 3 m)."""
    walls: bool = True
    """Whether the arena bounds repel like obstacles."""
    react_to_others: bool = True
    """Whether agents see (and are repelled by) the planner-driven robots."""
    arrival_radius: float = 0.5
    """Within this distance [m] of a final goal the desired speed falls linearly to 0."""
    goal_tolerance: float = 0.1
    """Distance [m] at which a waypoint counts as reached."""
    backend: Literal["numba", "numpy"] = "numba"
    """``numba``: the compiled kernels (default); ``numpy``: the vectorised reference. Both
    give the same numbers bit for bit (``helbing`` always runs in numpy)."""

    def __post_init__(self) -> None:
        require(
            self.backend in ("numba", "numpy"),
            "backend",
            f"must be 'numba' or 'numpy', got {self.backend!r}",
        )
        for name in (
            "relaxation_time",
            "gamma",
            "helbing_sigma",
            "helbing_step_time",
            "obstacle_range",
        ):
            v = getattr(self, name)
            require(v > 0, name, f"must be > 0, got {v}")
        for name in (
            "agent_strength",
            "lambda_importance",
            "n",
            "n_prime",
            "helbing_v0",
            "obstacle_strength",
            "obstacle_cutoff",
            "arrival_radius",
            "fov_weight",
        ):
            v = getattr(self, name)
            require(v >= 0, name, f"must be >= 0, got {v}")
        require(
            self.max_speed_factor > 0,
            "max_speed_factor",
            f"must be > 0, got {self.max_speed_factor}",
        )
        require(
            0 <= self.fov_angle_deg <= 180,
            "fov_angle_deg",
            f"must be in [0, 180], got {self.fov_angle_deg}",
        )
        require(
            self.goal_tolerance > 0, "goal_tolerance", f"must be > 0, got {self.goal_tolerance}"
        )
        require(
            self.interaction in ("moussaid", "helbing"),
            "interaction",
            f"must be 'moussaid' or 'helbing', got {self.interaction!r}",
        )


def moussaid_force(
    pd: FloatArray, vd: FloatArray, prm: SocialForceParams
) -> tuple[FloatArray, FloatArray]:
    """Moussaid 2009 pair accelerations ``(fx, fy)``, each ``(...)`` [m/s^2], on agent ``i``
    from ``j``, for ``pd`` = x_i - x_j [m] and ``vd`` = v_j - v_i [m/s], both ``(..., 2)``.

    A pair at the same position with the same velocity (including an agent paired with
    itself) gets exactly zero force: its interaction vector is zero.
    """
    px, py = pd[..., 0], pd[..., 1]
    d = np.sqrt(px * px + py * py)
    inv_d = 1.0 / np.maximum(d, _TINY)
    ex, ey = px * inv_d, py * inv_d
    lam = prm.lambda_importance
    dx = lam * vd[..., 0] + ex
    dy = lam * vd[..., 1] + ey
    dn = np.maximum(np.sqrt(dx * dx + dy * dy), _TINY)
    inv_dn = 1.0 / dn
    tx, ty = dx * inv_dn, dy * inv_dn
    theta = np.arctan2(ex * ty - ey * tx, ex * tx + ey * ty)  # signed angle e -> t
    b = prm.gamma * dn
    base = -d / b
    bt = b * theta
    bt *= bt
    f_v = np.exp(base - (prm.n_prime * prm.n_prime) * bt)
    f_a = np.sign(theta) * np.exp(base - (prm.n * prm.n) * bt)
    # f = A [f_v t - sign(theta) f_a' t_left], t_left = (-ty, tx)
    a_s = prm.agent_strength
    return a_s * (f_v * tx + f_a * ty), a_s * (f_v * ty - f_a * tx)


def helbing_force(
    r: FloatArray,
    speed_j: FloatArray,
    e_j: FloatArray,
    e_i: FloatArray,
    prm: SocialForceParams,
) -> tuple[FloatArray, FloatArray]:
    """Helbing-Molnar 1995 pair accelerations ``(fx, fy)`` [m/s^2] on ``i`` from ``j``:
    ``-grad_r V0 exp(-b(r)/sigma)`` (analytic) times the field-of-view weight.

    ``r`` = x_i - x_j ``(..., 2)`` [m], ``speed_j`` ``(...)`` [m/s] and ``e_j`` ``(..., 2)``
    the other's speed and desired direction, ``e_i`` ``(..., 2)`` the own desired direction.
    """
    s = speed_j * prm.helbing_step_time
    rx, ry = r[..., 0], r[..., 1]
    r2x, r2y = rx - s * e_j[..., 0], ry - s * e_j[..., 1]
    n1 = np.sqrt(rx * rx + ry * ry)
    n2 = np.sqrt(r2x * r2x + r2y * r2y)
    big = n1 + n2
    b = 0.5 * np.sqrt(np.maximum(big * big - s * s, 0.0))
    # grad_r b = (|r| + |r2|) (r/|r| + r2/|r2|) / (4 b)
    i1 = 1.0 / np.maximum(n1, _TINY)
    i2 = 1.0 / np.maximum(n2, _TINY)
    k = np.where(b > _TINY, big / (4.0 * np.maximum(b, _TINY)), 0.0)
    gx = k * (rx * i1 + r2x * i2)
    gy = k * (ry * i1 + r2y * i2)
    mag = prm.helbing_v0 / prm.helbing_sigma * np.exp(-b / prm.helbing_sigma)
    fx, fy = mag * gx, mag * gy
    # Field of view: full weight if the other (direction -f) is within phi of e_i.
    cosphi = math.cos(math.radians(prm.fov_angle_deg))
    seen = -(e_i[..., 0] * fx + e_i[..., 1] * fy) > np.sqrt(fx * fx + fy * fy) * cosphi
    w = np.where(seen, 1.0, prm.fov_weight)
    return w * fx, w * fy


@dataclass
class _Static:
    """Static obstacles as ``(1, M)`` rows for broadcasting against agents ``(N, 1)``."""

    ccx: FloatArray
    ccy: FloatArray
    ccr: FloatArray
    rcx: FloatArray
    rcy: FloatArray
    rc: FloatArray  # cos(yaw)
    rs: FloatArray  # sin(yaw)
    rhx: FloatArray  # half length
    rhy: FloatArray  # half width
    bounds: tuple[float, float, float, float]
    circ: FloatArray
    """``(M, 3)`` circles (x, y, radius) for the kernels."""
    rgeo: FloatArray
    """``(K, 6)`` boxes as (x, y, cos yaw, sin yaw, half length, half width), the values of
    the rows above, for the kernels."""
    box: FloatArray
    """``(4,)`` the bounds as an array, for the kernels."""


def _make_static(
    circles: FloatArray, rects: FloatArray, bounds: tuple[float, float, float, float]
) -> _Static:
    circ = np.ascontiguousarray(circles, dtype=float).reshape(-1, 3)
    c = circ.T[:, None, :]
    r = np.asarray(rects, dtype=float).reshape(-1, 5).T[:, None, :]
    rc, rs, rhx, rhy = np.cos(r[4]), np.sin(r[4]), 0.5 * r[2], 0.5 * r[3]
    b = (float(bounds[0]), float(bounds[1]), float(bounds[2]), float(bounds[3]))
    return _Static(
        ccx=c[0],
        ccy=c[1],
        ccr=c[2],
        rcx=r[0],
        rcy=r[1],
        rc=rc,
        rs=rs,
        rhx=rhx,
        rhy=rhy,
        bounds=b,
        circ=circ,
        rgeo=np.ascontiguousarray(np.stack((r[0], r[1], rc, rs, rhx, rhy), axis=-1)[0]),
        box=np.array(b),
    )


def obstacle_force(
    pos: FloatArray, radii: FloatArray, st: _Static, prm: SocialForceParams
) -> tuple[FloatArray, FloatArray]:
    """Obstacle accelerations ``(fx, fy)``, each ``(N,)`` [m/s^2]: the sum over circles,
    rectangles and (if ``prm.walls``) the four walls of ``U exp(-g / R) n``, ``g`` the gap
    [m] between the agent's disc and the obstacle (negative when overlapping; from inside
    a rectangle, the way out is through the nearest face), ``n`` the unit normal away from
    the obstacle's nearest point; zero where ``g >= obstacle_cutoff``."""
    n = len(pos)
    x, y = pos[:, 0:1], pos[:, 1:2]
    r = radii[:, None]
    u, inv_r, cut = prm.obstacle_strength, 1.0 / prm.obstacle_range, prm.obstacle_cutoff
    fx = np.zeros(n)
    fy = np.zeros(n)
    if st.ccx.shape[1]:
        dx = x - st.ccx
        dy = y - st.ccy
        dc = np.sqrt(dx * dx + dy * dy)
        gap = dc - st.ccr - r
        mag = np.where(gap < cut, u * np.exp(-gap * inv_r), 0.0) / np.maximum(dc, _TINY)
        fx += (mag * dx).sum(axis=1)
        fy += (mag * dy).sum(axis=1)
    if st.rcx.shape[1]:
        dx = x - st.rcx
        dy = y - st.rcy
        c, s = st.rc, st.rs
        lx = c * dx + s * dy
        ly = c * dy - s * dx
        ox = np.abs(lx) - st.rhx  # > 0: outside along the box's own x
        oy = np.abs(ly) - st.rhy
        qx = np.maximum(ox, 0.0)
        qy = np.maximum(oy, 0.0)
        od = np.sqrt(qx * qx + qy * qy)
        inside = od <= 0.0
        if inside.any():
            along_x = ox >= oy
            d = np.where(inside, np.maximum(ox, oy), od)
            qx = np.where(inside, np.where(along_x, 1.0, 0.0), qx)
            qy = np.where(inside, np.where(along_x, 0.0, 1.0), qy)
            od = np.where(inside, 1.0, od)
        else:
            d = od
        gap = d - r
        mag = np.where(gap < cut, u * np.exp(-gap * inv_r), 0.0) / np.maximum(od, _TINY)
        nlx = np.copysign(qx, lx) * mag
        nly = np.copysign(qy, ly) * mag
        fx += (c * nlx - s * nly).sum(axis=1)
        fy += (s * nlx + c * nly).sum(axis=1)
    if prm.walls:
        xmin, ymin, xmax, ymax = st.bounds
        px, py = pos[:, 0], pos[:, 1]
        gap = np.stack((px - xmin, xmax - px, py - ymin, ymax - py), axis=1) - r
        mag = np.where(gap < cut, u * np.exp(-gap * inv_r), 0.0)
        fx += mag[:, 0] - mag[:, 1]
        fy += mag[:, 2] - mag[:, 3]
    return fx, fy


# -- compiled backend (numba) ------------------------------------------------------------------
# Every kernel repeats the reference's float operations in the reference's order (the comments
# name the numpy lines); only np.arctan2 and np.exp run outside, in numpy (module docstring).


@njit(cache=True, error_model="numpy")
def _nb_pairwise_block(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """numpy's pairwise summation of ``a[lo:lo + n]`` for ``n <= 128``
    (``pairwise_sum_DOUBLE``: a plain loop below 8 items, else 8 accumulators)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")
def _nb_pairwise(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """numpy's pairwise summation of ``a[lo:lo + n]``: blocks of up to 128 items, larger
    ranges split in two halves (the first a multiple of 8) and the halves' sums added.

    numpy recurses; this walks the same tree with an explicit stack, because numba's cache
    does not load recursive functions safely (a cached self-recursive kernel crashed the
    interpreter on load)."""
    if n <= 128:
        return _nb_pairwise_block(a, lo, n)
    s_lo = np.empty(64, np.int64)
    s_n = np.empty(64, np.int64)
    s_st = np.empty(64, np.int64)  # -1 fresh, 0 waiting for its left half, 1 for its right
    s_left = np.empty(64)
    s_lo[0], s_n[0], s_st[0] = lo, n, -1
    top = 1
    ret = 0.0
    while top:
        t = top - 1
        m = s_n[t]
        if m > 128:
            n2 = m // 2
            n2 -= n2 % 8
            s_st[t] = 0
            s_lo[top], s_n[top], s_st[top] = s_lo[t], n2, -1
            top += 1
            continue
        ret = _nb_pairwise_block(a, s_lo[t], m)
        top -= 1
        while top:  # hand the sum up: a left half starts its right, a right half completes
            q = top - 1
            if s_st[q] == 0:
                s_left[q] = ret
                s_st[q] = 1
                m = s_n[q]
                n2 = m // 2
                n2 -= n2 % 8
                s_lo[top], s_n[top], s_st[top] = s_lo[q] + n2, m - n2, -1
                top += 1
                break
            ret = s_left[q] + ret
            top -= 1
    return ret


@njit(cache=True, error_model="numpy")
def _nb_sum(a: FloatArray, n: int) -> float:  # pragma: no cover - compiled
    """``a[:n].sum()`` as numpy's row sums ``x.sum(axis=1)`` compute it (0.0 + pairwise)."""
    return 0.0 + _nb_pairwise(a, 0, n)


@njit(cache=True, error_model="numpy", inline="always")
def _nb_rect_gap(
    x: float, y: float, r: float, g: FloatArray, q: int
) -> tuple[float, float, float, float, float, float]:  # pragma: no cover - compiled
    """:func:`obstacle_force`'s box terms of one agent (disc at ``(x, y)``, radius ``r``)
    and box ``g[q]``: (gap, q_x, q_y, |q|, l_x, l_y) in the box's frame."""
    dx = x - g[q, 0]
    dy = y - g[q, 1]
    c, s = g[q, 2], g[q, 3]
    lx = c * dx + s * dy
    ly = c * dy - s * dx
    ox = abs(lx) - g[q, 4]
    oy = abs(ly) - g[q, 5]
    qx = max(ox, 0.0)
    qy = max(oy, 0.0)
    od = math.sqrt(qx * qx + qy * qy)
    if od <= 0.0:  # inside: out through the nearest face
        if ox >= oy:
            qx, qy = 1.0, 0.0
        else:
            qx, qy = 0.0, 1.0
        d = max(ox, oy)
        od = 1.0
    else:
        d = od
    return d - r, qx, qy, od, lx, ly


_C_LAM, _C_AR, _C_INV_TAU, _C_A, _C_U, _C_CUT, _C_DT = 0, 1, 2, 3, 4, 5, 6
_C_MSF, _C_TOL2, _C_INV_R, _C_GAMMA, _C_NV2, _C_NA2, _C_WALLS = 7, 8, 9, 10, 11, 12, 13
_N_COEF = 14


def _coefficients(prm: SocialForceParams, dt: float) -> FloatArray:
    """The kernels' scalars, each the very value the reference computes from ``prm``."""
    c = np.empty(_N_COEF)
    c[_C_LAM] = prm.lambda_importance
    c[_C_AR] = prm.arrival_radius
    c[_C_INV_TAU] = 1.0 / prm.relaxation_time
    c[_C_A] = prm.agent_strength
    c[_C_U] = prm.obstacle_strength
    c[_C_CUT] = prm.obstacle_cutoff
    c[_C_DT] = dt
    c[_C_MSF] = prm.max_speed_factor
    c[_C_TOL2] = prm.goal_tolerance * prm.goal_tolerance
    c[_C_INV_R] = 1.0 / prm.obstacle_range
    c[_C_GAMMA] = prm.gamma
    c[_C_NV2] = prm.n_prime * prm.n_prime
    c[_C_NA2] = prm.n * prm.n
    c[_C_WALLS] = 1.0 if prm.walls else 0.0
    return c


@njit(cache=True, error_model="numpy", inline="always")
def _nb_wall_gap(
    x: float, y: float, r: float, box: FloatArray, w: int
) -> float:  # pragma: no cover - compiled
    """:func:`obstacle_force`'s gap [m] of a disc to wall ``w`` (x min, x max, y min, y max)
    of ``box`` = (x min, y min, x max, y max)."""
    if w == 0:
        return x - box[0] - r
    if w == 1:
        return box[2] - x - r
    if w == 2:
        return y - box[1] - r
    return box[3] - y - r


@njit(cache=True, error_model="numpy")
def _nb_sf_arguments(
    pos: FloatArray,
    vel: FloatArray,
    rad: FloatArray,
    op: FloatArray,
    ov: FloatArray,
    circ: FloatArray,
    rgeo: FloatArray,
    box: FloatArray,
    coef: FloatArray,
    geo: FloatArray,
    args: FloatArray,
) -> int:  # pragma: no cover - compiled
    """Per pair (agent i, source j; the sources are the agents, then ``op``), at column
    ``i (n + m) + j`` of ``geo (6, P)``: the arguments ``y``, ``x`` of ``np.arctan2``, the
    unit interaction direction ``t_x``, ``t_y``, the distance ``d`` [m] and ``|D|``; and the
    obstacle exponents ``-gap / R`` of every term within the cut-off into ``args`` from
    ``2 P`` on (agent by agent: circles, boxes, walls). Returns the end of what it wrote
    in ``args``.

    The loops are written out rather than calling a helper per pair: numba then
    vectorises them (a few ns per pair instead of about 60)."""
    lam, cut, inv_r = coef[_C_LAM], coef[_C_CUT], coef[_C_INV_R]
    n = pos.shape[0]
    big = n + op.shape[0]
    p = geo.shape[1]
    if p:
        for i in range(n):
            for j in range(big):
                # moussaid_force with pd = x_i - x_j, vd = v_j - v_i (sources: agents, then op)
                if j < n:
                    sx, sy, svx, svy = pos[j, 0], pos[j, 1], vel[j, 0], vel[j, 1]
                else:
                    sx, sy, svx, svy = op[j - n, 0], op[j - n, 1], ov[j - n, 0], ov[j - n, 1]
                px = pos[i, 0] - sx
                py = pos[i, 1] - sy
                d = math.sqrt(px * px + py * py)
                inv_d = 1.0 / max(d, _TINY)
                ex = px * inv_d
                ey = py * inv_d
                dx = lam * (svx - vel[i, 0]) + ex
                dy = lam * (svy - vel[i, 1]) + ey
                dn = max(math.sqrt(dx * dx + dy * dy), _TINY)
                inv_dn = 1.0 / dn
                tx = dx * inv_dn
                ty = dy * inv_dn
                q = i * big + j
                geo[0, q] = ex * ty - ey * tx
                geo[1, q] = ex * tx + ey * ty
                geo[2, q] = tx
                geo[3, q] = ty
                geo[4, q] = d
                geo[5, q] = dn
    k = 2 * p
    for i in range(n):
        x, y, r = pos[i, 0], pos[i, 1], rad[i]
        for c in range(circ.shape[0]):
            dx = x - circ[c, 0]
            dy = y - circ[c, 1]
            gap = math.sqrt(dx * dx + dy * dy) - circ[c, 2] - r
            if gap < cut:
                args[k] = -gap * inv_r
                k += 1
        for q in range(rgeo.shape[0]):
            gap = _nb_rect_gap(x, y, r, rgeo, q)[0]
            if gap < cut:
                args[k] = -gap * inv_r
                k += 1
        if coef[_C_WALLS]:
            for w in range(4):
                gap = _nb_wall_gap(x, y, r, box, w)
                if gap < cut:
                    args[k] = -gap * inv_r
                    k += 1
    return k


@njit(cache=True, error_model="numpy")
def _nb_sf_pair_exponents(
    coef: FloatArray, theta: FloatArray, geo: FloatArray, args: FloatArray
) -> None:  # pragma: no cover - compiled
    """The two exponents of :func:`moussaid_force` per pair into ``args[:P]`` (deceleration)
    and ``args[P:2P]`` (turning), ``P = len(theta)``."""
    gamma, nv2, na2 = coef[_C_GAMMA], coef[_C_NV2], coef[_C_NA2]
    p = theta.shape[0]
    for k in range(p):
        b = gamma * geo[5, k]
        base = -geo[4, k] / b
        bt = b * theta[k]
        bt *= bt
        args[k] = base - nv2 * bt
        args[p + k] = base - na2 * bt


@njit(cache=True, error_model="numpy")
def _nb_sf_finish(
    pos: FloatArray,
    vel: FloatArray,
    rad: FloatArray,
    goals: FloatArray,
    pref: FloatArray,
    final: FloatArray,
    big: int,
    theta: FloatArray,
    geo: FloatArray,
    e: FloatArray,
    circ: FloatArray,
    rgeo: FloatArray,
    box: FloatArray,
    coef: FloatArray,
    new_pos: FloatArray,
    new_vel: FloatArray,
) -> int:  # pragma: no cover - compiled
    """The forces from the exponentials ``e`` (``np.exp`` of what the two kernels above
    wrote), the velocity and position update into ``new_vel`` / ``new_pos``; returns how many
    agents end within the goal tolerance."""
    ar, inv_tau, a_s = coef[_C_AR], coef[_C_INV_TAU], coef[_C_A]
    u, cut, dt, msf, tol2 = coef[_C_U], coef[_C_CUT], coef[_C_DT], coef[_C_MSF], coef[_C_TOL2]
    n = pos.shape[0]
    p = theta.shape[0]
    nc = circ.shape[0]
    nr = rgeo.shape[0]
    size = max(big, nc, nr, 1)
    rowx = np.empty(size)
    rowy = np.empty(size)
    k = 2 * p
    near = 0
    for i in range(n):
        # desired_velocities, f_goal = (desired - vel) * (1 / tau)
        gx = goals[i, 0] - pos[i, 0]
        gy = goals[i, 1] - pos[i, 1]
        dist = math.sqrt(gx * gx + gy * gy)
        speed = pref[i]
        if ar > 0:
            speed = speed * (1.0 - final[i] * max(0.0, 1.0 - dist / ar))
        f = speed / max(dist, _TINY)
        fgx = (gx * f - vel[i, 0]) * inv_tau
        fgy = (gy * f - vel[i, 1]) * inv_tau
        # agents: A (f_v t - sign(theta) f_a t_left), summed over the row
        fax = 0.0
        fay = 0.0
        if p:
            for j in range(big):
                q = i * big + j
                tx = geo[2, q]
                ty = geo[3, q]
                th = theta[q]
                sg = 1.0 if th > 0.0 else (-1.0 if th < 0.0 else (0.0 if th == 0.0 else th))
                fv = e[q]
                fa = sg * e[p + q]
                rowx[j] = a_s * (fv * tx + fa * ty)
                rowy[j] = a_s * (fv * ty - fa * tx)
            fax = _nb_sum(rowx, big)
            fay = _nb_sum(rowy, big)
        # obstacles: fx = zeros; fx += circles; fx += boxes; fx += walls
        x, y, r = pos[i, 0], pos[i, 1], rad[i]
        ox = 0.0
        oy = 0.0
        if nc:
            for c in range(nc):
                dx = x - circ[c, 0]
                dy = y - circ[c, 1]
                dc = math.sqrt(dx * dx + dy * dy)
                gap = dc - circ[c, 2] - r
                if gap < cut:
                    mag = u * e[k] / max(dc, _TINY)
                    k += 1
                else:
                    mag = 0.0 / max(dc, _TINY)
                rowx[c] = mag * dx
                rowy[c] = mag * dy
            ox = ox + _nb_sum(rowx, nc)
            oy = oy + _nb_sum(rowy, nc)
        if nr:
            for q in range(nr):
                gap, qx, qy, od, lx, ly = _nb_rect_gap(x, y, r, rgeo, q)
                if gap < cut:
                    mag = u * e[k] / max(od, _TINY)
                    k += 1
                else:
                    mag = 0.0 / max(od, _TINY)
                nlx = math.copysign(qx, lx) * mag
                nly = math.copysign(qy, ly) * mag
                c, s = rgeo[q, 2], rgeo[q, 3]
                rowx[q] = c * nlx - s * nly
                rowy[q] = s * nlx + c * nly
            ox = ox + _nb_sum(rowx, nr)
            oy = oy + _nb_sum(rowy, nr)
        if coef[_C_WALLS]:
            m0 = m1 = m2 = m3 = 0.0
            if _nb_wall_gap(x, y, r, box, 0) < cut:
                m0 = u * e[k]
                k += 1
            if _nb_wall_gap(x, y, r, box, 1) < cut:
                m1 = u * e[k]
                k += 1
            if _nb_wall_gap(x, y, r, box, 2) < cut:
                m2 = u * e[k]
                k += 1
            if _nb_wall_gap(x, y, r, box, 3) < cut:
                m3 = u * e[k]
                k += 1
            ox = ox + (m0 - m1)
            oy = oy + (m2 - m3)
        # step: v = vel + dt (f_goal + f_agents + f_obstacles), capped; x = x + dt v
        vx = vel[i, 0] + dt * ((fgx + fax) + ox)
        vy = vel[i, 1] + dt * ((fgy + fay) + oy)
        vmax = msf * pref[i]
        sp = math.sqrt(vx * vx + vy * vy)
        fct = vmax / max(sp, _TINY) if sp > vmax else 1.0
        vx = vx * fct
        vy = vy * fct
        new_vel[i, 0] = vx
        new_vel[i, 1] = vy
        nx = pos[i, 0] + dt * vx
        ny = pos[i, 1] + dt * vy
        new_pos[i, 0] = nx
        new_pos[i, 1] = ny
        dgx = goals[i, 0] - nx
        dgy = goals[i, 1] - ny
        if dgx * dgx + dgy * dgy < tol2:
            near += 1
    return near


_NO_OTHERS = np.zeros((0, 2))


class SocialForceAgents(AgentGroup):
    """The ``social_force`` model (see the module docstring). Parameters:
    :class:`SocialForceParams`, given as the ``params`` keyword (mapping or instance)."""

    Params = SocialForceParams

    def __init__(
        self,
        specs: list[AgentSpec],
        rng: np.random.Generator,
        params: SocialForceParams | Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(specs, rng)
        self.params: SocialForceParams = _make_params(SocialForceParams, params)
        n = len(self.specs)
        self._stop_last = np.array([s.on_arrival == "stop" for s in self.specs], dtype=bool)
        self._n_wp = np.array([len(s.waypoints) for s in self.specs], dtype=int).reshape(n)
        self._final: FloatArray | None = None
        self._static_key: tuple[bytes, bytes, tuple[float, ...]] | None = None
        self._static: _Static | None = None
        self._args: FloatArray = np.empty(0)
        self._geo: FloatArray = np.empty((6, 0))
        self._coef: FloatArray = np.full(_N_COEF, np.nan)

    def _statics(self, ctx: AgentContext) -> _Static:
        circles = np.asarray(ctx.circles, dtype=float)
        rects = np.asarray(ctx.rects, dtype=float)
        key = (circles.tobytes(), rects.tobytes(), _bounds_key(ctx.bounds))
        if self._static is None or key != self._static_key:
            self._static = _make_static(circles, rects, ctx.bounds)
            self._static_key = key
        return self._static

    # -- forces -------------------------------------------------------------------------
    def desired_velocities(self) -> FloatArray:
        """Desired velocity [m/s]: preferred speed toward the goal, slowing linearly within
        ``arrival_radius`` of a final goal (the last waypoint of a ``stop`` agent)."""
        d = self.goals - self.positions
        dist = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        ar = self.params.arrival_radius
        speed = self.pref_speeds
        if ar > 0:
            # final: v0 min(1, dist / ar); otherwise v0
            speed = speed * (1.0 - self._final_weights() * np.maximum(0.0, 1.0 - dist / ar))
        return d * (speed / np.maximum(dist, _TINY))[:, None]

    def forces(self, ctx: AgentContext) -> dict[str, FloatArray]:
        """The acceleration terms [m/s^2] on every agent, ``(N, 2)`` each: ``goal``,
        ``agents`` (other agents and robots) and ``obstacles`` (including walls)."""
        fg, fa, fo = self._forces(ctx)
        return {"goal": fg, "agents": fa, "obstacles": fo}

    def _forces(self, ctx: AgentContext) -> tuple[FloatArray, FloatArray, FloatArray]:
        prm = self.params
        pos = self.positions
        vel = self.velocities
        n = len(pos)
        f_goal = (self.desired_velocities() - vel) * (1.0 / prm.relaxation_time)

        oth = ctx.others
        m = len(oth.radii) if prm.react_to_others else 0
        if m:
            src_p = np.concatenate((pos, np.asarray(oth.positions, dtype=float).reshape(m, 2)))
            src_v = np.concatenate((vel, np.asarray(oth.velocities, dtype=float).reshape(m, 2)))
        else:
            src_p, src_v = pos, vel
        f_agents = np.zeros((n, 2))
        if len(src_p) > 1:
            pd = pos[:, None, :] - src_p[None, :, :]
            if prm.interaction == "moussaid":
                fx, fy = moussaid_force(pd, src_v[None, :, :] - vel[:, None, :], prm)
            else:
                pd[np.arange(n), np.arange(n), 0] = 1e9  # self pairs: no force
                e_self = self._directions(self.goals - pos)
                e_src = e_self
                if m:
                    e_src = np.concatenate((e_self, self._directions(src_v[n:])))
                speed = np.sqrt((src_v**2).sum(axis=1))
                fx, fy = helbing_force(
                    pd,
                    np.broadcast_to(speed[None, :], pd.shape[:2]),
                    np.broadcast_to(e_src[None, :, :], pd.shape),
                    np.broadcast_to(e_self[:, None, :], pd.shape),
                    prm,
                )
            f_agents[:, 0] = fx.sum(axis=1)
            f_agents[:, 1] = fy.sum(axis=1)
        ox, oy = obstacle_force(pos, self.radii, self._statics(ctx), prm)
        return f_goal, f_agents, np.stack((ox, oy), axis=1)

    @staticmethod
    def _directions(v: FloatArray) -> FloatArray:
        nrm = np.sqrt((v**2).sum(axis=1))
        return v / np.maximum(nrm, _TINY)[:, None]

    def _final_weights(self) -> FloatArray:
        """1.0 for agents heading to a final goal (they slow down on arrival), else 0.0."""
        if self._final is None:
            final = (self._n_wp == 0) | (self._stop_last & (self._wp_index >= self._n_wp - 1))
            self._final = np.where(final, 1.0, 0.0)
        return self._final

    def step(self, dt: float, ctx: AgentContext) -> None:
        """Advance all agents by ``dt`` [s] (semi-implicit Euler, bounded speed)."""
        if not dt > 0:
            raise ConfigError(f"dt: must be > 0, got {dt}")
        if len(self) == 0:
            return
        prm = self.params
        if prm.backend == "numba" and prm.interaction == "moussaid":
            near = self._step_numba(dt, ctx)
        else:
            fg, fa, fo = self._forces(ctx)
            v = self.velocities + dt * (fg + fa + fo)
            vmax = prm.max_speed_factor * self.pref_speeds
            sp = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
            v *= np.where(sp > vmax, vmax / np.maximum(sp, _TINY), 1.0)[:, None]
            self.velocities = v
            self.positions = self.positions + dt * v
            d = self.goals - self.positions
            tol = prm.goal_tolerance
            near = int(((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < tol * tol).sum())
        if near:
            self.update_goals(ctx, tolerance=prm.goal_tolerance)
            self._final = None

    def _step_numba(self, dt: float, ctx: AgentContext) -> int:
        """The compiled step (module docstring); returns how many agents end near their goal."""
        prm = self.params
        pos = self.positions
        vel = self.velocities
        n = len(pos)
        oth = ctx.others
        m = len(oth.radii) if prm.react_to_others else 0
        if m:
            op = np.ascontiguousarray(oth.positions, dtype=float).reshape(m, 2)
            ov = np.ascontiguousarray(oth.velocities, dtype=float).reshape(m, 2)
        else:
            op = ov = _NO_OTHERS
        st = self._statics(ctx)
        pairs = n * (n + m) if n + m > 1 else 0
        n_args = 2 * pairs + n * (len(st.circ) + len(st.rgeo) + 4)
        if len(self._args) < n_args or self._geo.shape[1] != pairs:
            self._args = np.empty(n_args)
            self._geo = np.empty((6, pairs))
        coef = self._coef
        if coef[_C_DT] != dt:
            coef = self._coef = _coefficients(prm, dt)
        args, geo = self._args, self._geo
        end = _nb_sf_arguments(
            pos, vel, self.radii, op, ov, st.circ, st.rgeo, st.box, coef, geo, args
        )
        theta = np.arctan2(geo[0], geo[1])
        if pairs:
            _nb_sf_pair_exponents(coef, theta, geo, args)
        e = np.exp(args[:end])
        new_pos = np.empty((n, 2))
        new_vel = np.empty((n, 2))
        final = self._final if self._final is not None else self._final_weights()
        near = _nb_sf_finish(
            pos,
            vel,
            self.radii,
            self.goals,
            self.pref_speeds,
            final,
            n + m,
            theta,
            geo,
            e,
            st.circ,
            st.rgeo,
            st.box,
            coef,
            new_pos,
            new_vel,
        )
        self.velocities = new_vel
        self.positions = new_pos
        return int(near)
