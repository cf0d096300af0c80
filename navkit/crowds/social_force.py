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
``v_max = 1.3 v0``). Everything is vectorised over all agent pairs and agent-obstacle
pairs in numpy.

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

from navkit.agents import AgentContext, AgentGroup, AgentSpec
from navkit.config import ConfigError, require
from navkit.crowds.orca import _make_params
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

    def __post_init__(self) -> None:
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


def _make_static(
    circles: FloatArray, rects: FloatArray, bounds: tuple[float, float, float, float]
) -> _Static:
    c = np.asarray(circles, dtype=float).reshape(-1, 3).T[:, None, :]
    r = np.asarray(rects, dtype=float).reshape(-1, 5).T[:, None, :]
    return _Static(
        ccx=c[0],
        ccy=c[1],
        ccr=c[2],
        rcx=r[0],
        rcy=r[1],
        rc=np.cos(r[4]),
        rs=np.sin(r[4]),
        rhx=0.5 * r[2],
        rhy=0.5 * r[3],
        bounds=(float(bounds[0]), float(bounds[1]), float(bounds[2]), float(bounds[3])),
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

    def _statics(self, ctx: AgentContext) -> _Static:
        circles = np.asarray(ctx.circles, dtype=float)
        rects = np.asarray(ctx.rects, dtype=float)
        key = (circles.tobytes(), rects.tobytes(), tuple(float(b) for b in ctx.bounds))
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
        if self._final is None:
            final = (self._n_wp == 0) | (self._stop_last & (self._wp_index >= self._n_wp - 1))
            self._final = np.where(final, 1.0, 0.0)
        speed = self.pref_speeds
        if ar > 0:
            # final: v0 min(1, dist / ar); otherwise v0
            speed = speed * (1.0 - self._final * np.maximum(0.0, 1.0 - dist / ar))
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

    def step(self, dt: float, ctx: AgentContext) -> None:
        """Advance all agents by ``dt`` [s] (semi-implicit Euler, bounded speed)."""
        if not dt > 0:
            raise ConfigError(f"dt: must be > 0, got {dt}")
        if len(self) == 0:
            return
        fg, fa, fo = self._forces(ctx)
        v = self.velocities + dt * (fg + fa + fo)
        vmax = self.params.max_speed_factor * self.pref_speeds
        sp = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])
        v *= np.where(sp > vmax, vmax / np.maximum(sp, _TINY), 1.0)[:, None]
        self.velocities = v
        self.positions = self.positions + dt * v
        d = self.goals - self.positions
        tol = self.params.goal_tolerance
        if ((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) < tol * tol).any():
            self.update_goals(ctx, tolerance=tol)
            self._final = None
