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

import numpy as np

from navkit import _kernels as _k
from navkit.agents import AgentContext, AgentGroup, ExternalAgents, make_agent_groups
from navkit.geometry import FloatArray
from navkit.maps import OccupancyMap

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
        [m] and kinds, concatenated over groups."""
        if not self.groups:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), ()
        if len(self.groups) == 1:
            g = self.groups[0]
            return g.positions, g.velocities, g.radii, tuple(g.kinds)
        return (
            np.concatenate([g.positions for g in self.groups]),
            np.concatenate([g.velocities for g in self.groups]),
            np.concatenate([g.radii for g in self.groups]),
            tuple(k for g in self.groups for k in g.kinds),
        )

    def step_agents(self, dt: float, robots: ExternalAgents | None = None) -> None:
        """Advance every agent group by ``dt`` [s]. Each group sees the static world, the
        ``robots`` (if given) and the other groups' agents as external discs."""
        if not self.groups:
            return
        robots = robots or ExternalAgents()
        snapshot = [(g.positions.copy(), g.velocities.copy(), g.radii) for g in self.groups]
        for gi, g in enumerate(self.groups):
            others_p = [robots.positions] + [s[0] for j, s in enumerate(snapshot) if j != gi]
            others_v = [robots.velocities] + [s[1] for j, s in enumerate(snapshot) if j != gi]
            others_r = [robots.radii] + [s[2] for j, s in enumerate(snapshot) if j != gi]
            ctx = AgentContext(
                self.circles,
                self.agent_rects,
                self.bounds,
                ExternalAgents(
                    np.concatenate(others_p), np.concatenate(others_v), np.concatenate(others_r)
                ),
            )
            g.step(dt, ctx)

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
