"""ORCA pedestrians: optimal reciprocal collision avoidance.

Implements the ORCA velocity-selection rule of

    J. van den Berg, S. J. Guy, M. Lin, D. Manocha, "Reciprocal n-body collision avoidance",
    Robotics Research (ISRR 2009), Springer Tracts in Advanced Robotics 70, 2011, pp. 3-19,

following the RVO2 reference library (``Agent::computeNewVelocity``, ``linearProgram1/2/3``
in RVO2 2.0.x, Apache-2.0) step by step:

1. Every agent takes the nearest ``max_neighbors`` agents within ``neighbor_dist`` and
   builds one ORCA half-plane per neighbour from the truncated velocity obstacle with time
   horizon ``time_horizon``: it takes half of the smallest change ``u`` of the relative
   velocity that leaves the velocity obstacle (reciprocity). Overlapping pairs use the
   cut-off circle of one time step, which pushes them apart.
2. Planner-driven robots (``AgentContext.others``) do not reciprocate: the agent takes full
   responsibility (the whole ``u``) for them, with the same time horizon.
3. Static obstacles give half-planes with the obstacle horizon ``time_horizon_obst``:
   rectangles and the arena walls are convex polygons handled by RVO2's obstacle code
   (legs, cut-off line, foreign legs, the "already covered" test); discs are handled
   exactly by the velocity obstacle of a static disc (the agent-agent construction with
   the other's velocity zero and full responsibility). A disc or edge already overlapped
   forbids only velocities towards it, as RVO2 does for polygons.
4. The new velocity is the point closest to the preferred velocity within all half-planes
   and the max-speed disc (2-D incremental linear program, ``linearProgram2``). If that is
   infeasible, ``linearProgram3`` minimises the largest violation of the agent half-planes
   while keeping the obstacle half-planes hard.

Arena walls: the arena ``ctx.bounds`` is bounded by four convex wall blocks of thickness
``wall_thickness`` outside it (RVO2 would use one non-convex polygon; convex blocks keep
every vertex convex, so this implementation omits RVO2's non-convex-vertex branches).

Two backends compute the same velocities bit for bit (tested):

* ``backend="numba"`` (default): compiled kernels (:func:`_nb_orca`): the agents'
  neighbours for all agents first (:func:`nearest_neighbors`, a uniform grid rebuilt every
  step, in place of RVO2's k-d tree), then per agent the obstacle lines (the edges and
  discs near it from grids built once per obstacle set), the agent lines and the linear
  programs. Cost grows linearly with the crowd at a fixed density; no ``n x n`` arrays.
  Compiled once per install (the cache lives in ``navkit/crowds/__pycache__``).
* ``backend="python"``: the reference. Neighbour search and all agent-agent and
  agent-robot half-planes are vectorised in numpy over all pairs, as is the obstacle
  proximity query; the obstacle half-planes and the linear programs are short sequential
  loops per agent in plain Python floats (numpy's per-call overhead is larger than these
  2-D operations). About 0.6 ms per step for the same scene.

Known limitations (shared with RVO2, being local collision avoidance): an exactly
mirror-symmetric crowd, e.g. agents evenly on a circle heading for their antipodes, keeps
every agent's constraints symmetric about its own radial line and jams; any asymmetry (a few
centimetres of start jitter) resolves it. Many agents aiming at one point, e.g. a waypoint
in a narrow door, can wedge there for good.

Units: positions and radii [m], velocities [m/s], times [s].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from navkit.agents import AgentContext, AgentGroup, AgentSpec
from navkit.config import ConfigError, from_mapping, require
from navkit.geometry import FloatArray, rect_corners

RVO_EPSILON = 1e-5
"""RVO2's tolerance for parallel lines and the 'already covered' test."""

Line = Sequence[float]
"""An ORCA half-plane ``(point_x, point_y, dir_x, dir_y)``: velocities on the left of the
directed line through ``point`` [m/s] along the unit ``dir`` are permitted."""


@dataclass(frozen=True)
class OrcaParams:
    """ORCA parameters (the RVO2 agent defaults, scaled to pedestrians).

    The defaults follow common pedestrian-simulation settings (e.g. CrowdNav uses 10 m /
    10 neighbours / 5 s / 5 s; shorter horizons here make pedestrians less timid in the
    10 m x 10 m arenas of the paper's scenarios).
    """

    neighbor_dist: float = 4.0
    """Neighbour search radius [m] (centre to centre)."""
    max_neighbors: int = 10
    """Number of nearest agents taken into account."""
    time_horizon: float = 2.0
    """Time horizon [s] of the agent-agent (and agent-robot) velocity obstacles."""
    time_horizon_obst: float = 1.0
    """Time horizon [s] of the static-obstacle velocity obstacles."""
    max_speed: float | None = None
    """Speed limit [m/s] of the linear program; ``None``: each agent's preferred speed."""
    react_to_others: bool = True
    """Whether agents see (and avoid) the planner-driven robots in ``ctx.others``."""
    goal_tolerance: float = 0.1
    """Distance [m] at which a waypoint counts as reached."""
    wall_thickness: float = 1.0
    """Thickness [m] of the wall blocks placed outside the arena bounds."""
    safety_margin: float = 0.05
    """Added to every agent's radius [m] in the agent-agent and agent-robot velocity
    obstacles (a personal-space buffer; CrowdNav's ``safety_space``). Not added for static
    obstacles. Where linearProgram3 must violate half-planes, the buffer absorbs it:
    measured in dense jams (the 20-agent circle, a crossing, a doorway), no two agents
    overlap with 0.05 m, while ``0`` (plain RVO2) lets them overlap by up to 6 cm."""
    backend: Literal["numba", "python"] = "numba"
    """``numba``: the compiled kernel (default, about 10x faster); ``python``: the same
    algorithm in numpy and plain Python floats (the reference the tests compare with)."""

    def __post_init__(self) -> None:
        require(
            self.backend in ("numba", "python"),
            "backend",
            f"must be 'numba' or 'python', got {self.backend!r}",
        )
        require(self.neighbor_dist > 0, "neighbor_dist", f"must be > 0, got {self.neighbor_dist}")
        require(self.max_neighbors >= 0, "max_neighbors", f"must be >= 0, got {self.max_neighbors}")
        require(self.time_horizon > 0, "time_horizon", f"must be > 0, got {self.time_horizon}")
        require(
            self.time_horizon_obst > 0,
            "time_horizon_obst",
            f"must be > 0, got {self.time_horizon_obst}",
        )
        require(
            self.max_speed is None or self.max_speed > 0,
            "max_speed",
            f"must be > 0 or null, got {self.max_speed}",
        )
        require(
            self.goal_tolerance > 0, "goal_tolerance", f"must be > 0, got {self.goal_tolerance}"
        )
        require(self.safety_margin >= 0, "safety_margin", f"must be >= 0, got {self.safety_margin}")
        require(
            self.wall_thickness > 0, "wall_thickness", f"must be > 0, got {self.wall_thickness}"
        )


def _bounds_key(bounds: Sequence[float]) -> tuple[float, ...]:
    """The arena bounds as a tuple of floats (a cache key; a tuple of numbers is kept as it
    is, it compares equal to its floats)."""
    if type(bounds) is tuple:
        return bounds
    return tuple(float(b) for b in bounds)


def _make_params(cls: Any, params: Any) -> Any:
    if params is None:
        return cls()
    if isinstance(params, cls):
        return params
    if isinstance(params, Mapping):
        return from_mapping(cls, params, cls.__name__)
    raise ConfigError(f"{cls.__name__}: expected a mapping, got {type(params).__name__}")


# -- linear programs (RVO2 linearProgram1/2/3), plain floats -------------------------------
def _lp1(
    lines: Sequence[Line], k: int, radius: float, optx: float, opty: float, direction_opt: bool
) -> tuple[float, float] | None:
    """Best point on line ``k`` within the disc of ``radius`` and lines ``0..k-1``; ``None``
    if there is none (RVO2 ``linearProgram1``)."""
    px, py, dx, dy = lines[k]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return None  # the max-speed disc fully invalidates line k
    sq = math.sqrt(disc)
    t_left = -dot - sq
    t_right = -dot + sq
    for qx, qy, ex, ey in lines[:k]:
        denom = dx * ey - dy * ex
        numer = ex * (py - qy) - ey * (px - qx)
        if -RVO_EPSILON <= denom <= RVO_EPSILON:  # (almost) parallel
            if numer < 0.0:
                return None
            continue
        t = numer / denom
        if denom >= 0.0:
            if t < t_right:
                t_right = t
        elif t > t_left:
            t_left = t
        if t_left > t_right:
            return None
    if direction_opt:
        t = t_right if optx * dx + opty * dy > 0.0 else t_left
    else:
        t = dx * (optx - px) + dy * (opty - py)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return px + t * dx, py + t * dy


def _lp2(
    lines: Sequence[Line], radius: float, optx: float, opty: float, direction_opt: bool
) -> tuple[int, float, float]:
    """Point closest to ``opt`` (or furthest along it, ``direction_opt``) in all half-planes
    and the disc; returns ``(index of the first infeasible line or len(lines), x, y)``
    (RVO2 ``linearProgram2``)."""
    if direction_opt:
        rx, ry = optx * radius, opty * radius
    else:
        n2 = optx * optx + opty * opty
        if n2 > radius * radius:
            s = radius / math.sqrt(n2)
            rx, ry = optx * s, opty * s
        else:
            rx, ry = optx, opty
    for i, (px, py, dx, dy) in enumerate(lines):
        if dx * (py - ry) - dy * (px - rx) > 0.0:
            res = _lp1(lines, i, radius, optx, opty, direction_opt)
            if res is None:
                return i, rx, ry
            rx, ry = res
    return len(lines), rx, ry


def _lp3(
    lines: Sequence[Line], n_obst: int, begin: int, radius: float, rx: float, ry: float
) -> tuple[float, float]:
    """Minimise the largest violation of the non-obstacle lines from ``begin`` on, keeping
    the first ``n_obst`` lines hard (RVO2 ``linearProgram3``)."""
    distance = 0.0
    for i in range(begin, len(lines)):
        px, py, dx, dy = lines[i]
        if dx * (py - ry) - dy * (px - rx) > distance:
            proj = list(lines[:n_obst])
            for j in range(n_obst, i):
                qx, qy, ex, ey = lines[j]
                det = dx * ey - dy * ex
                if -RVO_EPSILON <= det <= RVO_EPSILON:
                    if dx * ex + dy * ey > 0.0:
                        continue  # same direction
                    lx, ly = 0.5 * (px + qx), 0.5 * (py + qy)
                else:
                    s = (ex * (py - qy) - ey * (px - qx)) / det
                    lx, ly = px + s * dx, py + s * dy
                nx, ny = ex - dx, ey - dy
                nn = math.sqrt(nx * nx + ny * ny)
                proj.append((lx, ly, nx / nn, ny / nn))
            fail, tx, ty = _lp2(proj, radius, -dy, dx, True)
            if fail >= len(proj):
                # Otherwise (floating-point trouble only) the current result is kept.
                rx, ry = tx, ty
            distance = dx * (py - ry) - dy * (px - rx)
    return rx, ry


# -- uniform-grid buckets (neighbour and obstacle queries) --------------------------------
# A grid is ``geom = (x0, y0, inv_cell, nx, ny)`` (origin [m], inverse cell size [1/m],
# cells per axis) with two integer arrays ``start (nx*ny + 1)`` and ``items``: the objects
# of cell ``c`` are ``items[start[c]:start[c + 1]]``, an object listed in every cell its
# bounding box overlaps. The cell of a coordinate is ``floor((x - x0) * inv_cell)``
# clamped to the grid, computed alike when bucketing and querying, so the cells of a square
# hold every object whose bounding box meets it (callers test the distance, and sort).
# These kernels live in this module on purpose: numba's cache of a compiled function is
# keyed by its own file, so a callee in another module could go stale in the cache.
MAX_CELLS_PER_OBJECT = 4
"""Grids hold at most this many cells per object (and at least 16): the cell size is
doubled until they do, so a grid stays small for a few objects spread far apart."""


@njit(cache=True)
def grid_geometry(
    lo: FloatArray, hi: FloatArray, cell: float
) -> tuple[float, float, float, int, int]:  # pragma: no cover - compiled
    """``(x0, y0, inv_cell, nx, ny)`` of a grid with cells of at least ``cell`` [m] covering
    the boxes ``[lo, hi]`` ``(K, 2)`` (K >= 1); at most ``max(16, 4 K)`` cells. Boxes with a
    non-finite or astronomically large extent (over 1e15 m) get a single cell (every query
    then scans all objects: correct, only slower)."""
    k = lo.shape[0]
    x0, y0 = lo[0, 0], lo[0, 1]
    x1, y1 = hi[0, 0], hi[0, 1]
    for i in range(1, k):
        x0 = min(x0, lo[i, 0])
        y0 = min(y0, lo[i, 1])
        x1 = max(x1, hi[i, 0])
        y1 = max(y1, hi[i, 1])
    w = x1 - x0
    h = y1 - y0
    if not (abs(x0) < 1e15 and abs(y0) < 1e15 and 0.0 <= w < 1e15 and 0.0 <= h < 1e15):
        return 0.0, 0.0, 1.0, 1, 1  # NaN, inf or huge: one cell holds everything
    max_cells = float(max(16, MAX_CELLS_PER_OBJECT * k))
    while (math.floor(w / cell) + 1.0) * (math.floor(h / cell) + 1.0) > max_cells:
        cell *= 2.0
    return x0, y0, 1.0 / cell, int(w / cell) + 1, int(h / cell) + 1


@njit(cache=True)
def cell_index(x: float, x0: float, inv_cell: float, n: int) -> int:  # pragma: no cover
    """The cell along one axis of coordinate ``x`` [m], clamped to ``0..n-1``."""
    c = math.floor((x - x0) * inv_cell)
    if not c >= 0.0:  # also NaN
        return 0
    if c > n - 1:
        return n - 1
    return int(c)


@njit(cache=True)
def bucket(
    lo: FloatArray,
    hi: FloatArray,
    x0: float,
    y0: float,
    inv_cell: float,
    nx: int,
    ny: int,
    start: np.ndarray,
    items: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Fill ``start (nx*ny + 1)`` and ``items`` with the boxes ``[lo, hi]`` ``(K, 2)`` (a
    counting sort, objects in index order within a cell); returns the number of entries.
    ``items`` must hold them all (``K`` entries suffice for points); if it is too small,
    nothing is written and the needed size is returned."""
    n_cells = nx * ny
    for c in range(n_cells + 1):
        start[c] = 0
    total = 0
    for i in range(lo.shape[0]):
        cx0 = cell_index(lo[i, 0], x0, inv_cell, nx)
        cx1 = cell_index(hi[i, 0], x0, inv_cell, nx)
        cy0 = cell_index(lo[i, 1], y0, inv_cell, ny)
        cy1 = cell_index(hi[i, 1], y0, inv_cell, ny)
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                start[cy * nx + cx + 1] += 1
                total += 1
    if total > items.shape[0]:
        return total
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:n_cells].copy()
    for i in range(lo.shape[0]):
        cx0 = cell_index(lo[i, 0], x0, inv_cell, nx)
        cx1 = cell_index(hi[i, 0], x0, inv_cell, nx)
        cy0 = cell_index(lo[i, 1], y0, inv_cell, ny)
        cy1 = cell_index(hi[i, 1], y0, inv_cell, ny)
        for cy in range(cy0, cy1 + 1):
            for cx in range(cx0, cx1 + 1):
                c = cy * nx + cx
                items[fill[c]] = i
                fill[c] += 1
    return total


def static_grid(
    lo: FloatArray, hi: FloatArray, cell: float
) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """A grid of the boxes ``[lo, hi]`` ``(K, 2)`` with cells of at least ``cell`` [m]:
    ``(geom (5,), start, items)`` (see the comment above :func:`grid_geometry`); empty for
    ``K = 0``."""
    lo = np.ascontiguousarray(lo, dtype=float).reshape(-1, 2)
    hi = np.ascontiguousarray(hi, dtype=float).reshape(-1, 2)
    if len(lo) == 0:
        return (
            np.array([0.0, 0.0, 1.0, 1.0, 1.0]),
            np.zeros(2, dtype=np.int64),
            np.zeros(0, np.int64),
        )
    x0, y0, inv, nx, ny = grid_geometry(lo, hi, float(cell))
    start = np.zeros(nx * ny + 1, dtype=np.int64)
    items = np.zeros(0, dtype=np.int64)
    need = bucket(lo, hi, x0, y0, inv, nx, ny, start, items)
    items = np.zeros(need, dtype=np.int64)
    bucket(lo, hi, x0, y0, inv, nx, ny, start, items)
    return np.array([x0, y0, inv, float(nx), float(ny)]), start, items


@njit(cache=True, inline="always")
def _nb_insert_nearest(
    buf_d: FloatArray, buf_j: np.ndarray, k: int, cap: int, d: float, j: int
) -> int:  # pragma: no cover - compiled
    """Insert ``(d, j)`` into the ``k`` sorted entries of ``buf_d``/``buf_j`` (nearest
    first, ties: lower index), keeping at most ``cap``; returns the new count (``k`` when
    the buffers are full and ``d`` comes after their last entry)."""
    if k == cap:
        if not (d < buf_d[k - 1] or (d == buf_d[k - 1] and j < buf_j[k - 1])):
            return k
        p = k - 1
    else:
        p = k
        k += 1
    while p > 0 and (d < buf_d[p - 1] or (d == buf_d[p - 1] and j < buf_j[p - 1])):
        buf_d[p] = buf_d[p - 1]
        buf_j[p] = buf_j[p - 1]
        p -= 1
    buf_d[p] = d
    buf_j[p] = j
    return k


@njit(cache=True)
def nearest_neighbors(
    pos: FloatArray, radius: float, k_max: int, nbr: np.ndarray, cnt: np.ndarray
) -> None:  # pragma: no cover - compiled
    """For each point of ``pos (n, 2)`` [m], the indices of the (up to) ``k_max`` nearest
    other points closer than ``radius`` [m] (centre distance, strictly), nearest first
    with ties to the lower index (the order of a stable sort by distance), into
    ``nbr[i, :cnt[i]]`` (``nbr (n, >= k_max)``, ``cnt (n,)``).

    The points are bucketed into cells of ``radius`` and copied in cell order, so the
    candidates of a query are three contiguous runs (one per row of cells); they are
    filtered without branches, then the few within ``radius`` are insertion-sorted."""
    n = pos.shape[0]
    if n == 0:
        return
    if k_max <= 0:
        for i in range(n):
            cnt[i] = 0
        return
    x0, y0, inv, nx, ny = grid_geometry(pos, pos, radius)
    start = np.empty(nx * ny + 1, dtype=np.int64)
    items = np.empty(n, dtype=np.int64)
    bucket(pos, pos, x0, y0, inv, nx, ny, start, items)
    sx = np.empty(n)
    sy = np.empty(n)
    for q in range(n):
        sx[q] = pos[items[q], 0]
        sy[q] = pos[items[q], 1]
    r_sq = radius * radius
    cand_d = np.empty(n)
    cand_j = np.empty(n, dtype=np.int64)
    dist = np.empty(k_max)
    for i in range(n):
        px, py = pos[i, 0], pos[i, 1]
        # The query square is widened by a hair so that rounding never drops a cell.
        reach = radius * (1.0 + 1e-9) + 1e-9 * (1.0 + abs(px) + abs(py))
        gx0 = cell_index(px - reach, x0, inv, nx)
        gx1 = cell_index(px + reach, x0, inv, nx)
        gy0 = cell_index(py - reach, y0, inv, ny)
        gy1 = cell_index(py + reach, y0, inv, ny)
        m = 0
        for gy in range(gy0, gy1 + 1):
            for q in range(start[gy * nx + gx0], start[gy * nx + gx1 + 1]):
                dx = sx[q] - px
                dy = sy[q] - py
                d2 = dx * dx + dy * dy
                j = items[q]
                cand_d[m] = d2
                cand_j[m] = j
                m += (d2 < r_sq) & (j != i)
        # The insertion of _nb_insert_nearest, written out on nbr's row: the helper on a row
        # view made a 100-agent step 25 % slower (benchmarks/bench_crowds.py).
        k = 0
        for c in range(m):
            d2 = cand_d[c]
            j = cand_j[c]
            if k == k_max:
                last = k - 1
                if not (d2 < dist[last] or (d2 == dist[last] and j < nbr[i, last])):
                    continue
                p = last
            else:
                p = k
                k += 1
            while p > 0 and (d2 < dist[p - 1] or (d2 == dist[p - 1] and j < nbr[i, p - 1])):
                dist[p] = dist[p - 1]
                nbr[i, p] = nbr[i, p - 1]
                p -= 1
            dist[p] = d2
            nbr[i, p] = j
        cnt[i] = k


# -- static obstacles ----------------------------------------------------------------------
@dataclass
class _Obstacles:
    """Static obstacles in ORCA form: convex-polygon edges and discs."""

    a: FloatArray  # (E, 2) edge start vertices, polygons counter-clockwise
    b: FloatArray  # (E, 2) edge end vertices (next vertex)
    ab: FloatArray  # (E, 2) b - a
    ab_sq: FloatArray  # (E,) |b - a|^2
    rows: FloatArray  # (E, 10) the edges below as an array (for the compiled kernel)
    edges: list[tuple[float, ...]]
    """Per edge ``(ax, ay, bx, by, ux, uy, prev_ux, prev_uy, next_ux, next_uy)``: vertices,
    own unit direction, unit directions of the previous and next edge."""
    circles: FloatArray  # (M, 3)
    circle_rows: list[tuple[float, float, float]]
    edge_grid: tuple[FloatArray, np.ndarray, np.ndarray]
    """Grid buckets of the edges' bounding boxes (:func:`static_grid`)."""
    circle_grid: tuple[FloatArray, np.ndarray, np.ndarray]
    """Grid buckets of the discs' bounding boxes."""


OBSTACLE_CELL = 1.0
"""Cell size [m] of the obstacle grids (about an agent's obstacle range, ``time_horizon_obst``
times its speed plus its radius)."""


def _build_obstacles(
    circles: FloatArray, rects: FloatArray, bounds: tuple[float, float, float, float], wall: float
) -> _Obstacles:
    xmin, ymin, xmax, ymax = (float(v) for v in bounds)
    if not (xmax > xmin and ymax > ymin):
        raise ConfigError(f"bounds: need xmin < xmax and ymin < ymax, got {tuple(bounds)}")
    rects = np.asarray(rects, dtype=float).reshape(-1, 5)
    if (rects[:, 2:4] <= 0).any() or not np.isfinite(rects).all():
        raise ConfigError(
            "rects: every rectangle needs a finite centre and positive length and width"
        )
    circles = np.asarray(circles, dtype=float).reshape(-1, 3)
    if (circles[:, 2] < 0).any() or not np.isfinite(circles).all():
        raise ConfigError("circles: every circle needs a finite centre and a radius >= 0")
    w, h = xmax - xmin, ymax - ymin
    walls = np.array(
        [
            [xmin - 0.5 * wall, 0.5 * (ymin + ymax), wall, h + 2 * wall, 0.0],
            [xmax + 0.5 * wall, 0.5 * (ymin + ymax), wall, h + 2 * wall, 0.0],
            [0.5 * (xmin + xmax), ymin - 0.5 * wall, w + 2 * wall, wall, 0.0],
            [0.5 * (xmin + xmax), ymax + 0.5 * wall, w + 2 * wall, wall, 0.0],
        ]
    )
    boxes = np.concatenate((rects, walls), axis=0)
    corners = rect_corners(boxes)  # (K, 4, 2), counter-clockwise
    a = corners.reshape(-1, 2)
    b = np.roll(corners, -1, axis=1).reshape(-1, 2)
    ab = b - a
    ab_sq = (ab**2).sum(axis=1)
    u = (ab / np.sqrt(ab_sq)[:, None]).reshape(-1, 4, 2)
    prev_u = np.roll(u, 1, axis=1).reshape(-1, 2)
    next_u = np.roll(u, -1, axis=1).reshape(-1, 2)
    rows = np.concatenate((a, b, u.reshape(-1, 2), prev_u, next_u), axis=1)
    return _Obstacles(
        a=a,
        b=b,
        ab=ab,
        ab_sq=ab_sq,
        rows=np.ascontiguousarray(rows),
        edges=[tuple(r) for r in rows.tolist()],
        circles=circles,
        circle_rows=[(c[0], c[1], c[2]) for c in circles.tolist()],
        edge_grid=static_grid(np.minimum(a, b), np.maximum(a, b), OBSTACLE_CELL),
        circle_grid=static_grid(
            circles[:, :2] - circles[:, 2:3], circles[:, :2] + circles[:, 2:3], OBSTACLE_CELL
        ),
    )


def _edge_lines(
    lines: list[Line],
    edges: list[tuple[float, ...]],
    order: list[int],
    px: float,
    py: float,
    vx: float,
    vy: float,
    r: float,
    inv_t: float,
) -> None:
    """Append the ORCA lines of the polygon edges ``order`` (nearest first) for one agent
    at ``p`` with velocity ``v`` and radius ``r`` (RVO2 obstacle part, convex vertices)."""
    r_sq = r * r
    rinv = r * inv_t
    for e in order:
        ax, ay, bx, by, ux, uy, pux, puy, nux, nuy = edges[e]
        r1x, r1y = ax - px, ay - py
        r2x, r2y = bx - px, by - py
        covered = False
        for lpx, lpy, ldx, ldy in lines:
            if (inv_t * r1x - lpx) * ldy - (inv_t * r1y - lpy) * ldx - rinv >= -RVO_EPSILON and (
                inv_t * r2x - lpx
            ) * ldy - (inv_t * r2y - lpy) * ldx - rinv >= -RVO_EPSILON:
                covered = True
                break
        if covered:
            continue
        d1 = r1x * r1x + r1y * r1y
        d2 = r2x * r2x + r2y * r2y
        ox, oy = bx - ax, by - ay
        s = (-r1x * ox - r1y * oy) / (ox * ox + oy * oy)
        lx, ly = -r1x - s * ox, -r1y - s * oy
        d_line = lx * lx + ly * ly
        if s < 0.0 and d1 <= r_sq:  # collision with the left vertex
            n = math.sqrt(d1)
            if n > 0.0:
                lines.append((0.0, 0.0, -r1y / n, r1x / n))
            continue
        if s > 1.0 and d2 <= r_sq:  # collision with the right vertex
            n = math.sqrt(d2)
            if n > 0.0 and r2x * nuy - r2y * nux >= 0.0:
                lines.append((0.0, 0.0, -r2y / n, r2x / n))
            continue
        if 0.0 <= s <= 1.0 and d_line <= r_sq:  # collision with the edge
            lines.append((0.0, 0.0, -ux, -uy))
            continue
        # No collision: legs. Seen obliquely, both legs come from one vertex.
        same = False
        if s < 0.0 and d_line <= r_sq:  # the left vertex defines the velocity obstacle
            same = True
            leg = math.sqrt(d1 - r_sq)
            llx, lly = (r1x * leg - r1y * r) / d1, (r1x * r + r1y * leg) / d1
            rlx, rly = (r1x * leg + r1y * r) / d1, (-r1x * r + r1y * leg) / d1
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = ax, ay, ux, uy, pux, puy
            o2x, o2y, o2ux, o2uy = ax, ay, ux, uy
        elif s > 1.0 and d_line <= r_sq:  # the right vertex defines it
            same = True
            leg = math.sqrt(d2 - r_sq)
            llx, lly = (r2x * leg - r2y * r) / d2, (r2x * r + r2y * leg) / d2
            rlx, rly = (r2x * leg + r2y * r) / d2, (-r2x * r + r2y * leg) / d2
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = bx, by, nux, nuy, ux, uy
            o2x, o2y, o2ux, o2uy = bx, by, nux, nuy
        else:
            leg1 = math.sqrt(d1 - r_sq)
            llx, lly = (r1x * leg1 - r1y * r) / d1, (r1x * r + r1y * leg1) / d1
            leg2 = math.sqrt(d2 - r_sq)
            rlx, rly = (r2x * leg2 + r2y * r) / d2, (-r2x * r + r2y * leg2) / d2
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = ax, ay, ux, uy, pux, puy
            o2x, o2y, o2ux, o2uy = bx, by, nux, nuy
        # A leg pointing into the neighbouring edge is replaced by that edge (foreign).
        left_foreign = right_foreign = False
        if llx * (-o1puy) - lly * (-o1pux) >= 0.0:
            llx, lly = -o1pux, -o1puy
            left_foreign = True
        if rlx * o2uy - rly * o2ux <= 0.0:
            rlx, rly = o2ux, o2uy
            right_foreign = True
        lcx, lcy = inv_t * (o1x - px), inv_t * (o1y - py)
        rcx, rcy = inv_t * (o2x - px), inv_t * (o2y - py)
        cvx, cvy = rcx - lcx, rcy - lcy
        wlx, wly = vx - lcx, vy - lcy
        wrx, wry = vx - rcx, vy - rcy
        t = 0.5 if same else (wlx * cvx + wly * cvy) / (cvx * cvx + cvy * cvy)
        t_left = wlx * llx + wly * lly
        t_right = wrx * rlx + wry * rly
        if (t < 0.0 and t_left < 0.0) or (same and t_left < 0.0 and t_right < 0.0):
            n = math.sqrt(wlx * wlx + wly * wly)  # project on the left cut-off circle
            uwx, uwy = wlx / n, wly / n
            lines.append((lcx + rinv * uwx, lcy + rinv * uwy, uwy, -uwx))
            continue
        if t > 1.0 and t_right < 0.0:
            n = math.sqrt(wrx * wrx + wry * wry)  # project on the right cut-off circle
            uwx, uwy = wrx / n, wry / n
            lines.append((rcx + rinv * uwx, rcy + rinv * uwy, uwy, -uwx))
            continue
        inf = math.inf
        if t < 0.0 or t > 1.0 or same:
            d_cut = inf
        else:
            qx, qy = wlx - t * cvx, wly - t * cvy
            d_cut = qx * qx + qy * qy
        if t_left < 0.0:
            d_left = inf
        else:
            qx, qy = wlx - t_left * llx, wly - t_left * lly
            d_left = qx * qx + qy * qy
        if t_right < 0.0:
            d_right = inf
        else:
            qx, qy = wrx - t_right * rlx, wry - t_right * rly
            d_right = qx * qx + qy * qy
        if d_cut <= d_left and d_cut <= d_right:  # project on the cut-off line
            dx, dy = -o1ux, -o1uy
            lines.append((lcx - rinv * dy, lcy + rinv * dx, dx, dy))
        elif d_left <= d_right:  # project on the left leg
            if not left_foreign:
                lines.append((lcx - rinv * lly, lcy + rinv * llx, llx, lly))
        elif not right_foreign:  # project on the right leg
            dx, dy = -rlx, -rly
            lines.append((rcx - rinv * dy, rcy + rinv * dx, dx, dy))


def _disc_line(
    px: float,
    py: float,
    vx: float,
    vy: float,
    r: float,
    cx: float,
    cy: float,
    cr: float,
    inv_t: float,
) -> Line | None:
    """ORCA line of a static disc ``(cx, cy, cr)`` for one agent (full responsibility);
    ``None`` if the agent sits exactly on the disc centre (no direction to leave by)."""
    rx, ry = cx - px, cy - py
    dist_sq = rx * rx + ry * ry
    comb = r + cr
    comb_sq = comb * comb
    if dist_sq <= comb_sq:  # overlapping: forbid velocities towards the disc centre
        n = math.sqrt(dist_sq)
        if n == 0.0:
            return None
        return (0.0, 0.0, -ry / n, rx / n)
    wx, wy = vx - inv_t * rx, vy - inv_t * ry
    w_sq = wx * wx + wy * wy
    dot1 = wx * rx + wy * ry
    if dot1 < 0.0 and dot1 * dot1 > comb_sq * w_sq:  # project on the cut-off circle
        wl = math.sqrt(w_sq)
        uwx, uwy = wx / wl, wy / wl
        dx, dy = uwy, -uwx
        s = comb * inv_t - wl
        ux, uy = s * uwx, s * uwy
    else:  # project on the legs
        leg = math.sqrt(dist_sq - comb_sq)
        if rx * wy - ry * wx > 0.0:
            dx, dy = (rx * leg - ry * comb) / dist_sq, (rx * comb + ry * leg) / dist_sq
        else:
            dx, dy = -(rx * leg + ry * comb) / dist_sq, -(-rx * comb + ry * leg) / dist_sq
        dot2 = vx * dx + vy * dy
        ux, uy = dot2 * dx - vx, dot2 * dy - vy
    return (vx + ux, vy + uy, dx, dy)


def _pair_lines(
    rel: FloatArray,
    relv: FloatArray,
    comb: FloatArray,
    vel: FloatArray,
    share: FloatArray,
    inv_tau: float,
    inv_dt: float,
    tiebreak: FloatArray,
) -> FloatArray:
    """Vectorised agent-agent ORCA lines (RVO2's agent part) for pairs: ``rel`` = other -
    self position ``(..., 2)`` [m], ``relv`` = self - other velocity ``(..., 2)`` [m/s],
    ``comb`` combined radius ``(...)`` [m], ``vel`` own velocity (broadcastable to
    ``(..., 2)``), ``share`` the agent's share of the avoidance (0.5 reciprocal, 1 for
    non-reciprocating robots). ``tiebreak`` (``(...)``, +-1, antisymmetric between the two
    agents of a pair) sets the x direction in which two agents at the same position with
    the same velocity push apart. Returns ``(..., 4)`` lines."""
    rx, ry = rel[..., 0], rel[..., 1]
    vrx, vry = relv[..., 0], relv[..., 1]
    dist_sq = rx * rx + ry * ry
    comb_sq = comb * comb
    coll = dist_sq <= comb_sq
    inv_h = np.where(coll, inv_dt, inv_tau)  # collision: cut-off circle of one time step
    wx = vrx - inv_h * rx
    wy = vry - inv_h * ry
    w_sq = wx * wx + wy * wy
    dot1 = wx * rx + wy * ry
    cut = coll | ((dot1 < 0.0) & (dot1 * dot1 > comb_sq * w_sq))
    wl = np.sqrt(w_sq)
    zero = wl <= 1e-12
    inv_wl = 1.0 / np.where(zero, 1.0, wl)
    uwx = np.where(zero, -tiebreak, wx * inv_wl)
    uwy = np.where(zero, 0.0, wy * inv_wl)
    cs = comb * inv_h - wl
    # Legs (used only where not cut, so the collision pairs get harmless values).
    inv_d = 1.0 / np.where(coll, 1.0, dist_sq)
    leg = np.sqrt(np.where(coll, 0.0, dist_sq - comb_sq))
    left = rx * wy - ry * wx > 0.0
    rl, rc, cl, cc = rx * leg, ry * comb, rx * comb, ry * leg
    ldx = np.where(left, rl - rc, -(rl + rc)) * inv_d
    ldy = np.where(left, cl + cc, cl - cc) * inv_d
    dot2 = vrx * ldx + vry * ldy
    out = np.empty((*rx.shape, 4))
    out[..., 2] = np.where(cut, uwy, ldx)
    out[..., 3] = np.where(cut, -uwx, ldy)
    out[..., 0] = vel[..., 0] + share * np.where(cut, cs * uwx, dot2 * ldx - vrx)
    out[..., 1] = vel[..., 1] + share * np.where(cut, cs * uwy, dot2 * ldy - vry)
    return out


# -- compiled kernel (numba): the same algorithm, one agent at a time -------------------------
@njit(cache=True, inline="always")
def _nb_lp1(
    lines: FloatArray, k: int, radius: float, optx: float, opty: float, direction_opt: bool
) -> tuple[bool, float, float]:  # pragma: no cover - compiled
    px, py, dx, dy = lines[k, 0], lines[k, 1], lines[k, 2], lines[k, 3]
    dot = px * dx + py * dy
    disc = dot * dot + radius * radius - (px * px + py * py)
    if disc < 0.0:
        return False, 0.0, 0.0
    sq = math.sqrt(disc)
    t_left = -dot - sq
    t_right = -dot + sq
    for i in range(k):
        qx, qy, ex, ey = lines[i, 0], lines[i, 1], lines[i, 2], lines[i, 3]
        denom = dx * ey - dy * ex
        numer = ex * (py - qy) - ey * (px - qx)
        if -RVO_EPSILON <= denom <= RVO_EPSILON:
            if numer < 0.0:
                return False, 0.0, 0.0
            continue
        t = numer / denom
        if denom >= 0.0:
            if t < t_right:
                t_right = t
        elif t > t_left:
            t_left = t
        if t_left > t_right:
            return False, 0.0, 0.0
    if direction_opt:
        t = t_right if optx * dx + opty * dy > 0.0 else t_left
    else:
        t = dx * (optx - px) + dy * (opty - py)
        if t < t_left:
            t = t_left
        elif t > t_right:
            t = t_right
    return True, px + t * dx, py + t * dy


@njit(cache=True, inline="always")
def _nb_lp2(
    lines: FloatArray,
    n_lines: int,
    radius: float,
    optx: float,
    opty: float,
    direction_opt: bool,
) -> tuple[int, float, float]:  # pragma: no cover - compiled
    if direction_opt:
        rx, ry = optx * radius, opty * radius
    else:
        n2 = optx * optx + opty * opty
        if n2 > radius * radius:
            s = radius / math.sqrt(n2)
            rx, ry = optx * s, opty * s
        else:
            rx, ry = optx, opty
    for i in range(n_lines):
        px, py, dx, dy = lines[i, 0], lines[i, 1], lines[i, 2], lines[i, 3]
        if dx * (py - ry) - dy * (px - rx) > 0.0:
            ok, x, y = _nb_lp1(lines, i, radius, optx, opty, direction_opt)
            if not ok:
                return i, rx, ry
            rx, ry = x, y
    return n_lines, rx, ry


@njit(cache=True)
def _nb_lp3(
    lines: FloatArray,
    n_lines: int,
    n_obst: int,
    begin: int,
    radius: float,
    rx: float,
    ry: float,
    proj: FloatArray,
) -> tuple[float, float]:  # pragma: no cover - compiled
    distance = 0.0
    for i in range(begin, n_lines):
        px, py, dx, dy = lines[i, 0], lines[i, 1], lines[i, 2], lines[i, 3]
        if dx * (py - ry) - dy * (px - rx) > distance:
            m = 0
            for j in range(n_obst):
                for c in range(4):
                    proj[m, c] = lines[j, c]
                m += 1
            for j in range(n_obst, i):
                qx, qy, ex, ey = lines[j, 0], lines[j, 1], lines[j, 2], lines[j, 3]
                det = dx * ey - dy * ex
                if -RVO_EPSILON <= det <= RVO_EPSILON:
                    if dx * ex + dy * ey > 0.0:
                        continue
                    lx, ly = 0.5 * (px + qx), 0.5 * (py + qy)
                else:
                    s = (ex * (py - qy) - ey * (px - qx)) / det
                    lx, ly = px + s * dx, py + s * dy
                nx, ny = ex - dx, ey - dy
                nn = math.sqrt(nx * nx + ny * ny)
                proj[m, 0] = lx
                proj[m, 1] = ly
                proj[m, 2] = nx / nn
                proj[m, 3] = ny / nn
                m += 1
            fail, tx, ty = _nb_lp2(proj, m, radius, -dy, dx, True)
            if fail >= m:
                rx, ry = tx, ty
            distance = dx * (py - ry) - dy * (px - rx)
    return rx, ry


@njit(cache=True, inline="always")
def _nb_push(
    lines: FloatArray, n: int, x: float, y: float, dx: float, dy: float
) -> int:  # pragma: no cover - compiled
    lines[n, 0] = x
    lines[n, 1] = y
    lines[n, 2] = dx
    lines[n, 3] = dy
    return n + 1


@njit(cache=True)
def _nb_edge_lines(
    lines: FloatArray,
    nl: int,
    edges: FloatArray,
    order: np.ndarray,
    n_order: int,
    px: float,
    py: float,
    vx: float,
    vy: float,
    r: float,
    inv_t: float,
) -> int:  # pragma: no cover - compiled
    """:func:`_edge_lines` on an array line buffer; returns the new line count."""
    r_sq = r * r
    rinv = r * inv_t
    for q in range(n_order):
        e = order[q]
        ax, ay, bx, by = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
        ux, uy, pux, puy = edges[e, 4], edges[e, 5], edges[e, 6], edges[e, 7]
        nux, nuy = edges[e, 8], edges[e, 9]
        r1x, r1y = ax - px, ay - py
        r2x, r2y = bx - px, by - py
        covered = False
        for j in range(nl):
            lpx, lpy, ldx, ldy = lines[j, 0], lines[j, 1], lines[j, 2], lines[j, 3]
            if (inv_t * r1x - lpx) * ldy - (inv_t * r1y - lpy) * ldx - rinv >= -RVO_EPSILON and (
                inv_t * r2x - lpx
            ) * ldy - (inv_t * r2y - lpy) * ldx - rinv >= -RVO_EPSILON:
                covered = True
                break
        if covered:
            continue
        d1 = r1x * r1x + r1y * r1y
        d2 = r2x * r2x + r2y * r2y
        ox, oy = bx - ax, by - ay
        s = (-r1x * ox - r1y * oy) / (ox * ox + oy * oy)
        lx, ly = -r1x - s * ox, -r1y - s * oy
        d_line = lx * lx + ly * ly
        if s < 0.0 and d1 <= r_sq:
            n = math.sqrt(d1)
            if n > 0.0:
                nl = _nb_push(lines, nl, 0.0, 0.0, -r1y / n, r1x / n)
            continue
        if s > 1.0 and d2 <= r_sq:
            n = math.sqrt(d2)
            if n > 0.0 and r2x * nuy - r2y * nux >= 0.0:
                nl = _nb_push(lines, nl, 0.0, 0.0, -r2y / n, r2x / n)
            continue
        if 0.0 <= s <= 1.0 and d_line <= r_sq:
            nl = _nb_push(lines, nl, 0.0, 0.0, -ux, -uy)
            continue
        same = False
        if s < 0.0 and d_line <= r_sq:
            same = True
            leg = math.sqrt(d1 - r_sq)
            llx, lly = (r1x * leg - r1y * r) / d1, (r1x * r + r1y * leg) / d1
            rlx, rly = (r1x * leg + r1y * r) / d1, (-r1x * r + r1y * leg) / d1
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = ax, ay, ux, uy, pux, puy
            o2x, o2y, o2ux, o2uy = ax, ay, ux, uy
        elif s > 1.0 and d_line <= r_sq:
            same = True
            leg = math.sqrt(d2 - r_sq)
            llx, lly = (r2x * leg - r2y * r) / d2, (r2x * r + r2y * leg) / d2
            rlx, rly = (r2x * leg + r2y * r) / d2, (-r2x * r + r2y * leg) / d2
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = bx, by, nux, nuy, ux, uy
            o2x, o2y, o2ux, o2uy = bx, by, nux, nuy
        else:
            leg1 = math.sqrt(d1 - r_sq)
            llx, lly = (r1x * leg1 - r1y * r) / d1, (r1x * r + r1y * leg1) / d1
            leg2 = math.sqrt(d2 - r_sq)
            rlx, rly = (r2x * leg2 + r2y * r) / d2, (-r2x * r + r2y * leg2) / d2
            o1x, o1y, o1ux, o1uy, o1pux, o1puy = ax, ay, ux, uy, pux, puy
            o2x, o2y, o2ux, o2uy = bx, by, nux, nuy
        left_foreign = False
        right_foreign = False
        if llx * (-o1puy) - lly * (-o1pux) >= 0.0:
            llx, lly = -o1pux, -o1puy
            left_foreign = True
        if rlx * o2uy - rly * o2ux <= 0.0:
            rlx, rly = o2ux, o2uy
            right_foreign = True
        lcx, lcy = inv_t * (o1x - px), inv_t * (o1y - py)
        rcx, rcy = inv_t * (o2x - px), inv_t * (o2y - py)
        cvx, cvy = rcx - lcx, rcy - lcy
        wlx, wly = vx - lcx, vy - lcy
        wrx, wry = vx - rcx, vy - rcy
        t = 0.5 if same else (wlx * cvx + wly * cvy) / (cvx * cvx + cvy * cvy)
        t_left = wlx * llx + wly * lly
        t_right = wrx * rlx + wry * rly
        if (t < 0.0 and t_left < 0.0) or (same and t_left < 0.0 and t_right < 0.0):
            n = math.sqrt(wlx * wlx + wly * wly)
            uwx, uwy = wlx / n, wly / n
            nl = _nb_push(lines, nl, lcx + rinv * uwx, lcy + rinv * uwy, uwy, -uwx)
            continue
        if t > 1.0 and t_right < 0.0:
            n = math.sqrt(wrx * wrx + wry * wry)
            uwx, uwy = wrx / n, wry / n
            nl = _nb_push(lines, nl, rcx + rinv * uwx, rcy + rinv * uwy, uwy, -uwx)
            continue
        inf = math.inf
        if t < 0.0 or t > 1.0 or same:
            d_cut = inf
        else:
            qx, qy = wlx - t * cvx, wly - t * cvy
            d_cut = qx * qx + qy * qy
        if t_left < 0.0:
            d_left = inf
        else:
            qx, qy = wlx - t_left * llx, wly - t_left * lly
            d_left = qx * qx + qy * qy
        if t_right < 0.0:
            d_right = inf
        else:
            qx, qy = wrx - t_right * rlx, wry - t_right * rly
            d_right = qx * qx + qy * qy
        if d_cut <= d_left and d_cut <= d_right:
            dx, dy = -o1ux, -o1uy
            nl = _nb_push(lines, nl, lcx - rinv * dy, lcy + rinv * dx, dx, dy)
        elif d_left <= d_right:
            if not left_foreign:
                nl = _nb_push(lines, nl, lcx - rinv * lly, lcy + rinv * llx, llx, lly)
        elif not right_foreign:
            dx, dy = -rlx, -rly
            nl = _nb_push(lines, nl, rcx - rinv * dy, rcy + rinv * dx, dx, dy)
    return nl


@njit(cache=True, inline="always")
def _nb_disc_line(
    lines: FloatArray,
    nl: int,
    px: float,
    py: float,
    vx: float,
    vy: float,
    r: float,
    cx: float,
    cy: float,
    cr: float,
    inv_t: float,
) -> int:  # pragma: no cover - compiled
    """:func:`_disc_line` appended to an array line buffer; returns the new line count."""
    rx, ry = cx - px, cy - py
    dist_sq = rx * rx + ry * ry
    comb = r + cr
    comb_sq = comb * comb
    if dist_sq <= comb_sq:
        n = math.sqrt(dist_sq)
        if n == 0.0:
            return nl
        return _nb_push(lines, nl, 0.0, 0.0, -ry / n, rx / n)
    wx, wy = vx - inv_t * rx, vy - inv_t * ry
    w_sq = wx * wx + wy * wy
    dot1 = wx * rx + wy * ry
    if dot1 < 0.0 and dot1 * dot1 > comb_sq * w_sq:
        wl = math.sqrt(w_sq)
        uwx, uwy = wx / wl, wy / wl
        dx, dy = uwy, -uwx
        s = comb * inv_t - wl
        ux, uy = s * uwx, s * uwy
    else:
        leg = math.sqrt(dist_sq - comb_sq)
        if rx * wy - ry * wx > 0.0:
            dx, dy = (rx * leg - ry * comb) / dist_sq, (rx * comb + ry * leg) / dist_sq
        else:
            dx, dy = -(rx * leg + ry * comb) / dist_sq, -(-rx * comb + ry * leg) / dist_sq
        dot2 = vx * dx + vy * dy
        ux, uy = dot2 * dx - vx, dot2 * dy - vy
    return _nb_push(lines, nl, vx + ux, vy + uy, dx, dy)


@njit(cache=True, inline="always")
def _nb_pair_line(
    lines: FloatArray,
    nl: int,
    rx: float,
    ry: float,
    vrx: float,
    vry: float,
    comb: float,
    vx: float,
    vy: float,
    share: float,
    inv_tau: float,
    inv_dt: float,
    tiebreak: float,
) -> int:  # pragma: no cover - compiled
    """One pair of :func:`_pair_lines` (same operations), appended to the line buffer."""
    dist_sq = rx * rx + ry * ry
    comb_sq = comb * comb
    coll = dist_sq <= comb_sq
    inv_h = inv_dt if coll else inv_tau
    wx = vrx - inv_h * rx
    wy = vry - inv_h * ry
    w_sq = wx * wx + wy * wy
    dot1 = wx * rx + wy * ry
    cut = coll or (dot1 < 0.0 and dot1 * dot1 > comb_sq * w_sq)
    if cut:
        wl = math.sqrt(w_sq)
        if wl <= 1e-12:
            uwx, uwy = -tiebreak, 0.0
        else:
            inv_wl = 1.0 / wl
            uwx, uwy = wx * inv_wl, wy * inv_wl
        cs = comb * inv_h - wl
        return _nb_push(lines, nl, vx + share * (cs * uwx), vy + share * (cs * uwy), uwy, -uwx)
    inv_d = 1.0 / dist_sq
    leg = math.sqrt(dist_sq - comb_sq)
    rl, rc, cl, cc = rx * leg, ry * comb, rx * comb, ry * leg
    if rx * wy - ry * wx > 0.0:
        ldx, ldy = (rl - rc) * inv_d, (cl + cc) * inv_d
    else:
        ldx, ldy = -(rl + rc) * inv_d, (cl - cc) * inv_d
    dot2 = vrx * ldx + vry * ldy
    return _nb_push(
        lines, nl, vx + share * (dot2 * ldx - vrx), vy + share * (dot2 * ldy - vry), ldx, ldy
    )


@njit(cache=True)
def _nb_orca(
    pos: FloatArray,
    vel: FloatArray,
    rad: FloatArray,
    pref: FloatArray,
    vmax: FloatArray,
    rob_p: FloatArray,
    rob_v: FloatArray,
    rob_r: FloatArray,
    edges: FloatArray,
    e_geom: FloatArray,
    e_start: np.ndarray,
    e_items: np.ndarray,
    circles: FloatArray,
    c_geom: FloatArray,
    c_start: np.ndarray,
    c_items: np.ndarray,
    neighbor_dist: float,
    max_neighbors: int,
    inv_tau: float,
    inv_to: float,
    tau_o: float,
    inv_dt: float,
    margin: float,
    out: FloatArray,
) -> int:  # pragma: no cover - compiled
    """New velocities ``out (n, 2)`` of all agents; returns how many needed linearProgram3.
    ``rob_*`` are the robots. Same lines in the same order as the Python step (edges and
    discs nearest first, agents nearest first, then robots; ties: lower index), found
    through grids: the obstacles' (``e_*``, ``c_*``, built once per obstacle set) and the
    agents' (built here, cells of half ``neighbor_dist``)."""
    n = pos.shape[0]
    n_rob = rob_p.shape[0]
    n_edges = edges.shape[0]
    n_disc = circles.shape[0]
    k_max = min(max_neighbors, n - 1)
    cap = n_edges + n_disc + max(k_max, 0) + n_rob + 1
    lines = np.empty((cap, 4))
    proj = np.empty((cap, 4))
    buf_d = np.empty(max(n_edges, n_disc, k_max, 1))
    buf_j = np.empty(max(n_edges, n_disc, k_max, 1), dtype=np.int64)
    seen_e = np.full(n_edges, -1, dtype=np.int64)
    seen_c = np.full(n_disc, -1, dtype=np.int64)
    n_inf = 0
    # Agent neighbours (RVO2's computeNeighbors), all agents at once.
    k_nb = max(k_max, 0)
    nbr = np.empty((n, max(k_nb, 1)), dtype=np.int64)
    cnt = np.empty(n, dtype=np.int64)
    nearest_neighbors(pos, neighbor_dist, k_nb, nbr, cnt)
    ex0, ey0, e_inv, enx, eny = e_geom[0], e_geom[1], e_geom[2], int(e_geom[3]), int(e_geom[4])
    cx0, cy0, c_inv, cnx, cny = c_geom[0], c_geom[1], c_geom[2], int(c_geom[3]), int(c_geom[4])
    for i in range(n):
        px, py = pos[i, 0], pos[i, 1]
        vx, vy = vel[i, 0], vel[i, 1]
        r = rad[i]
        rng = tau_o * vmax[i] + r
        rng_sq = rng * rng
        reach = rng * (1.0 + 1e-9) + 1e-9 * (1.0 + abs(px) + abs(py))  # see nearest_neighbors
        # Polygon edges: visible and within range, nearest first (ties: lower index).
        k = 0
        if n_edges:
            gx0 = cell_index(px - reach, ex0, e_inv, enx)
            gx1 = cell_index(px + reach, ex0, e_inv, enx)
            gy0 = cell_index(py - reach, ey0, e_inv, eny)
            gy1 = cell_index(py + reach, ey0, e_inv, eny)
            for gy in range(gy0, gy1 + 1):
                for gx in range(gx0, gx1 + 1):
                    cell = gy * enx + gx
                    for q in range(e_start[cell], e_start[cell + 1]):
                        e = e_items[q]
                        if seen_e[e] == i:
                            continue
                        seen_e[e] = i
                        ax, ay = edges[e, 0], edges[e, 1]
                        abx, aby = edges[e, 2] - ax, edges[e, 3] - ay
                        apx, apy = px - ax, py - ay
                        if apx * aby - apy * abx <= 0.0:
                            continue
                        s = (apx * abx + apy * aby) / (abx * abx + aby * aby)
                        s = min(max(s, 0.0), 1.0)
                        qx, qy = apx - s * abx, apy - s * aby
                        d2 = qx * qx + qy * qy
                        if not d2 < rng_sq:
                            continue
                        k = _nb_insert_nearest(buf_d, buf_j, k, n_edges, d2, e)
        nl = _nb_edge_lines(lines, 0, edges, buf_j, k, px, py, vx, vy, r, inv_to)
        # Discs within range, nearest surface first.
        k = 0
        if n_disc:
            gx0 = cell_index(px - reach, cx0, c_inv, cnx)
            gx1 = cell_index(px + reach, cx0, c_inv, cnx)
            gy0 = cell_index(py - reach, cy0, c_inv, cny)
            gy1 = cell_index(py + reach, cy0, c_inv, cny)
            for gy in range(gy0, gy1 + 1):
                for gx in range(gx0, gx1 + 1):
                    cell = gy * cnx + gx
                    for q in range(c_start[cell], c_start[cell + 1]):
                        c = c_items[q]
                        if seen_c[c] == i:
                            continue
                        seen_c[c] = i
                        ddx, ddy = px - circles[c, 0], py - circles[c, 1]
                        dc = math.sqrt(ddx * ddx + ddy * ddy) - circles[c, 2]
                        if not dc < rng:
                            continue
                        k = _nb_insert_nearest(buf_d, buf_j, k, n_disc, dc, c)
        for q in range(k):
            c = buf_j[q]
            nl = _nb_disc_line(
                lines, nl, px, py, vx, vy, r, circles[c, 0], circles[c, 1], circles[c, 2], inv_to
            )
        n_obst = nl
        for q in range(cnt[i]):
            j = nbr[i, q]
            nl = _nb_pair_line(
                lines,
                nl,
                pos[j, 0] - px,
                pos[j, 1] - py,
                vx - vel[j, 0],
                vy - vel[j, 1],
                r + rad[j] + 2.0 * margin,
                vx,
                vy,
                0.5,
                inv_tau,
                inv_dt,
                1.0 if j > i else -1.0,
            )
        # Robots: all within neighbor_dist of their disc, full responsibility.
        for j in range(n_rob):
            rx, ry = rob_p[j, 0] - px, rob_p[j, 1] - py
            reach_r = neighbor_dist + rob_r[j]
            if not rx * rx + ry * ry < reach_r * reach_r:
                continue
            nl = _nb_pair_line(
                lines,
                nl,
                rx,
                ry,
                vx - rob_v[j, 0],
                vy - rob_v[j, 1],
                r + rob_r[j] + 2.0 * margin,
                vx,
                vy,
                1.0,
                inv_tau,
                inv_dt,
                1.0,
            )
        fail, ox, oy = _nb_lp2(lines, nl, vmax[i], pref[i, 0], pref[i, 1], False)
        if fail < nl:
            n_inf += 1
            ox, oy = _nb_lp3(lines, nl, n_obst, fail, vmax[i], ox, oy, proj)
        out[i, 0] = ox
        out[i, 1] = oy
    return n_inf


@njit(cache=True)
def _nb_prepare(
    pos: FloatArray,
    goals: FloatArray,
    speeds: FloatArray,
    max_speed: float,
    dt: float,
    pref: FloatArray,
    vmax: FloatArray,
) -> None:  # pragma: no cover - compiled
    """:meth:`OrcaAgents.preferred_velocities_dt` into ``pref`` and the speed limits into
    ``vmax`` (``max_speed`` < 0: each agent's preferred speed), the same operations."""
    for i in range(pos.shape[0]):
        dx, dy = goals[i, 0] - pos[i, 0], goals[i, 1] - pos[i, 1]
        dist = math.hypot(dx, dy)
        if dist > 1e-12:
            f = min(speeds[i], dist / dt) / dist
        else:
            f = 0.0
        pref[i, 0] = dx * f
        pref[i, 1] = dy * f
        vmax[i] = max(speeds[i] if max_speed < 0.0 else max_speed, 1e-9)


@njit(cache=True)
def _nb_advance(
    pos: FloatArray, vel: FloatArray, goals: FloatArray, dt: float, tol: float, out: FloatArray
) -> int:  # pragma: no cover - compiled
    """``out = pos + vel * dt``; returns how many agents end within (a hair over) ``tol``
    [m] of their goal (``update_goals`` is needed only then)."""
    near = 0
    tol_wide = tol * (1.0 + 1e-9) + 1e-12
    for i in range(pos.shape[0]):
        x = pos[i, 0] + vel[i, 0] * dt
        y = pos[i, 1] + vel[i, 1] * dt
        out[i, 0] = x
        out[i, 1] = y
        if math.hypot(goals[i, 0] - x, goals[i, 1] - y) < tol_wide:
            near += 1
    return near


@njit(cache=True)
def _nb_step(
    pos: FloatArray,
    vel: FloatArray,
    rad: FloatArray,
    goals: FloatArray,
    speeds: FloatArray,
    max_speed: float,
    dt: float,
    tol: float,
    rob_p: FloatArray,
    rob_v: FloatArray,
    rob_r: FloatArray,
    edges: FloatArray,
    e_geom: FloatArray,
    e_start: np.ndarray,
    e_items: np.ndarray,
    circles: FloatArray,
    c_geom: FloatArray,
    c_start: np.ndarray,
    c_items: np.ndarray,
    neighbor_dist: float,
    max_neighbors: int,
    inv_tau: float,
    inv_to: float,
    tau_o: float,
    margin: float,
    new_pos: FloatArray,
    new_vel: FloatArray,
) -> tuple[int, int]:  # pragma: no cover - compiled
    """One :meth:`OrcaAgents.step` in one call: preferred velocities, ORCA velocities into
    ``new_vel``, positions into ``new_pos``; returns (agents that needed linearProgram3,
    agents near their goal)."""
    n = pos.shape[0]
    pref = np.empty((n, 2))
    vmax = np.empty(n)
    _nb_prepare(pos, goals, speeds, max_speed, dt, pref, vmax)
    n_inf = _nb_orca(
        pos,
        vel,
        rad,
        pref,
        vmax,
        rob_p,
        rob_v,
        rob_r,
        edges,
        e_geom,
        e_start,
        e_items,
        circles,
        c_geom,
        c_start,
        c_items,
        neighbor_dist,
        max_neighbors,
        inv_tau,
        inv_to,
        tau_o,
        1.0 / dt,
        margin,
        new_vel,
    )
    near = _nb_advance(pos, new_vel, goals, dt, tol, new_pos)
    return n_inf, near


_NO_ROBOTS = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


class OrcaAgents(AgentGroup):
    """The ``orca`` model: reactive pedestrians choosing velocities by ORCA (see the module
    docstring for the algorithm and its source). Parameters: :class:`OrcaParams`, given as
    the ``params`` keyword (a mapping or an :class:`OrcaParams`)."""

    Params = OrcaParams

    def __init__(
        self,
        specs: list[AgentSpec],
        rng: np.random.Generator,
        params: OrcaParams | Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(specs, rng)
        self.params: OrcaParams = _make_params(OrcaParams, params)
        self._obst_key: tuple[bytes, bytes, tuple[float, ...]] | None = None
        self._obst: _Obstacles | None = None
        self.infeasible_count = 0
        """Agent-steps on which linearProgram3 was needed (diagnostic)."""
        self._nb_const: tuple[Any, ...] | None = None

    def _obstacles(self, ctx: AgentContext) -> _Obstacles:
        circles = np.asarray(ctx.circles, dtype=float)
        rects = np.asarray(ctx.rects, dtype=float)
        key = (circles.tobytes(), rects.tobytes(), _bounds_key(ctx.bounds))
        if self._obst is None or key != self._obst_key:
            self._obst = _build_obstacles(circles, rects, ctx.bounds, self.params.wall_thickness)
            self._obst_key = key
        return self._obst

    def preferred_velocities_dt(self, dt: float) -> FloatArray:
        """Velocity [m/s] toward each goal at the preferred speed, capped so that an agent
        reaches its goal exactly in one step of ``dt`` [s] instead of overshooting."""
        d = self.goals - self.positions
        dist = np.hypot(d[:, 0], d[:, 1])
        speed = np.minimum(self.pref_speeds, dist / dt)
        safe = np.where(dist > 1e-12, dist, 1.0)
        return d * (np.where(dist > 1e-12, speed, 0.0) / safe)[:, None]

    def _velocities_python(
        self,
        pos: FloatArray,
        vel: FloatArray,
        rad: FloatArray,
        pref: FloatArray,
        vmax: FloatArray,
        src_p: FloatArray,
        src_v: FloatArray,
        src_r: FloatArray,
        ob: _Obstacles,
        inv_tau: float,
        inv_to: float,
        inv_dt: float,
    ) -> tuple[FloatArray, int]:
        """The reference implementation of one ORCA velocity update (numpy for the pair
        half-planes and the proximity queries, plain floats per agent for the rest)."""
        prm = self.params
        # -- agent and robot neighbours (vectorised) -------------------------------------
        n = len(pos)
        m = len(src_p) - n
        rel_all = src_p[None, :, :] - pos[:, None, :]  # [i, j] = p_j - p_i
        d2 = rel_all[..., 0] ** 2 + rel_all[..., 1] ** 2
        d2[:, :n].flat[:: n + 1] = np.inf  # no self pairs
        k = min(prm.max_neighbors, n - 1)
        rows = np.arange(n)[:, None]
        if k > 0:
            # The nearest max_neighbors agents within neighbor_dist, then every robot
            # within neighbor_dist of its disc.
            nb = np.argsort(d2[:, :n], axis=1, kind="stable")[:, :k]
            cols = np.concatenate((nb, np.broadcast_to(np.arange(n, n + m), (n, m))), axis=1)
        else:
            cols = np.broadcast_to(np.arange(n, n + m), (n, m))
        n_pairs = cols.shape[1]
        if n_pairs:
            reach = prm.neighbor_dist + np.where(cols >= n, src_r[cols], 0.0)
            ok = d2[rows, cols] < reach * reach
            pair = _pair_lines(
                rel_all[rows, cols],
                vel[:, None, :] - src_v[cols],
                rad[:, None] + src_r[cols] + 2.0 * prm.safety_margin,
                vel[:, None, :],
                np.where(cols >= n, 1.0, 0.5),
                inv_tau,
                inv_dt,
                np.where(cols > rows, 1.0, -1.0),
            )
            flat = pair[ok].tolist()
            ends = np.cumsum(ok.sum(axis=1)).tolist()
        else:
            flat = []
            ends = [0] * n

        # -- static obstacles near each agent (vectorised proximity query) ---------------
        rng_o = prm.time_horizon_obst * vmax + rad  # RVO2 obstacle range [m]
        # Polygon edges: visible (agent on the outer, right side) and within range.
        ap = pos[:, None, :] - ob.a[None, :, :]  # (n, E, 2)
        side = ap[..., 0] * ob.ab[None, :, 1] - ap[..., 1] * ob.ab[None, :, 0]  # >0: right
        s = np.clip(
            (ap[..., 0] * ob.ab[None, :, 0] + ap[..., 1] * ob.ab[None, :, 1]) / ob.ab_sq[None, :],
            0.0,
            1.0,
        )
        qx = ap[..., 0] - s * ob.ab[None, :, 0]
        qy = ap[..., 1] - s * ob.ab[None, :, 1]
        e_d2 = qx * qx + qy * qy
        e_ok = (side > 0.0) & (e_d2 < (rng_o**2)[:, None])
        e_cnt = e_ok.sum(axis=1).tolist()
        e_order = np.argsort(np.where(e_ok, e_d2, np.inf), axis=1, kind="stable").tolist()
        if len(ob.circles):
            cdx = pos[:, None, 0] - ob.circles[None, :, 0]
            cdy = pos[:, None, 1] - ob.circles[None, :, 1]
            cd = np.sqrt(cdx * cdx + cdy * cdy) - ob.circles[None, :, 2]
            c_ok = cd < rng_o[:, None]
            c_cnt = c_ok.sum(axis=1).tolist()
            c_order = np.argsort(np.where(c_ok, cd, np.inf), axis=1, kind="stable").tolist()
        else:
            c_cnt = [0] * n
            c_order = [[] for _ in range(n)]

        # -- per-agent half-planes and linear programs (plain floats) --------------------
        pl = pos.tolist()
        vl = vel.tolist()
        rl = rad.tolist()
        prefl = pref.tolist()
        vmaxl = vmax.tolist()
        new_v = [(0.0, 0.0)] * n
        edges = ob.edges
        crow = ob.circle_rows
        start = 0
        n_infeasible = 0
        for i in range(n):
            px, py = pl[i]
            vx, vy = vl[i]
            r = rl[i]
            lines: list[Line] = []
            if e_cnt[i]:
                _edge_lines(lines, edges, e_order[i][: e_cnt[i]], px, py, vx, vy, r, inv_to)
            for c in c_order[i][: c_cnt[i]]:
                cx, cy, cr = crow[c]
                ln = _disc_line(px, py, vx, vy, r, cx, cy, cr, inv_to)
                if ln is not None:
                    lines.append(ln)
            n_obst = len(lines)
            lines.extend(flat[start : ends[i]])
            start = ends[i]
            optx, opty = prefl[i]
            fail, rx, ry = _lp2(lines, vmaxl[i], optx, opty, False)
            if fail < len(lines):
                n_infeasible += 1
                rx, ry = _lp3(lines, n_obst, fail, vmaxl[i], rx, ry)
            new_v[i] = (rx, ry)
        return np.array(new_v, dtype=float), n_infeasible

    def step(self, dt: float, ctx: AgentContext) -> None:
        """Advance all agents by ``dt`` [s] with ORCA velocities."""
        if not dt > 0:
            raise ConfigError(f"dt: must be > 0, got {dt}")
        n = len(self)
        if n == 0:
            return
        prm = self.params
        oth = ctx.others
        m = len(oth.radii) if prm.react_to_others else 0
        if m:
            rob_p = np.ascontiguousarray(oth.positions, dtype=float).reshape(m, 2)
            rob_v = np.ascontiguousarray(oth.velocities, dtype=float).reshape(m, 2)
            rob_r = np.ascontiguousarray(oth.radii, dtype=float).reshape(m)
        else:
            rob_p, rob_v, rob_r = _NO_ROBOTS
        ob = self._obstacles(ctx)
        inv_tau = 1.0 / prm.time_horizon
        inv_to = 1.0 / prm.time_horizon_obst
        inv_dt = 1.0 / dt
        if prm.backend == "python":
            self._step_python(dt, ctx, rob_p, rob_v, rob_r, ob, inv_tau, inv_to, inv_dt)
            return
        new_pos = np.empty((n, 2))
        new_vel = np.empty((n, 2))
        const = self._nb_const
        if const is None or const[0] is not ob or const[1] != dt or const[2] is not prm:
            # What stays the same from step to step: the obstacles and the parameters.
            head = (
                -1.0 if prm.max_speed is None else float(prm.max_speed),
                float(dt),
                float(prm.goal_tolerance),
            )
            tail = (
                ob.rows,
                *ob.edge_grid,
                ob.circles,
                *ob.circle_grid,
                float(prm.neighbor_dist),
                int(prm.max_neighbors),
                inv_tau,
                inv_to,
                float(prm.time_horizon_obst),
                float(prm.safety_margin),
            )
            const = self._nb_const = (ob, dt, prm, head, tail)
        args: tuple[Any, ...] = (
            np.ascontiguousarray(self.positions, dtype=float),
            np.ascontiguousarray(self.velocities, dtype=float),
            np.ascontiguousarray(self.radii, dtype=float),
            np.ascontiguousarray(self.goals, dtype=float),
            np.ascontiguousarray(self.pref_speeds, dtype=float),
            *const[3],
            rob_p,
            rob_v,
            rob_r,
            *const[4],
            new_pos,
            new_vel,
        )
        n_inf, near = _nb_step(*args)
        self.infeasible_count += n_inf
        self.velocities = new_vel
        self.positions = new_pos
        if near:
            self.update_goals(ctx, tolerance=prm.goal_tolerance)

    def _step_python(
        self,
        dt: float,
        ctx: AgentContext,
        rob_p: FloatArray,
        rob_v: FloatArray,
        rob_r: FloatArray,
        ob: _Obstacles,
        inv_tau: float,
        inv_to: float,
        inv_dt: float,
    ) -> None:
        """:meth:`step` with the reference backend."""
        prm = self.params
        n = len(self)
        pos = self.positions
        vel = self.velocities
        rad = self.radii
        pref = self.preferred_velocities_dt(dt)
        vmax = self.pref_speeds if prm.max_speed is None else np.full(n, prm.max_speed)
        vmax = np.maximum(vmax, 1e-9)
        src_p = np.concatenate((pos, rob_p))
        src_v = np.concatenate((vel, rob_v))
        src_r = np.concatenate((rad, rob_r))
        new_vel, n_infeasible = self._velocities_python(
            pos, vel, rad, pref, vmax, src_p, src_v, src_r, ob, inv_tau, inv_to, inv_dt
        )
        self.infeasible_count += n_infeasible
        self.velocities = new_vel
        self.positions = pos + self.velocities * dt
        self.update_goals(ctx, tolerance=prm.goal_tolerance)
