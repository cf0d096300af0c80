"""Scenarios are data: arena, obstacles, robots' starts and goals, agents, limits, seed.

A :class:`Scenario` is a frozen dataclass, loadable from YAML (:func:`load_scenario`) and
validated on construction: an unknown key, a negative size, a start or goal inside an
obstacle or outside the arena raises :class:`navkit.config.ConfigError` naming the field.
Nothing is silently fixed.

Families (:func:`make_scenario`), each a pure function of ``(family, seed)``:

==============  =================================================================
``empty``       10 m x 10 m, no obstacles; start-goal distance 4-6 m.
``static4``     as the paper's static scenes: 4 random discs and boxes.
``static16``    16 random obstacles.
``static24``    24 random obstacles.
``dyn4x4``      4 static obstacles and 4 pedestrians (ORCA and social force) crossing.
``ped6``        6 pedestrians (ORCA and social force), no static obstacles.
``agents8``     8 robots swapping across a circle (self-play), 4 static obstacles.
``long_routes`` 20 m x 20 m, a 12-16 m route, 8 obstacles, 25-35 wandering pedestrians.
``long_routes_static`` the same routes and obstacles without pedestrians.
==============  =================================================================

Map families (:data:`MAP_FAMILIES`): the shipped building maps (``navkit/data/maps``,
:mod:`navkit.maps`) with ``route: auto``; the seed picks one of the family's routes
(:data:`MAP_ROUTES`, ``seed % n``) and, for the crowd families, the pedestrians.

===================  ============================================================
``office``           office floor, 24 m x 16 m, 8 rooms off a corridor; 3 routes.
``warehouse``        warehouse, 30 m x 20 m, racks with 1.6 m aisles; 3 routes.
``hall``             hall, 20 m x 20 m, 16 pillars and two screens; 2 routes.
``warehouse_crowd``  2 warehouse routes with 25-35 social-force pedestrians.
``hall_crowd``       the 2 hall routes with 25-35 social-force pedestrians.
===================  ============================================================

Together they are 8 static routes and 4 crowded ones, as the paper's Table III.
``<family>_route<k>`` (e.g. ``office_route1``, ``hall_crowd_route0``) is route ``k`` of a map
family for every seed (the seed then only varies the pedestrians of a crowd family), for
tables with one row per route.

Random obstacles: half are placed near the start-goal segment (within 1.2 m of it) so they
matter, the rest uniformly; none within 0.6 m of the start or goal. Every generated scene is
checked for a collision-free corridor between start and goal on a grid inflated by the
robot's half-width plus 0.05 m; a seed without one is redrawn (deterministically).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from navkit.agents import AgentSpec
from navkit.config import ConfigError, from_mapping, require, to_mapping
from navkit.geometry import (
    box_collides,
    mark_near_obstacles,
    point_circle_distance,
    point_rect_distance,
    wrap_angle,
)
from navkit.robot import RobotConfig, footprint_box
from navkit.routes import ROUTE_MODES, RouteConfig

if TYPE_CHECKING:
    from navkit.maps import OccupancyMap

Pose = tuple[float, float, float]

MAX_TIME_LIMIT = 3600.0
"""Longest episode a scenario may ask for [s] (36,000 control steps at 0.1 s): a larger
``time_limit`` is a typo, and a robot that never arrives would otherwise run for days."""

MAX_ARENA_SIDE = 500.0
"""Largest arena side [m]; the sensors' and planners' world grids are sized from the arena."""


@dataclass(frozen=True)
class RobotSpec:
    """One planner-driven robot: start and goal poses (x, y, theta) [m, m, rad]."""

    start: tuple[float, float, float]
    goal: tuple[float, float, float]


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scene."""

    robots: tuple[RobotSpec, ...]
    """The planner-driven robots (one in most scenes; several for self-play)."""
    arena: tuple[float, float] = (10.0, 10.0)
    """Arena width and height [m]; the arena is [0, w] x [0, h]."""
    walls: bool = True
    """Whether the arena border is a wall (seen by the laser, collides)."""
    circles: tuple[tuple[float, float, float], ...] = ()
    """Static discs (cx, cy, r) [m]."""
    rects: tuple[tuple[float, float, float, float, float], ...] = ()
    """Static boxes (cx, cy, length, width, yaw) [m, m, m, m, rad]."""
    agents: tuple[AgentSpec, ...] = ()
    """Moving agents (pedestrians, non-controlled robots)."""
    agents_see_robots: bool = True
    """Whether reactive agents see (and avoid) the planner-driven robots."""
    agent_params: dict[str, dict[str, Any]] = field(default_factory=dict, hash=False)
    """Per behaviour model, options for it (e.g. ``orca: {time_horizon: 3.0}``)."""
    time_limit: float = 60.0
    """Episode timeout [s], at most :data:`MAX_TIME_LIMIT`."""
    goal_tolerance: float = 0.2
    """Goal reached when the rear-axle centre is within this distance [m] of the goal."""
    robot: RobotConfig = field(default_factory=RobotConfig)
    """Robot geometry and limits (all robots of the scene share them)."""
    map: str | None = None
    """A ROS ``map_server`` YAML file (:mod:`navkit.maps`) as the static world, the circles
    and boxes on top; the arena is then the map's extent. A relative path in a scenario file
    is relative to that file."""
    route: str | tuple[tuple[float, float], ...] = "none"
    """Global route (:mod:`navkit.routes`): ``none`` (planners get the goal itself), ``auto``
    (the global planner's route on the known static world) or waypoints ``[[x, y], ...]``
    [m] between the start and the goal (one-robot scenes)."""
    route_config: RouteConfig = field(default_factory=RouteConfig)
    """Global planner and sub-goal parameters."""
    name: str = "custom"
    family: str = "custom"
    seed: int = 0

    def __post_init__(self) -> None:
        w, h = self.arena
        require(w > 0 and h > 0, "arena", f"width and height must be positive, got {self.arena}")
        require(
            w <= MAX_ARENA_SIDE and h <= MAX_ARENA_SIDE,
            "arena",
            f"width and height must be at most {MAX_ARENA_SIDE:g} m, got {self.arena}",
        )
        require(
            0 < self.time_limit <= MAX_TIME_LIMIT,
            "time_limit",
            f"must be in (0, {MAX_TIME_LIMIT:g}] s, got {self.time_limit}",
        )
        require(self.goal_tolerance > 0, "goal_tolerance", "must be positive")
        require(len(self.robots) >= 1, "robots", "at least one robot is required")
        size = max(w, h)

        def inside(x: float, y: float) -> bool:
            return 0.0 <= x <= w and 0.0 <= y <= h

        for i, c in enumerate(self.circles):
            require(
                0 < c[2] <= size, f"circles[{i}]", f"radius must be in (0, {size:g}], got {c[2]}"
            )
            require(inside(c[0], c[1]), f"circles[{i}]", f"centre {c[:2]} is outside the arena")
        for i, r in enumerate(self.rects):
            require(
                0 < r[2] <= 2 * size and 0 < r[3] <= 2 * size,
                f"rects[{i}]",
                f"length and width must be in (0, {2 * size:g}], got {r[2]}, {r[3]}",
            )
            require(inside(r[0], r[1]), f"rects[{i}]", f"centre {r[:2]} is outside the arena")
        from navkit.agents import AGENT_MODELS

        for model in self.agent_params:
            require(
                model in AGENT_MODELS,
                f"agent_params.{model}",
                f"unknown behaviour model; known models are {sorted(AGENT_MODELS)}",
            )
        circles = np.array(self.circles, dtype=float).reshape(-1, 3)
        rects = np.array(self.rects, dtype=float).reshape(-1, 5)
        if isinstance(self.route, str):
            require(
                self.route in ROUTE_MODES,
                "route",
                f"must be one of {list(ROUTE_MODES)} or a list of [x, y] waypoints, "
                f"got {self.route!r}",
            )
        else:
            require(
                len(self.robots) == 1,
                "route",
                "explicit waypoints need a one-robot scene (use route: auto for several)",
            )
            for j, wp in enumerate(self.route):
                require(inside(*wp), f"route[{j}]", f"{wp} is outside the arena")
        grid = self.occupancy_map()
        if grid is not None:
            _check_map_arena(self, grid)
        for i, rs in enumerate(self.robots):
            for what in ("start", "goal"):
                pose = getattr(rs, what)
                where = f"robots[{i}].{what}"
                box = footprint_box(self.robot, *pose)
                _check_box_in_arena(box, w, h, where, pose)
                if box_collides(box, circles, rects):
                    raise ConfigError(
                        f"{where}: the robot at {tuple(pose)} overlaps "
                        f"{_which_obstacle(box, circles, rects)}"
                    )
                if grid is not None:
                    _check_box_on_map(grid, box, where, pose)
        for i, a in enumerate(self.agents):
            for j, wp in enumerate(a.waypoints):
                require(inside(*wp), f"agents[{i}].waypoints[{j}]", f"{wp} is outside the arena")
            where = f"agents[{i}].start"
            p = np.array(a.start, dtype=float)
            require(
                a.radius <= p[0] <= w - a.radius and a.radius <= p[1] <= h - a.radius,
                where,
                f"{a.start} is outside the arena",
            )
            if len(circles) and (point_circle_distance(p[None], circles) < a.radius).any():
                raise ConfigError(f"{where}: agent at {a.start} overlaps a static disc")
            if len(rects) and (point_rect_distance(p[None], rects) < a.radius).any():
                raise ConfigError(f"{where}: agent at {a.start} overlaps a static box")
            if grid is not None and _disc_clearance_on_map(grid, p, a.radius) <= 0.0:
                raise ConfigError(
                    f"{where}: agent at {a.start} overlaps an occupied or unknown cell of "
                    f"map {self.map!r}"
                )
        if grid is not None and any(a.model == "orca" for a in self.agents):
            raise ConfigError(
                "agents: ORCA agents cannot see map walls yet; use model social_force "
                "(or waypoint) in a scene with a map"
            )

    def occupancy_map(self) -> OccupancyMap | None:
        """The scene's :class:`~navkit.maps.OccupancyMap` (loaded once per file), or None."""
        if self.map is None:
            return None
        from navkit.maps import cached_map

        return cached_map(self.map)

    @property
    def circles_array(self) -> np.ndarray:
        return np.array(self.circles, dtype=float).reshape(-1, 3)

    @property
    def rects_array(self) -> np.ndarray:
        return np.array(self.rects, dtype=float).reshape(-1, 5)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (what :func:`save_scenario` writes)."""
        out: dict[str, Any] = to_mapping(self)
        return out


def _check_box_in_arena(box: np.ndarray, w: float, h: float, where: str, pose: Any) -> None:
    from navkit.geometry import rect_corners

    c = rect_corners(box[None])[0]
    if c[:, 0].min() < 0 or c[:, 1].min() < 0 or c[:, 0].max() > w or c[:, 1].max() > h:
        raise ConfigError(
            f"{where}: the robot at {tuple(pose)} is not inside the arena [0, {w}] x [0, {h}]"
        )


def _check_map_arena(sc: Scenario, grid: OccupancyMap) -> None:
    if abs(sc.arena[0] - grid.width) > 1e-6 or abs(sc.arena[1] - grid.height) > 1e-6:
        raise ConfigError(
            f"arena: {sc.arena} differs from the extent ({grid.width:g}, {grid.height:g}) m of "
            f"map {sc.map!r}; leave arena out of a scene with a map"
        )


def _check_box_on_map(grid: OccupancyMap, box: np.ndarray, where: str, pose: Any) -> None:
    """Refuse a footprint that touches a solid cell, naming the cell and its state."""
    from navkit.geometry import rect_corners
    from navkit.maps import OCCUPIED

    if grid.box_clearance(box) > 0.0:
        return
    h = grid.resolution
    c = rect_corners(box[None])[0]
    i0, j0 = np.floor(c.min(axis=0) / h).astype(int)
    i1, j1 = np.floor(c.max(axis=0) / h).astype(int)
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            inside = 0 <= i < grid.nx and 0 <= j < grid.ny
            state = int(grid.cells[i, j]) if inside else -1
            if inside and state == 0:
                continue
            cell = np.array([[(i + 0.5) * h, (j + 0.5) * h, h, h, 0.0]])
            if box_collides(box, np.zeros((0, 3)), cell):
                what = "occupied" if state == OCCUPIED else "unknown"
                raise ConfigError(
                    f"{where}: the robot at {tuple(pose)} overlaps an {what} cell "
                    f"({i}, {j}) of map {grid.source!r}"
                )
    raise ConfigError(
        f"{where}: the robot at {tuple(pose)} touches a solid cell of map {grid.source!r}"
    )


def _disc_clearance_on_map(grid: OccupancyMap, p: np.ndarray, radius: float) -> float:
    c = grid.cell_of(float(p[0]), float(p[1]))
    if c is None:
        return 0.0
    return float(grid.distance[c]) - grid.resolution / math.sqrt(2.0) - radius


def _which_obstacle(box: np.ndarray, circles: np.ndarray, rects: np.ndarray) -> str:
    for j in range(len(circles)):
        if box_collides(box, circles[j : j + 1], rects[:0]):
            return f"obstacle circles[{j}] = {tuple(float(v) for v in circles[j])}"
    for j in range(len(rects)):
        if box_collides(box, circles[:0], rects[j : j + 1]):
            return f"obstacle rects[{j}] = {tuple(float(v) for v in rects[j])}"
    return "an obstacle"


# ---------------------------------------------------------------------------------------
# YAML
# ---------------------------------------------------------------------------------------


def scenario_from_dict(
    data: Any, where: str = "scenario", base: str | Path | None = None
) -> Scenario:
    """Validate and build a :class:`Scenario` from plain data (e.g. parsed YAML).

    With a ``map``, a relative map path is taken relative to ``base`` (the scenario file's
    folder) and a missing ``arena`` is the map's extent."""
    if isinstance(data, dict) and isinstance(data.get("map"), str):
        from navkit.maps import cached_map

        data = dict(data)
        mp = Path(data["map"])
        if not mp.is_absolute() and base is not None:
            mp = Path(base) / mp
        data["map"] = str(mp)
        try:
            grid = cached_map(mp)
        except ConfigError as e:
            raise ConfigError(f"{where}: map: {e}") from None
        data.setdefault("arena", [grid.width, grid.height])
    return from_mapping(Scenario, data, where)


def load_scenario(path: str | Path) -> Scenario:
    """Load a scenario YAML file; errors name the file and the field.

    Strict YAML (:func:`navkit.io.load_yaml`): a key given twice, a binary file or a folder is
    refused rather than read with the last value winning.
    """
    from navkit.io import load_yaml

    p = Path(path)
    data = load_yaml(p, "scenario file")
    if data is None:
        raise ConfigError(f"{p}: the file is empty")
    return scenario_from_dict(data, where=str(p), base=p.parent)


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    """Write ``scenario`` as YAML that :func:`load_scenario` reads back identically."""
    import yaml

    Path(path).write_text(yaml.safe_dump(scenario.to_dict(), sort_keys=False))


# ---------------------------------------------------------------------------------------
# Families
# ---------------------------------------------------------------------------------------

FAMILIES: dict[str, str] = {
    "empty": "10 m x 10 m, no obstacles, one robot, start-goal 4-6 m",
    "static4": "4 random static obstacles (discs and boxes)",
    "static16": "16 random static obstacles",
    "static24": "24 random static obstacles",
    "dyn4x4": "4 static obstacles + 4 crossing pedestrians (ORCA and social force)",
    "ped6": "6 crossing pedestrians (ORCA and social force), no static obstacles",
    "agents8": "8 robots swapping across a circle (self-play), 4 static obstacles",
    "long_routes": "20 m x 20 m, 12-16 m route, 8 obstacles, 25-35 wandering pedestrians",
    "long_routes_static": "the long routes and obstacles without pedestrians",
}

MAP_FAMILIES: dict[str, str] = {
    "office": "office floor map (24 m x 16 m, 8 rooms off a corridor), 3 routes, route auto",
    "warehouse": "warehouse map (30 m x 20 m, racks and 1.6 m aisles), 3 routes, route auto",
    "hall": "hall map (20 m x 20 m, 16 pillars), 2 routes, route auto",
    "warehouse_crowd": "warehouse map, 2 routes, 25-35 social-force pedestrians, route auto",
    "hall_crowd": "hall map, 2 routes, 25-35 social-force pedestrians, route auto",
}

MAPS_DIR = Path(__file__).parent / "data" / "maps"
"""The shipped building maps (``<name>.yaml`` and ``<name>.png``, :mod:`navkit.maps`)."""

#: Routes (start, goal) of the map families, in scene coordinates [m, m, rad]; a family's
#: seed picks route ``seed % len(routes)``. Together: 8 static routes and 4 crowded ones.
MAP_ROUTES: dict[str, tuple[tuple[Pose, Pose], ...]] = {
    "office": (
        ((2.0, 6.0, 0.0), (21.0, 15.0, math.pi / 2)),
        ((9.5, 1.7, math.pi / 2), (16.5, 11.5, math.pi / 2)),
        ((23.0, 8.5, math.pi), (2.5, 15.0, math.pi / 2)),
    ),
    "warehouse": (
        ((2.0, 5.5, math.pi / 2), (14.1, 15.5, math.pi / 2)),
        ((28.5, 11.0, math.pi), (6.3, 4.5, -math.pi / 2)),
        ((2.5, 19.3, 0.0), (24.5, 1.7, 0.0)),
    ),
    "hall": (
        ((2.0, 2.0, math.pi / 4), (19.0, 19.0, math.pi / 4)),
        ((2.0, 18.5, 0.0), (18.5, 2.5, -math.pi / 2)),
    ),
    "warehouse_crowd": (
        ((2.0, 5.5, math.pi / 2), (14.1, 15.5, math.pi / 2)),
        ((2.5, 19.3, 0.0), (24.5, 1.7, 0.0)),
    ),
    "hall_crowd": (
        ((2.0, 2.0, math.pi / 4), (19.0, 19.0, math.pi / 4)),
        ((2.0, 18.5, 0.0), (18.5, 2.5, -math.pi / 2)),
    ),
}


def _sample_start_goal(
    rng: np.random.Generator, w: float, h: float, dmin: float, dmax: float, margin: float = 1.0
) -> tuple[Pose, Pose]:
    while True:
        s = rng.uniform((margin, margin), (w - margin, h - margin))
        g = rng.uniform((margin, margin), (w - margin, h - margin))
        d = float(np.hypot(*(g - s)))
        if dmin <= d <= dmax:
            heading = math.atan2(g[1] - s[1], g[0] - s[0])
            # Start roughly facing the goal (+-45 deg), goal heading along the route.
            th0 = wrap_angle(heading + rng.uniform(-math.pi / 4, math.pi / 4))
            return (float(s[0]), float(s[1]), float(th0)), (
                float(g[0]),
                float(g[1]),
                float(heading),
            )


def _random_obstacles(
    rng: np.random.Generator,
    n: int,
    w: float,
    h: float,
    keep_clear: list[np.ndarray],
    near: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[list[tuple[float, float, float]], list[tuple[float, float, float, float, float]]]:
    """``n`` obstacles (about 60% discs r 0.15-0.4 m, 40% boxes 0.2-0.8 m), none within
    0.6 m (plus its size) of a ``keep_clear`` point; half near the segment ``near``."""
    circles: list[tuple[float, float, float]] = []
    rects: list[tuple[float, float, float, float, float]] = []
    pts = np.array(keep_clear).reshape(-1, 2)
    for k in range(n):
        for _ in range(200):
            if near is not None and k % 2 == 0:
                a, b = near
                t = rng.uniform(0.15, 0.85)
                nrm = np.array([-(b - a)[1], (b - a)[0]]) / max(np.hypot(*(b - a)), 1e-9)
                c = a + t * (b - a) + nrm * rng.uniform(-1.2, 1.2)
            else:
                c = rng.uniform((0.3, 0.3), (w - 0.3, h - 0.3))
            if rng.uniform() < 0.6:
                r = rng.uniform(0.15, 0.4)
                extent = r
                cand: Any = ("c", (float(c[0]), float(c[1]), float(r)))
            else:
                ln, wd = rng.uniform(0.2, 0.8, size=2)
                extent = 0.5 * math.hypot(ln, wd)
                cand = (
                    "r",
                    (
                        float(c[0]),
                        float(c[1]),
                        float(ln),
                        float(wd),
                        float(rng.uniform(-math.pi, math.pi)),
                    ),
                )
            if not (extent < c[0] < w - extent and extent < c[1] < h - extent):
                continue
            if len(pts) and np.hypot(*(pts - c).T).min() < 0.6 + extent:
                continue
            (circles if cand[0] == "c" else rects).append(cand[1])
            break
    return circles, rects


def corridor_exists(scenario: Scenario, start: Pose, goal: Pose, resolution: float = 0.05) -> bool:
    """Whether start and goal lie in one free component of the grid of the arena with
    obstacles inflated by the robot's half-width plus 0.05 m (a necessary condition for a
    feasible route, cheap enough to check every generated scene)."""
    from scipy import ndimage

    w, h = scenario.arena
    nx, ny = math.ceil(w / resolution), math.ceil(h / resolution)
    xs = (np.arange(nx) + 0.5) * resolution
    ys = (np.arange(ny) + 0.5) * resolution
    infl = 0.5 * scenario.robot.width + 0.05
    near = np.zeros((nx, ny), dtype=bool)
    mark_near_obstacles(near, resolution, scenario.circles_array, scenario.rects_array, infl)
    free = ~near
    if scenario.walls:
        free &= (xs[:, None] > infl) & (ys[None, :] > infl)
        free &= (xs[:, None] < w - infl) & (ys[None, :] < h - infl)
    labels, _ = ndimage.label(free)

    def lab(p: Pose) -> int:
        i = min(max(int(p[0] / resolution), 0), nx - 1)
        j = min(max(int(p[1] / resolution), 0), ny - 1)
        return int(labels[i, j])

    a, b = lab(start), lab(goal)
    return a != 0 and a == b


def _pedestrians(
    rng: np.random.Generator,
    n: int,
    w: float,
    h: float,
    route: tuple[Pose, Pose],
    circles: list[Any],
    rects: list[Any],
    models: tuple[str, ...],
    avoid: list[np.ndarray],
) -> list[AgentSpec]:
    """``n`` pedestrians crossing the route: start on one side of it, goal mirrored on the
    other side, walking back and forth (``pingpong``). Preferred speed 0.3-0.7 m/s, radius
    0.15-0.25 m. Starts do not overlap each other, obstacles, or the robots' starts and goals
    (0.6 m clearance)."""
    s = np.array(route[0][:2])
    g = np.array(route[1][:2])
    d = g - s
    length = float(np.hypot(*d))
    u = d / length
    nrm = np.array([-u[1], u[0]])
    cs = np.array(circles, dtype=float).reshape(-1, 3)
    rs = np.array(rects, dtype=float).reshape(-1, 5)
    specs: list[AgentSpec] = []
    placed: list[np.ndarray] = []
    for k in range(n):
        for _ in range(500):
            radius = float(rng.uniform(0.15, 0.25))
            along = s + u * length * rng.uniform(0.2, 0.8)
            side = rng.choice((-1.0, 1.0))
            off = rng.uniform(1.5, 3.0)
            p0 = along + side * off * nrm + u * rng.uniform(-0.5, 0.5)
            p1 = along - side * off * nrm + u * rng.uniform(-0.5, 0.5)
            ok = True
            for p in (p0, p1):
                if not (
                    radius + 0.1 < p[0] < w - radius - 0.1
                    and radius + 0.1 < p[1] < h - radius - 0.1
                ):
                    ok = False
                elif len(cs) and (point_circle_distance(p[None], cs) < radius + 0.1).any():
                    ok = False
                elif len(rs) and (point_rect_distance(p[None], rs) < radius + 0.1).any():
                    ok = False
            if not ok:
                continue
            if any(np.hypot(*(q - p0)) < 0.6 + radius for q in avoid):
                continue
            if any(np.hypot(*(q - p0)) < 2 * 0.25 + 0.1 for q in placed):
                continue
            placed.append(p0)
            specs.append(
                AgentSpec(
                    start=(float(p0[0]), float(p0[1])),
                    waypoints=((float(p1[0]), float(p1[1])), (float(p0[0]), float(p0[1]))),
                    model=models[k % len(models)],
                    speed=float(rng.uniform(0.3, 0.7)),
                    radius=radius,
                    on_arrival="loop",
                )
            )
            break
    return specs


#: Behaviour models of the paper's pedestrians; families alternate between them.
PEDESTRIAN_MODELS: tuple[str, ...] = ("orca", "social_force")


def make_scenario(
    family: str, seed: int, pedestrian_models: tuple[str, ...] | None = None
) -> Scenario:
    """The scenario of ``family`` for ``seed`` (a pure function of both).

    ``pedestrian_models`` overrides the behaviour models of generated pedestrians (the
    default alternates ORCA and social force, as the paper's scenes).
    """
    if family in MAP_FAMILIES:
        return _map_scenario(family, seed)
    one = map_route_family(family)
    if one is not None:
        return _map_scenario(one[0], seed, one[1])
    if family not in FAMILIES:
        raise ConfigError(
            f"scenario: unknown family {family!r}; known families are "
            f"{sorted(FAMILIES) + sorted(MAP_FAMILIES)} (or give a path to a YAML file)"
        )
    models = pedestrian_models or PEDESTRIAN_MODELS
    for attempt in range(1000):
        # The static long routes share their routes and obstacles with the crowded ones.
        key = "long_routes" if family == "long_routes_static" else family
        rng = np.random.default_rng([seed, attempt, sum(map(ord, key))])
        sc = _generate(family, seed, rng, models)
        if sc is None:
            continue
        if all(corridor_exists(sc, r.start, r.goal) for r in sc.robots):
            return sc
    raise ConfigError(f"scenario: could not generate {family} for seed {seed}")


def map_route_family(name: str) -> tuple[str, int] | None:
    """``"office_route1"`` -> ``("office", 1)``: one route of a map family for every seed (a
    report's per-route rows); None for any other name. A route index that the family does not
    have raises :class:`ConfigError`."""
    family, sep, index = name.rpartition("_route")
    if not sep or family not in MAP_FAMILIES or not index.isdigit():
        return None
    k = int(index)
    if k >= len(MAP_ROUTES[family]):
        raise ConfigError(
            f"scenario {name!r}: {family} has routes 0-{len(MAP_ROUTES[family]) - 1}, not {k}"
        )
    return family, k


def is_family(name: str) -> bool:
    """Whether ``name`` is a generated family, a map family or one route of a map family."""
    return name in FAMILIES or name in MAP_FAMILIES or map_route_family(name) is not None


def _map_scenario(family: str, seed: int, route: int | None = None) -> Scenario:
    """A map family's scene: the shipped map, route ``seed % n`` (or ``route``) with
    ``route: auto`` and, for the crowd families, 25-35 social-force pedestrians walking back
    and forth between two points in sight of each other (the map's walls are boxes to them)."""
    name = family.removesuffix("_crowd")
    routes = MAP_ROUTES[family]
    start, goal = routes[seed % len(routes) if route is None else route]
    label = family if route is None else f"{family}_route{route}"
    sc = scenario_from_dict(
        {
            "map": str(MAPS_DIR / f"{name}.yaml"),
            "robots": [{"start": list(start), "goal": list(goal)}],
            "route": "auto",
            "time_limit": 180.0,
            "name": f"{label}-{seed}",
            "family": label,
            "seed": seed,
        },
        where=f"scenario {family}",
    )
    if not family.endswith("_crowd"):
        return sc
    grid = sc.occupancy_map()
    assert grid is not None
    rng = np.random.default_rng([seed, sum(map(ord, family))])
    n = int(rng.integers(25, 36))
    keep = np.array([start[:2], goal[:2]])
    agents: list[AgentSpec] = []
    placed: list[np.ndarray] = []
    for _ in range(200 * n):
        if len(agents) == n:
            break
        radius = float(rng.uniform(0.15, 0.25))
        p0 = rng.uniform((0.0, 0.0), sc.arena)
        if _disc_clearance_on_map(grid, p0, radius + 0.2) <= 0.0:
            continue
        if np.hypot(*(keep - p0).T).min() < 1.5:
            continue
        if any(np.hypot(*(q - p0)) < 0.8 for q in placed):
            continue
        ang = rng.uniform(-math.pi, math.pi)
        p1 = p0 + rng.uniform(2.0, 6.0) * np.array((math.cos(ang), math.sin(ang)))
        if not (0.0 < p1[0] < sc.arena[0] and 0.0 < p1[1] < sc.arena[1]):
            continue
        pts = p0[None] + np.linspace(0.0, 1.0, 40)[:, None] * (p1 - p0)[None]
        if min(_disc_clearance_on_map(grid, q, radius + 0.1) for q in pts) <= 0.0:
            continue
        placed.append(p0)
        agents.append(
            AgentSpec(
                start=(float(p0[0]), float(p0[1])),
                waypoints=((float(p1[0]), float(p1[1])), (float(p0[0]), float(p0[1]))),
                model="social_force",
                speed=float(rng.uniform(0.3, 0.7)),
                radius=radius,
                on_arrival="loop",
            )
        )
    return replace(sc, agents=tuple(agents))


def _generate(
    family: str, seed: int, rng: np.random.Generator, models: tuple[str, ...]
) -> Scenario | None:
    base: dict[str, Any] = {"name": f"{family}-{seed}", "family": family, "seed": seed}
    w = h = 10.0
    if family in ("empty", "static4", "static16", "static24", "dyn4x4", "ped6"):
        start, goal = _sample_start_goal(rng, w, h, 4.0, 6.0)
        n_obs = {"empty": 0, "static4": 4, "static16": 16, "static24": 24, "dyn4x4": 4, "ped6": 0}[
            family
        ]
        keep = [np.array(start[:2]), np.array(goal[:2])]
        circles, rects = _random_obstacles(
            rng, n_obs, w, h, keep, (np.array(start[:2]), np.array(goal[:2]))
        )
        agents: list[AgentSpec] = []
        n_ped = {"dyn4x4": 4, "ped6": 6}.get(family, 0)
        if n_ped:
            agents = _pedestrians(rng, n_ped, w, h, (start, goal), circles, rects, models, keep)
            if len(agents) < n_ped:
                return None
        time_limit = 60.0
        robots: tuple[RobotSpec, ...] = (RobotSpec(start, goal),)
    elif family == "agents8":
        centre = np.array((w / 2, h / 2))
        radius = rng.uniform(2.2, 2.8)
        phase = rng.uniform(0, 2 * math.pi)
        robots_l = []
        for k in range(8):
            a = phase + 2 * math.pi * k / 8 + rng.uniform(-0.1, 0.1)
            p = centre + radius * np.array((math.cos(a), math.sin(a)))
            q = centre - radius * np.array((math.cos(a), math.sin(a)))
            th = math.atan2(q[1] - p[1], q[0] - p[0])
            robots_l.append(
                RobotSpec((float(p[0]), float(p[1]), th), (float(q[0]), float(q[1]), th))
            )
        robots = tuple(robots_l)
        keep = [np.array(r.start[:2]) for r in robots] + [np.array(r.goal[:2]) for r in robots]
        # Obstacles away from the robots' circle ends: inside the ring but off-centre.
        circles, rects = _random_obstacles(rng, 4, w, h, keep, None)
        agents = []
        time_limit = 60.0
    elif family in ("long_routes", "long_routes_static"):
        w = h = 20.0
        start, goal = _sample_start_goal(rng, w, h, 12.0, 16.0, margin=2.0)
        keep = [np.array(start[:2]), np.array(goal[:2])]
        circles, rects = _random_obstacles(
            rng, 8, w, h, keep, (np.array(start[:2]), np.array(goal[:2]))
        )
        n_ped = int(rng.integers(25, 36))
        agents = _pedestrians(rng, n_ped, w, h, (start, goal), circles, rects, models, keep)
        if len(agents) < n_ped:
            return None
        agents = [replace(a, on_arrival="new_goal") for a in agents]
        if family == "long_routes_static":
            agents = []
        time_limit = 120.0
        robots = (RobotSpec(start, goal),)
    else:  # pragma: no cover - guarded by make_scenario
        raise AssertionError(family)
    try:
        return Scenario(
            robots=robots,
            arena=(w, h),
            circles=tuple(circles),
            rects=tuple(rects),
            agents=tuple(agents),
            time_limit=time_limit,
            **base,
        )
    except ConfigError:
        return None


VARIANT_SEP = "@"
"""``family@key=value;...`` is a scenario variant: the family's (or file's) scene with robot
limits overridden (e.g. ``static16@max_speed=0.4`` for the speed-robustness sweep)."""


def split_variant(name: str) -> tuple[str, dict[str, str]]:
    """``"static16@max_speed=0.4"`` -> ``("static16", {"max_speed": "0.4"})``."""
    base, sep, rest = name.partition(VARIANT_SEP)
    opts: dict[str, str] = {}
    if sep:
        for item in rest.split(";"):
            k, eq, v = item.partition("=")
            if not eq or not k.strip():
                raise ConfigError(f"scenario {name!r}: variant {item!r} is not key=value")
            opts[k.strip()] = v.strip()
    return base, opts


def resolve_scenario(name_or_path: str, seed: int) -> Scenario:
    """A family name (generated for ``seed``) or a path to a scenario YAML file, optionally a
    variant (``static16@max_speed=0.4``: keys are :class:`~navkit.robot.RobotConfig` fields;
    an unknown key or invalid value raises :class:`ConfigError` naming the known ones)."""
    base, opts = split_variant(name_or_path)
    if is_family(base):
        sc = make_scenario(base, seed)
    elif base.endswith((".yaml", ".yml")) or Path(base).exists():
        sc = load_scenario(base)
    else:
        raise ConfigError(
            f"scenario: unknown family {base!r}; known families are "
            f"{sorted(FAMILIES) + sorted(MAP_FAMILIES)} (or give a path to a YAML file)"
        )
    if not opts:
        return sc
    robot = from_mapping(
        RobotConfig, {**to_mapping(sc.robot), **opts}, where=f"scenario {name_or_path!r}: robot"
    )
    variant = name_or_path.partition(VARIANT_SEP)[2]
    return replace(sc, robot=robot, name=f"{sc.name}{VARIANT_SEP}{variant}")
