"""The world: arena, static obstacles and moving agents, with collision and clearance queries.

Static obstacles are discs ``(M, 3)`` and oriented boxes ``(K, 5)`` (see
:mod:`navkit.geometry`). The arena is the axis-aligned box ``[0, width] x [0, height]``; with
``walls`` on, its border is a solid wall that the laser sees and the robot can hit.
Moving agents live in :class:`navkit.agents.AgentGroup` objects; the world concatenates
their discs for sensing and collision checks.

A scene with a map (:mod:`navkit.maps`) also has an occupancy grid, :attr:`World.grid`: its
solid cells collide, stop the laser and, as boxes (:attr:`navkit.maps.OccupancyMap.rects`),
are what reactive agents and planners see of it. Scenes without a map take exactly the code
paths they always did.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navkit import _kernels as _k
from navkit.agents import AgentContext, AgentGroup, ExternalAgents, make_agent_groups
from navkit.geometry import FloatArray
from navkit.maps import OccupancyMap

_NO_DISCS: tuple[FloatArray, FloatArray, FloatArray, tuple[str, ...]] = (
    np.zeros((0, 2)),
    np.zeros((0, 2)),
    np.zeros(0),
    (),
)

_F2 = "float64[:, ::1]"
_F1 = "float64[::1]"


@njit(
    f"Tuple(({_F2}, {_F2}, {_F1}))({_F2}, {_F2}, {_F1}, {_F2}, {_F2}, {_F1}, {_F2}, {_F2}, {_F1})",
    cache=True,
)
def _others_of_two(
    rp: FloatArray,
    rv: FloatArray,
    rr: FloatArray,
    p0: FloatArray,
    v0: FloatArray,
    r0: FloatArray,
    p1: FloatArray,
    v1: FloatArray,
    r1: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # pragma: no cover - compiled
    """Two groups' others in one array per field: robots, group 1, robots, group 0 (the
    values of :func:`np.concatenate` of those pieces)."""
    nr, n0, n1 = rr.shape[0], r0.shape[0], r1.shape[0]
    tot = 2 * nr + n0 + n1
    pos = np.empty((tot, 2))
    vel = np.empty((tot, 2))
    rad = np.empty(tot)
    k = 0
    for part in range(4):
        if part == 0 or part == 2:
            sp, sv, sr = rp, rv, rr
        elif part == 1:
            sp, sv, sr = p1, v1, r1
        else:
            sp, sv, sr = p0, v0, r0
        for i in range(sr.shape[0]):
            pos[k, 0] = sp[i, 0]
            pos[k, 1] = sp[i, 1]
            vel[k, 0] = sv[i, 0]
            vel[k, 1] = sv[i, 1]
            rad[k] = sr[i]
            k += 1
    return pos, vel, rad


@njit(f"Tuple(({_F2}, {_F2}, {_F1}))({_F2}, {_F2}, {_F1}, {_F2}, {_F2}, {_F1})", cache=True)
def _discs_of_two(
    p0: FloatArray,
    v0: FloatArray,
    r0: FloatArray,
    p1: FloatArray,
    v1: FloatArray,
    r1: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:  # pragma: no cover - compiled
    """Two groups' positions, velocities and radii, group 0 then group 1 (the values of
    :func:`np.concatenate` of them)."""
    n0 = r0.shape[0]
    tot = n0 + r1.shape[0]
    pos = np.empty((tot, 2))
    vel = np.empty((tot, 2))
    rad = np.empty(tot)
    for k in range(tot):
        if k < n0:
            sp, sv, sr, i = p0, v0, r0, k
        else:
            sp, sv, sr, i = p1, v1, r1, k - n0
        pos[k, 0] = sp[i, 0]
        pos[k, 1] = sp[i, 1]
        vel[k, 0] = sv[i, 0]
        vel[k, 1] = sv[i, 1]
        rad[k] = sr[i]
    return pos, vel, rad


@njit(
    f"Tuple(({_F2}, {_F2}, {_F1}, boolean[::1]))({_F2}, {_F2}, {_F1}, float64, float64, float64)",
    cache=True,
)
def _discs_in_range(
    pos: FloatArray, vel: FloatArray, rad: FloatArray, x: float, y: float, reach: float
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:  # pragma: no cover - compiled
    """:func:`discs_in_range` in one compiled call (the same operations per disc)."""
    n = rad.shape[0]
    seen = np.empty(n, dtype=np.bool_)
    k = 0
    for i in range(n):
        s = math.hypot(pos[i, 0] - x, pos[i, 1] - y) - rad[i] < reach
        seen[i] = s
        if s:
            k += 1
    out_p = np.empty((k, 2))
    out_v = np.empty((k, 2))
    out_r = np.empty(k)
    k = 0
    for i in range(n):
        if seen[i]:
            out_p[k, 0] = pos[i, 0]
            out_p[k, 1] = pos[i, 1]
            out_v[k, 0] = vel[i, 0]
            out_v[k, 1] = vel[i, 1]
            out_r[k] = rad[i]
            k += 1
    return out_p, out_v, out_r, seen


def discs_in_range(
    pos: FloatArray, vel: FloatArray, rad: FloatArray, x: float, y: float, reach: float
) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:
    """The discs (centres ``(N, 2)`` [m], velocities ``(N, 2)`` [m/s], radii ``(N,)`` [m])
    whose edge is nearer than ``reach`` [m] to ``(x, y)``, as new arrays, and the ``(N,)``
    mask of them: ``hypot(dx, dy) - radius < reach``."""
    try:  # float64 C-contiguous arrays, the kernel's one signature
        return _discs_in_range(pos, vel, rad, float(x), float(y), float(reach))
    except TypeError:
        seen = np.hypot(pos[:, 0] - x, pos[:, 1] - y) - rad < reach
        return pos[seen], vel[seen], rad[seen], seen


GRID_CLEARANCE_CAP = 2.0
"""Clearances [m] to a map's cells are exact up to this distance (a lower bound beyond)."""


class World:
    """Static geometry of a scenario plus its agent groups.

    Precomputes what the sensors need every step (bounding radii of the boxes) once.
    """

    def __init__(
        self,
        width: float,
        height: float,
        circles: FloatArray,
        rects: FloatArray,
        walls: bool = True,
        groups: list[AgentGroup] | None = None,
        grid: OccupancyMap | None = None,
    ) -> None:
        self.width = float(width)
        self.height = float(height)
        self.bounds = (0.0, 0.0, self.width, self.height)
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.rects = np.asarray(rects, dtype=float).reshape(-1, 5)
        self.walls = walls
        self.groups = groups or []
        # Bounding radius [m] of each box, for range culling of sensed obstacles.
        self.rect_radius = 0.5 * np.hypot(self.rects[:, 2], self.rects[:, 3])
        self.grid = grid
        # What reactive agents see as static boxes: the scene's and, with a map, its cells.
        self.agent_rects = self.rects if grid is None else np.concatenate((self.rects, grid.rects))
        self._discs_src: list[FloatArray] = []
        self._discs = _NO_DISCS

    @classmethod
    def from_scenario(cls, scenario: object, rng: np.random.Generator) -> World:
        """Build the world of a :class:`navkit.scenarios.Scenario` (agents seeded by ``rng``)."""
        from navkit.scenarios import Scenario

        assert isinstance(scenario, Scenario)
        groups = (
            make_agent_groups(list(scenario.agents), rng, scenario.agent_params)
            if scenario.agents
            else []
        )
        return cls(
            scenario.arena[0],
            scenario.arena[1],
            np.array(scenario.circles, dtype=float).reshape(-1, 3),
            np.array(scenario.rects, dtype=float).reshape(-1, 5),
            scenario.walls,
            groups,
            scenario.occupancy_map(),
        )

    # -- agents --------------------------------------------------------------------------
    def agent_discs(self) -> tuple[FloatArray, FloatArray, FloatArray, tuple[str, ...]]:
        """All agents' positions ``(N, 2)`` [m], velocities ``(N, 2)`` [m/s], radii ``(N,)``
        [m] and kinds, concatenated over groups (the arrays are shared: do not write to them).

        Several groups' arrays are concatenated once per state of the groups: a group
        moves by assigning new arrays (:meth:`navkit.agents.AgentGroup.step`), so the cache
        is current while every group still holds the arrays it was made from."""
        groups = self.groups
        if not groups:
            return _NO_DISCS
        if len(groups) == 1:
            g = groups[0]
            return g.positions, g.velocities, g.radii, tuple(g.kinds)
        src = self._discs_src
        if len(src) == 3 * len(groups):
            k = 0
            for g in groups:
                if src[k] is not g.positions or src[k + 1] is not g.velocities:
                    break
                if src[k + 2] is not g.radii:
                    break
                k += 3
            else:
                return self._discs
        arrays = None
        if len(groups) == 2:
            g0, g1 = groups
            try:  # float64 C-contiguous arrays (the models'), the kernel's one signature
                arrays = _discs_of_two(
                    g0.positions, g0.velocities, g0.radii, g1.positions, g1.velocities, g1.radii
                )
            except TypeError:
                arrays = None
        if arrays is None:
            arrays = (
                np.concatenate([g.positions for g in groups]),
                np.concatenate([g.velocities for g in groups]),
                np.concatenate([g.radii for g in groups]),
            )
        kinds: tuple[str, ...] = ()
        for g in groups:
            kinds += tuple(g.kinds)
        self._discs = (*arrays, kinds)
        self._discs_src = [a for g in groups for a in (g.positions, g.velocities, g.radii)]
        return self._discs

    def step_agents(self, dt: float, robots: ExternalAgents | None = None) -> None:
        """Advance every agent group by ``dt`` [s]. Each group sees the static world, the
        ``robots`` (if given) and the other groups' agents as they were before this step,
        as external discs (robots first, then the other groups in order)."""
        groups = self.groups
        if not groups:
            return
        robots = robots or ExternalAgents()
        if len(groups) == 1:
            groups[0].step(dt, AgentContext(self.circles, self.agent_rects, self.bounds, robots))
            return
        # Every context is built before any group moves: the concatenations are the snapshot.
        # One array per field holds every group's others one after the other (robots, then
        # the other groups in order); each context gets its slice.
        all_discs = self._others_of_two(robots) if len(groups) == 2 else None
        if all_discs is None:
            all_discs = self._others_of_all(robots)
        all_pos, all_vel, all_rad = all_discs
        n_rob = len(robots.radii)
        # Every group's slice holds the robots and all agents but its own.
        n_all = (len(all_rad) - len(groups) * n_rob) // (len(groups) - 1)
        circles, rects, bounds = self.circles, self.agent_rects, self.bounds
        ctxs = []
        lo = 0
        for g in groups:
            hi = lo + n_rob + n_all - len(g.radii)
            ext = ExternalAgents(all_pos[lo:hi], all_vel[lo:hi], all_rad[lo:hi])
            ctxs.append(AgentContext(circles, rects, bounds, ext))
            lo = hi
        for g, ctx in zip(groups, ctxs, strict=True):
            g.step(dt, ctx)

    def _others_of_two(
        self, robots: ExternalAgents
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """:meth:`_others_of_all` of two groups in one compiled call; None where an array
        is not a C-contiguous float64 one (the kernel's only signature)."""
        g0, g1 = self.groups
        try:
            return _others_of_two(
                robots.positions,
                robots.velocities,
                robots.radii,
                g0.positions,
                g0.velocities,
                g0.radii,
                g1.positions,
                g1.velocities,
                g1.radii,
            )
        except TypeError:
            return None

    def _others_of_all(self, robots: ExternalAgents) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions, velocities and radii of every group's others, group after group: the
        robots, then the other groups in order."""
        groups = self.groups
        pos: list[FloatArray] = []
        vel: list[FloatArray] = []
        rad: list[FloatArray] = []
        for gi in range(len(groups)):
            pos.append(robots.positions)
            vel.append(robots.velocities)
            rad.append(robots.radii)
            for gj, g in enumerate(groups):
                if gj != gi:
                    pos.append(g.positions)
                    vel.append(g.velocities)
                    rad.append(g.radii)
        return np.concatenate(pos), np.concatenate(vel), np.concatenate(rad)

    # -- queries -------------------------------------------------------------------------
    def static_clearance(self, box: FloatArray) -> float:
        """Distance [m] from an oriented box (5,) to the nearest static obstacle or wall
        (0 when overlapping)."""
        c = float(
            _k.box_clearance(box, self.circles, self.rects, self.width, self.height, self.walls)
        )
        if self.grid is not None and c > 0.0:
            c = min(c, self.grid.box_clearance(box, GRID_CLEARANCE_CAP))
        return c

    def static_clearances(self, boxes: FloatArray) -> FloatArray:
        """:meth:`static_clearance` of each oriented box of ``boxes`` (N, 5): (N,) [m], the
        obstacles and walls in one compiled call (a path's footprints, a shield's candidates)."""
        b = np.ascontiguousarray(boxes, dtype=float).reshape(-1, 5)
        c = np.asarray(
            _k.boxes_clearance(b, self.circles, self.rects, self.width, self.height, self.walls)
        )
        if self.grid is not None:
            for i in np.flatnonzero(c > 0.0):
                c[i] = min(c[i], self.grid.box_clearance(b[i], GRID_CLEARANCE_CAP))
        return c

    def disc_clearance(
        self, box: FloatArray, positions: FloatArray, radii: FloatArray
    ) -> FloatArray:
        """Distance [m] from an oriented box (5,) to each disc ``(N,)``; 0 when overlapping."""
        return _k.disc_clearances(
            box, np.asarray(positions, float).reshape(-1, 2), np.asarray(radii, float)
        )

    def inside_arena(self, points: FloatArray, margin: float = 0.0) -> np.ndarray:
        """Mask of points inside the arena by at least ``margin`` [m]."""
        p = np.atleast_2d(points)
        return (
            (p[:, 0] >= margin)
            & (p[:, 1] >= margin)
            & (p[:, 0] <= self.width - margin)
            & (p[:, 1] <= self.height - margin)
        )
