"""Global routes on the known map and the one sub-goal rule that feeds them to local planners.

This is Nav2's planner-server / controller split: a *global planner* finds a route through the
known static world (the map and the scene's circles and boxes), and the host hands any local
planner a *sub-goal* on that route as its goal (``Observation.goal`` and
``Observation.relative_goal``), so a planner steers toward the sub-goal without knowing that a
route exists. The episode still succeeds only at the scene's goal.

Global planner (:func:`plan_route`). A* on a grid of ``RouteConfig.resolution`` [m] cells
(8-connected, octile-distance heuristic) over the static world's distance field:

* the distance field is the Euclidean distance transform
  (:func:`scipy.ndimage.distance_transform_edt`) of the solid cells (map cells, rasterised
  circles and boxes, arena walls) at the map's resolution, min-pooled to the planning cells
  (so a planning cell's value is a lower bound of the clearance of every point in it);
* a cell is traversable when its clearance is at least ``inflation`` [m] (the robot's
  half-width plus a margin: the grid inflated by the footprint); within ``relax_radius`` [m] of
  the start and the goal any cell clear of solid cells is, so a robot parked near a wall can
  leave;
* a step costs its length times ``1 + weight * max(0, 1 - (d - inflation) / (preferred -
  inflation))``, ``d`` the clearance of the cell entered: routes keep to the middle of
  corridors and doors up to ``preferred_clearance`` [m] from walls;
* the cell path is shortened by line of sight: a vertex is dropped when the straight segment
  that replaces it keeps at least the smallest clearance of the cells it replaces (the
  shortcut never passes closer to a wall than the A* path did, unlike plain Theta*).

Why hand-written (numba) rather than a library: scipy's ``csgraph.dijkstra`` needs the grid
as a sparse graph (8 million edges for a 1000 x 1000 map: seconds to build), scikit-image's
MCP is not a dependency, and OMPL plans in continuous space with sampling (not
deterministic per seed without care, and 10-100x slower on a known grid). A* with a binary
heap in numba plans a 1000 x 1000 map in tens of milliseconds
(``benchmarks/bench_maps.py``).

Sub-goal rule (:class:`SubgoalTracker`, the only one in navkit):

1. the robot's *progress* ``s`` is its projection on the route, searched within 1.5 m ahead of
   the previous progress (it never decreases, so a route that passes one place twice is
   followed in order);
2. the sub-goal is the route's point at ``s + lookahead`` (``RouteConfig.lookahead`` [m]),
   with the route's heading there; at the route's end it is the scene's goal pose;
3. if the straight segment from the robot to that point is not clear of solid cells by
   ``sight_clearance`` [m], the sub-goal is pulled back along the route (0.1 m steps) to the
   farthest point that is (a learned planner is never handed a goal behind a wall);
4. the route is *blocked* when the robot is more than ``replan_distance`` [m] from its
   projection or even its projection point is out of sight: then the global planner re-plans
   from the robot's position (at most once per ``replan_period`` [s]); a failed re-plan keeps
   the old route and is counted as the status ``route_no_path``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

from navkit.config import ConfigError, require
from navkit.geometry import FloatArray
from navkit.paths import TrackedPath
from navkit.planning import PathPlan

if TYPE_CHECKING:
    from navkit.maps import OccupancyMap
    from navkit.scenarios import Scenario

ROUTE_MODES = ("none", "auto")
"""``route`` values of a scenario or of ``--route`` other than explicit waypoints."""

NO_ROUTE_STATUS = "route_no_path"
"""The plan status counted when the global planner finds no route."""


@dataclass(frozen=True)
class RouteConfig:
    """Global planner and sub-goal parameters (module docstring)."""

    lookahead: float = 2.0
    """Distance [m] of the sub-goal ahead of the robot's projection on the route."""
    resolution: float = 0.1
    """Planning cell side [m] (at least the map's resolution)."""
    inflation: float = 0.2
    """Least clearance [m] of a route cell from solid cells (half-width 0.1 m + 0.1 m)."""
    preferred_clearance: float = 0.6
    """Clearance [m] beyond which a cell costs no more than its length."""
    weight: float = 2.0
    """Extra cost factor of a cell at the least clearance."""
    relax_radius: float = 0.5
    """Within this distance [m] of the start and the goal, ``inflation`` is not required."""
    sight_clearance: float = 0.12
    """Clearance [m] the segment from the robot to its sub-goal must keep."""
    replan_distance: float = 1.0
    """Distance [m] from the route beyond which the route counts as blocked."""
    replan_period: float = 1.0
    """Least time [s] between two re-plans."""

    def __post_init__(self) -> None:
        for name in ("lookahead", "resolution", "replan_distance", "replan_period"):
            v = getattr(self, name)
            require(v > 0, name, f"must be positive, got {v}")
        for name in ("inflation", "weight", "relax_radius", "sight_clearance"):
            v = getattr(self, name)
            require(v >= 0, name, f"must be >= 0, got {v}")
        require(
            self.preferred_clearance > self.inflation,
            "preferred_clearance",
            f"must exceed inflation ({self.preferred_clearance} <= {self.inflation})",
        )


class Route:
    """A global route: a polyline of poses from the start to the goal, with the robot's
    monotone progress on it."""

    def __init__(self, poses: FloatArray) -> None:
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        if len(poses) < 2:
            raise ConfigError(f"route: needs at least 2 poses, got {len(poses)}")
        self.poses = poses
        self._track = TrackedPath(PathPlan(poses))

    @classmethod
    def straight(cls, start: FloatArray, goal: FloatArray) -> Route:
        """The segment from ``start`` (x, y, ...) to ``goal`` (x, y, ...)."""
        a = np.asarray(start[:2], dtype=float)
        b = np.asarray(goal[:2], dtype=float)
        d = b - a
        heading = math.atan2(d[1], d[0]) if np.hypot(*d) > 1e-9 else 0.0
        return cls(np.array([[a[0], a[1], heading], [b[0], b[1], heading]]))

    @classmethod
    def through(cls, points: FloatArray) -> Route:
        """The polyline through ``points`` ``(N, 2)`` [m], each pose heading along the
        segment that leaves it (the last along the segment that reaches it)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        keep = np.concatenate(([True], np.hypot(*np.diff(p, axis=0).T) > 1e-9))
        p = p[keep]
        if len(p) < 2:
            p = np.vstack((p[:1], p[:1] + np.array([1e-6, 0.0])))
        d = np.diff(p, axis=0)
        th = np.arctan2(d[:, 1], d[:, 0])
        th = np.concatenate((th, th[-1:]))
        return cls(np.column_stack((p, th)))

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return self._track.length

    @property
    def progress(self) -> float:
        """The robot's arc-length progress [m] (never decreases)."""
        return self._track.progress

    def update(self, x: float, y: float, window: float = 1.5) -> float:
        """Project the robot at ``(x, y)`` [m] on the route; returns the progress [m]."""
        return self._track.update(x, y, window)

    def point_at(self, s: float) -> FloatArray:
        """The pose at arc length ``s`` [m] (clipped to the route)."""
        return self._track.point_at(min(max(s, 0.0), self._track.length))

    def local_goal(self, lookahead: float) -> tuple[FloatArray, bool]:
        """The pose ``lookahead`` [m] beyond the progress (heading of the route there) and
        whether it is the route's end."""
        s = self._track.progress + lookahead
        if s >= self._track.length - 1e-9:
            end = self._track.point_at(self._track.length)
            return end, True
        return self._track.point_at(s), False

    def distance_from(self, x: float, y: float) -> float:
        """Distance [m] from ``(x, y)`` to the route's point at the current progress."""
        p = self._track.point_at(self._track.progress)
        return math.hypot(p[0] - x, p[1] - y)


# ---------------------------------------------------------------------------------------
# The static world as a clearance grid
# ---------------------------------------------------------------------------------------


class ClearanceGrid:
    """Clearance [m] of planning cells of side ``h`` from the static world's solid cells
    (module docstring); ``dist[i, j]`` for the cell ``[i h, (i + 1) h] x [j h, (j + 1) h]``."""

    def __init__(self, dist: FloatArray, h: float) -> None:
        self.dist = np.ascontiguousarray(dist, dtype=np.float64)
        self.h = float(h)
        self.nx, self.ny = self.dist.shape

    def cell(self, x: float, y: float) -> tuple[int, int]:
        i = min(max(math.floor(x / self.h), 0), self.nx - 1)
        j = min(max(math.floor(y / self.h), 0), self.ny - 1)
        return i, j

    def clearance_at(self, x: float, y: float) -> float:
        return float(self.dist[self.cell(x, y)])

    def segment_clearance(self, a: FloatArray, b: FloatArray) -> float:
        """Least clearance [m] of the cells the segment ``a``-``b`` crosses."""
        return float(_segment_min(self.dist, a[0], a[1], b[0], b[1], self.h))


def solid_grid(
    scenario: Scenario, grid: OccupancyMap | None, resolution: float = 0.05
) -> tuple[NDArray[np.bool_], float]:
    """The static world's solid cells ``(nx, ny)`` and their side [m]: the map's cells (or an
    empty grid of ``resolution`` over the arena), with the scene's circles and boxes
    rasterised on top (a cell is solid when its centre lies within half a cell diagonal of
    the obstacle, so every cell the obstacle touches is)."""
    from navkit.geometry import mark_near_obstacles

    if grid is not None:
        solid = grid.solid.astype(bool)
        h = grid.resolution
    else:
        h = resolution
        w, ht = scenario.arena
        solid = np.zeros((math.ceil(w / h), math.ceil(ht / h)), dtype=bool)
    mark_near_obstacles(solid, h, scenario.circles_array, scenario.rects_array, h / math.sqrt(2.0))
    return solid, h


def clearance_grid(
    scenario: Scenario, grid: OccupancyMap | None, config: RouteConfig
) -> ClearanceGrid:
    """The :class:`ClearanceGrid` of a scene at ``config.resolution`` (or the map's, if
    coarser). The border of the grid counts as solid (the arena's walls, the map's edge)."""
    from scipy import ndimage

    solid, h = solid_grid(scenario, grid)
    padded = np.zeros((solid.shape[0] + 2, solid.shape[1] + 2), dtype=bool)
    padded[1:-1, 1:-1] = ~solid
    # Distance from each cell centre to the nearest solid cell centre, minus half a cell
    # diagonal: a lower bound of the distance from the cell centre to any solid square.
    fine = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * h - h / math.sqrt(2.0)
    fine = np.maximum(fine, 0.0)
    k = max(1, round(config.resolution / h))
    if k == 1:
        return ClearanceGrid(fine, h)
    nx, ny = math.ceil(fine.shape[0] / k), math.ceil(fine.shape[1] / k)
    full = np.zeros((nx * k, ny * k))
    full[: fine.shape[0], : fine.shape[1]] = fine
    # A planning cell's clearance is the least of its fine cells' minus the distance from a
    # fine cell centre to the far corner of the planning cell (a lower bound for every point).
    pooled = full.reshape(nx, k, ny, k).min(axis=(1, 3)) - (k - 1) * h / math.sqrt(2.0)
    return ClearanceGrid(np.maximum(pooled, 0.0), k * h)


# ---------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------


@njit(cache=True)
def _segment_min(
    dist: FloatArray, x0: float, y0: float, x1: float, y1: float, h: float
) -> float:  # pragma: no cover - compiled
    """Least ``dist`` over the cells the segment crosses (sampled every quarter cell)."""
    nx, ny = dist.shape
    length = math.hypot(x1 - x0, y1 - y0)
    n = max(int(length / (0.25 * h)), 1)
    best = math.inf
    for k in range(n + 1):
        t = k / n
        i = math.floor((x0 + t * (x1 - x0)) / h)
        j = math.floor((y0 + t * (y1 - y0)) / h)
        if i < 0 or j < 0 or i >= nx or j >= ny:
            return 0.0
        d = dist[i, j]
        if d < best:
            best = d
    return best


@njit(cache=True)
def _astar(
    dist: FloatArray,
    si: int,
    sj: int,
    gi: int,
    gj: int,
    h: float,
    inflation: float,
    preferred: float,
    weight: float,
    relax_cells: float,
) -> np.ndarray:  # pragma: no cover - compiled
    """Cell path ``(N, 2)`` from (si, sj) to (gi, gj) by A* (module docstring); empty when
    there is none."""
    nx, ny = dist.shape
    n = nx * ny
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.uint8)
    # Binary min-heap of (f, node) with lazy deletion.
    cap = 1024
    hf = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    size = 0
    s = si * ny + sj
    goal = gi * ny + gj
    g[s] = 0.0
    hf[0] = 0.0
    hn[0] = s
    size = 1
    di = (1, -1, 0, 0, 1, 1, -1, -1)
    dj = (0, 0, 1, -1, 1, -1, 1, -1)
    dl = (1.0, 1.0, 1.0, 1.0, math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0))
    span = max(preferred - inflation, 1e-9)
    r2 = relax_cells * relax_cells
    found = False
    while size > 0:
        # pop
        node = hn[0]
        size -= 1
        if size > 0:
            lf = hf[size]
            ln = hn[size]
            k = 0
            while True:
                c = 2 * k + 1
                if c >= size:
                    break
                if c + 1 < size and hf[c + 1] < hf[c]:
                    c += 1
                if hf[c] >= lf:
                    break
                hf[k] = hf[c]
                hn[k] = hn[c]
                k = c
            hf[k] = lf
            hn[k] = ln
        if closed[node]:
            continue
        closed[node] = 1
        if node == goal:
            found = True
            break
        ci = node // ny
        cj = node - ci * ny
        for m in range(8):
            ni = ci + di[m]
            nj = cj + dj[m]
            if ni < 0 or nj < 0 or ni >= nx or nj >= ny:
                continue
            nn = ni * ny + nj
            if closed[nn]:
                continue
            d = dist[ni, nj]
            if d < inflation:
                relaxed = (ni - si) * (ni - si) + (nj - sj) * (nj - sj) <= r2 or (ni - gi) * (
                    ni - gi
                ) + (nj - gj) * (nj - gj) <= r2
                if not relaxed or d <= 0.0:
                    continue
            pen = 1.0 - (d - inflation) / span
            if pen < 0.0:
                pen = 0.0
            elif pen > 1.0:
                pen = 1.0
            ng = g[node] + dl[m] * h * (1.0 + weight * pen)
            if ng < g[nn]:
                g[nn] = ng
                parent[nn] = node
                ax = abs(ni - gi)
                ay = abs(nj - gj)
                hh = (max(ax, ay) + (math.sqrt(2.0) - 1.0) * min(ax, ay)) * h
                # push
                if size == cap:
                    cap *= 2
                    nf = np.empty(cap)
                    nh = np.empty(cap, dtype=np.int64)
                    nf[:size] = hf[:size]
                    nh[:size] = hn[:size]
                    hf = nf
                    hn = nh
                k = size
                f = ng + hh
                size += 1
                while k > 0:
                    p = (k - 1) // 2
                    if hf[p] <= f:
                        break
                    hf[k] = hf[p]
                    hn[k] = hn[p]
                    k = p
                hf[k] = f
                hn[k] = nn
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    count = 0
    node = goal
    while node != -1:
        count += 1
        node = parent[node]
    out = np.empty((count, 2), dtype=np.int64)
    node = goal
    k = count - 1
    while node != -1:
        out[k, 0] = node // ny
        out[k, 1] = node - (node // ny) * ny
        node = parent[node]
        k -= 1
    return out


@njit(cache=True)
def _shortcut(
    dist: FloatArray, pts: FloatArray, h: float, cap: float
) -> np.ndarray:  # pragma: no cover - compiled
    """Indices of the vertices of ``pts`` (N, 2) kept by line-of-sight shortening (module
    docstring); clearances are compared up to ``cap`` [m]."""
    n = pts.shape[0]
    keep = np.zeros(n, dtype=np.int64)
    nk = 0
    a = 0
    keep[nk] = 0
    nk += 1
    while a < n - 1:
        b = a + 1
        worst = min(dist[int(pts[b, 0] / h), int(pts[b, 1] / h)], cap)
        while b + 1 < n:
            c = b + 1
            wc = min(worst, dist[int(pts[c, 0] / h), int(pts[c, 1] / h)], cap)
            if _segment_min(dist, pts[a, 0], pts[a, 1], pts[c, 0], pts[c, 1], h) < wc - 1e-9:
                break
            worst = wc
            b = c
        keep[nk] = b
        nk += 1
        a = b
    return keep[:nk].copy()


# ---------------------------------------------------------------------------------------
# Global planner
# ---------------------------------------------------------------------------------------


def plan_route(
    cg: ClearanceGrid,
    start: FloatArray,
    goal: FloatArray,
    config: RouteConfig,
) -> Route | None:
    """The route from ``start`` (x, y, ...) to ``goal`` (x, y, theta) on ``cg``, or None when
    the global planner finds none (module docstring). The last pose is the goal pose."""
    si, sj = cg.cell(float(start[0]), float(start[1]))
    gi, gj = cg.cell(float(goal[0]), float(goal[1]))
    if cg.dist[si, sj] <= 0.0 or cg.dist[gi, gj] <= 0.0:
        return None
    cells = _astar(
        cg.dist,
        si,
        sj,
        gi,
        gj,
        cg.h,
        config.inflation,
        config.preferred_clearance,
        config.weight,
        config.relax_radius / cg.h,
    )
    if len(cells) == 0:
        return None
    pts = (cells.astype(float) + 0.5) * cg.h
    pts[0] = (float(start[0]), float(start[1]))
    pts[-1] = (float(goal[0]), float(goal[1]))
    keep = _shortcut(cg.dist, pts, cg.h, config.preferred_clearance)
    route = Route.through(pts[keep])
    route.poses[-1, 2] = float(goal[2])
    return route


def waypoint_route(start: FloatArray, waypoints: FloatArray, goal: FloatArray) -> Route:
    """The route given explicitly: start, the waypoints ``(K, 2)`` in order, goal."""
    pts = np.vstack(
        (np.asarray(start[:2], float), np.asarray(waypoints, float).reshape(-1, 2), goal[:2])
    )
    route = Route.through(pts)
    route.poses[-1, 2] = float(goal[2])
    return route


# ---------------------------------------------------------------------------------------
# The sub-goal rule
# ---------------------------------------------------------------------------------------


class SubgoalTracker:
    """One robot's route and sub-goal (the rule of the module docstring)."""

    def __init__(
        self,
        cg: ClearanceGrid,
        goal: FloatArray,
        config: RouteConfig,
        route: Route | None,
        replannable: bool = True,
    ) -> None:
        self.cg = cg
        self.goal = np.asarray(goal, dtype=float)
        self.config = config
        self.route = route
        self.replannable = replannable
        self.last_replan = -math.inf
        self.statuses: dict[str, int] = {}
        self.n_replans = 0

    def _count(self, key: str) -> None:
        self.statuses[key] = self.statuses.get(key, 0) + 1

    def _visible(self, x: float, y: float, p: FloatArray) -> bool:
        return (
            self.cg.segment_clearance(np.array((x, y)), p) >= self.config.sight_clearance
            or math.hypot(p[0] - x, p[1] - y) < self.cg.h
        )

    def subgoal(self, x: float, y: float, time: float) -> FloatArray:
        """The sub-goal pose (x, y, theta) for a robot at ``(x, y)`` [m] at ``time`` [s]."""
        cfg = self.config
        route = self.route
        if route is None:
            return self.goal
        s = route.update(x, y)
        blocked = route.distance_from(x, y) > cfg.replan_distance or not self._visible(
            x, y, route.point_at(s)
        )
        if blocked and self.replannable and time - self.last_replan >= cfg.replan_period:
            self.last_replan = time
            self.n_replans += 1
            self._count("route_replan")
            new = plan_route(self.cg, np.array((x, y)), self.goal, cfg)
            if new is None:
                self._count(NO_ROUTE_STATUS)
            else:
                self.route = route = new
                s = route.update(x, y)
        end = route.length
        target = s + cfg.lookahead
        if target >= end - 1e-9 and self._visible(x, y, route.point_at(end)):
            return self.goal
        t = min(target, end)
        while t > s + 1e-9:
            p = route.point_at(t)
            if self._visible(x, y, p):
                return p if t < end - 1e-9 else self.goal
            t -= 0.1
        return route.point_at(s)


def route_spec_of(value: object) -> str:
    """A canonical text form of a route setting (for identities and messages)."""
    if isinstance(value, str):
        return value
    return "waypoints:" + ";".join(f"{float(a):g},{float(b):g}" for a, b in value)  # type: ignore[attr-defined]
