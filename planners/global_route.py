"""Shared pieces of the classical planners (:mod:`navkit.planners.teb`,
:mod:`navkit.planners.ompl_planner`): the footprint as discs, a memory of the static
obstacles seen so far, the footprint occupancy grid that backs OMPL's validity checker, and
the global route on which TEB places its local goal (:class:`navkit.routes.Route`, the one
route class of navkit, re-exported here).

Footprint model. The robot's box (length x width, reference point at the rear axle, see
:mod:`navkit.robot`) is covered by ``n`` equal discs whose centres lie on the body axis:
the box is cut into ``n`` cells of length ``length / n``; each disc is the circumcircle of
its cell, radius ``hypot(length / (2 n), width / 2)``. The union of the discs contains the
box, so a disc clearance ``>= m`` implies a box clearance ``>= m`` (the usual
multi-circle footprint of TEB and of many MPC planners).

Footprint grid. A pose ``(x, y, theta)`` is valid when every disc centre has clearance
``> r_disc + margin`` to every obstacle and wall. The grid stores, at nodes spaced ``h``
[m], whether a disc centre placed there would be free with the threshold raised by
``h / sqrt(2)``: the distance function is 1-Lipschitz and any point lies within
``h / sqrt(2)`` of its nearest node, so the nearest-node lookup never declares a colliding
pose valid. The distances at the nodes are exact (analytic point-to-disc and point-to-box),
computed once per map in windows around each obstacle. A lookup is three index operations
on a ``bytes`` object (1.4-2.4 us per call from OMPL on the shared machine, see
``benchmarks/bench_classical.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from navkit.config import ConfigError
from navkit.geometry import EMPTY_CIRCLES, EMPTY_RECTS, FloatArray, point_rect_distance
from navkit.robot import RobotConfig
from navkit.routes import Route

__all__ = ["FootprintGrid", "ObstacleMemory", "Route", "footprint_discs", "rect_discs"]


def footprint_discs(robot: RobotConfig, n: int = 3) -> tuple[FloatArray, float]:
    """Offsets [m] of ``n`` disc centres ahead of the rear axle along the heading, and the
    common disc radius [m], such that the discs cover the footprint box (module docstring)."""
    if n < 1:
        raise ConfigError(f"footprint discs: n must be >= 1, got {n}")
    cell = robot.length / n
    offsets = -robot.rear_overhang + (np.arange(n) + 0.5) * cell
    return offsets.astype(float), float(math.hypot(0.5 * cell, 0.5 * robot.width))


def rect_discs(rects: FloatArray, cell: float = 0.15) -> FloatArray:
    """Discs ``(M, 3)`` covering oriented boxes ``(K, 5)``: each box is cut into a grid of
    cells no larger than ``cell`` [m] a side, each cell replaced by its circumcircle. The
    union covers the box and exceeds it by at most ``(sqrt(2) - 1) / 2 * cell`` beyond an
    edge (0.031 m for the default)."""
    if len(rects) == 0:
        return EMPTY_CIRCLES
    out = []
    for cx, cy, ln, wd, yaw in np.atleast_2d(rects):
        nl = max(math.ceil(ln / cell), 1)
        nw = max(math.ceil(wd / cell), 1)
        sl, sw = ln / nl, wd / nw
        r = 0.5 * math.hypot(sl, sw)
        u = (np.arange(nl) + 0.5) * sl - 0.5 * ln
        w = (np.arange(nw) + 0.5) * sw - 0.5 * wd
        gu, gw = np.meshgrid(u, w, indexing="ij")
        c, s = math.cos(yaw), math.sin(yaw)
        x = cx + c * gu - s * gw
        y = cy + s * gu + c * gw
        out.append(np.column_stack((x.ravel(), y.ravel(), np.full(x.size, r))))
    return np.concatenate(out)


class ObstacleMemory:
    """Static obstacles seen so far (the union of every observation's ``circles`` and
    ``rects``), as a planner that maps its surroundings would keep them. Exact duplicates
    (after rounding to 1 mm) are merged; :attr:`version` increases when something new is
    added, so callers can rebuild what depends on the map only then."""

    def __init__(self) -> None:
        self._keys: set[tuple[str, tuple[float, ...]]] = set()
        self._circles: list[FloatArray] = []
        self._rects: list[FloatArray] = []
        self.version = 0
        self.circles: FloatArray = EMPTY_CIRCLES
        self.rects: FloatArray = EMPTY_RECTS

    def add(self, circles: FloatArray, rects: FloatArray) -> bool:
        """Merge an observation's obstacles; True if anything was new."""
        new = False
        for kind, arr, store in (("c", circles, self._circles), ("r", rects, self._rects)):
            for row in np.asarray(arr, dtype=float).reshape(-1, 3 if kind == "c" else 5):
                key: tuple[str, tuple[float, ...]] = (
                    kind,
                    tuple(float(x) for x in np.round(np.asarray(row, dtype=float), 3).ravel()),
                )
                if key not in self._keys:
                    self._keys.add(key)
                    store.append(row.copy())
                    new = True
        if new:
            self.version += 1
            self.circles = np.array(self._circles).reshape(-1, 3)
            self.rects = np.array(self._rects).reshape(-1, 5)
        return new


class FootprintGrid:
    """Occupancy grid of the disc-covered footprint (see the module docstring).

    ``bounds`` ``(xmin, ymin, xmax, ymax)`` [m] is the arena; with ``walls`` its border is an
    obstacle, otherwise disc centres may leave it by up to ``pad`` [m]. ``margin`` [m] is the
    required clearance of the discs. Two grids are kept: with the margin, and without it
    (``tight``), for the neighbourhood of the start and the goal, where a robot that already
    passes closer than the margin must still be able to plan away.
    """

    def __init__(
        self,
        bounds: tuple[float, float, float, float],
        circles: FloatArray,
        rects: FloatArray,
        offsets: FloatArray,
        radius: float,
        margin: float,
        resolution: float = 0.02,
        walls: bool = True,
        pad: float = 0.4,
    ) -> None:
        if resolution <= 0:
            raise ConfigError(f"footprint grid: resolution must be positive, got {resolution}")
        if margin < 0:
            raise ConfigError(f"footprint grid: margin must be >= 0, got {margin}")
        self.bounds = bounds
        self.offsets = np.asarray(offsets, dtype=float)
        self.radius = float(radius)
        self.margin = float(margin)
        self.h = float(resolution)
        self.walls = walls
        xmin, ymin, xmax, ymax = bounds
        self.x0, self.y0 = xmin - pad, ymin - pad
        self.nx = math.ceil((xmax - xmin + 2 * pad) / self.h) + 1
        self.ny = math.ceil((ymax - ymin + 2 * pad) / self.h) + 1
        self.eps = self.h / math.sqrt(2.0)
        # Distances beyond this cap never change a decision; windows use it as their reach.
        self._cap = self.radius + self.margin + self.eps + 0.5
        xs = self.x0 + np.arange(self.nx) * self.h
        ys = self.y0 + np.arange(self.ny) * self.h
        self._xs, self._ys = xs, ys
        dist = np.full((self.nx, self.ny), self._cap)
        if walls:
            dx = np.minimum(xs - xmin, xmax - xs)
            dy = np.minimum(ys - ymin, ymax - ys)
            dist = np.minimum(dist, np.minimum(dx[:, None], dy[None, :]))
        self._static = dist
        self.circles = np.asarray(circles, dtype=float).reshape(-1, 3)
        self.rects = np.asarray(rects, dtype=float).reshape(-1, 5)
        for c in self.circles:
            self._add_disc(self._static, c[0], c[1], c[2])
        for r in self.rects:
            self._add_rect(self._static, r)
        self.static_free = self._static > self.radius + self.margin + self.eps
        self.static_free_tight = self._static > self.radius + self.eps
        self.set_agents(np.zeros((0, 2)), np.zeros(0))

    # -- construction --------------------------------------------------------------------
    def _window(self, cx: float, cy: float, reach: float) -> tuple[slice, slice] | None:
        i0 = max(int((cx - reach - self.x0) / self.h), 0)
        i1 = min(int((cx + reach - self.x0) / self.h) + 2, self.nx)
        j0 = max(int((cy - reach - self.y0) / self.h), 0)
        j1 = min(int((cy + reach - self.y0) / self.h) + 2, self.ny)
        if i0 >= i1 or j0 >= j1:
            return None
        return slice(i0, i1), slice(j0, j1)

    def _add_disc(self, dist: FloatArray, cx: float, cy: float, r: float) -> None:
        win = self._window(cx, cy, r + self._cap)
        if win is None:
            return
        xs, ys = self._xs[win[0]], self._ys[win[1]]
        d = np.hypot(xs[:, None] - cx, ys[None, :] - cy) - r
        dist[win] = np.minimum(dist[win], d)

    def _add_rect(self, dist: FloatArray, rect: FloatArray) -> None:
        reach = 0.5 * math.hypot(rect[2], rect[3]) + self._cap
        win = self._window(rect[0], rect[1], reach)
        if win is None:
            return
        xs, ys = self._xs[win[0]], self._ys[win[1]]
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        d = point_rect_distance(np.column_stack((gx.ravel(), gy.ravel())), rect[None])
        dist[win] = np.minimum(dist[win], d.reshape(gx.shape))

    def set_agents(
        self, positions: FloatArray, radii: FloatArray, extra_margin: float = 0.0
    ) -> None:
        """Add agents' discs (current positions, radius + ``extra_margin`` [m] on top of the
        grid's margin) to the grid, replacing the previous agents."""
        dist = self._static
        positions = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(positions):
            dist = dist.copy()
            for p, r in zip(positions, np.asarray(radii, dtype=float), strict=True):
                self._add_disc(dist, float(p[0]), float(p[1]), float(r) + extra_margin)
        self.dist = dist
        self.free = dist > self.radius + self.margin + self.eps
        self.free_tight = dist > self.radius + self.eps
        self._free_b = self.free.astype(np.uint8).tobytes()
        self._tight_b = self.free_tight.astype(np.uint8).tobytes()

    # -- queries -------------------------------------------------------------------------
    def valid_poses(
        self, poses: FloatArray, tight: bool = False, static_only: bool = False
    ) -> np.ndarray:
        """Vectorised validity ``(N,)`` of poses ``(N, 3)`` [m, m, rad]; ``tight`` drops
        the margin, ``static_only`` ignores the agents added by :meth:`set_agents`."""
        poses = np.atleast_2d(np.asarray(poses, dtype=float))
        if static_only:
            grid = self.static_free_tight if tight else self.static_free
        else:
            grid = self.free_tight if tight else self.free
        ok = np.ones(len(poses), dtype=bool)
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        for o in self.offsets:
            i = np.rint((poses[:, 0] + o * c - self.x0) / self.h).astype(int)
            j = np.rint((poses[:, 1] + o * s - self.y0) / self.h).astype(int)
            inside = (i >= 0) & (j >= 0) & (i < self.nx) & (j < self.ny)
            ok &= inside
            ok[inside] &= grid[i[inside], j[inside]]
        return ok

    def checker(
        self, relax: Sequence[tuple[float, float]] = (), relax_radius: float = 0.0
    ) -> Callable[[Any], bool]:
        """An OMPL validity checker (``state -> bool``, a Python ``bool`` as OMPL 2.0
        requires) on SE2-like states. Within ``relax_radius`` [m] of a point of ``relax``
        the margin is dropped (the tight grid)."""
        free_b, tight_b = self._free_b, self._tight_b
        offs = tuple(float(o) for o in self.offsets)
        x0, y0, inv, nx, ny = self.x0, self.y0, 1.0 / self.h, self.nx, self.ny
        pts = tuple((float(a), float(b)) for a, b in relax)
        r2 = relax_radius * relax_radius
        cos, sin = math.cos, math.sin

        def is_valid(state: Any) -> bool:
            x = state.getX()
            y = state.getY()
            th = state.getYaw()
            c = cos(th)
            s = sin(th)
            grid = free_b
            for px, py in pts:
                if (x - px) * (x - px) + (y - py) * (y - py) < r2:
                    grid = tight_b
                    break
            for o in offs:
                i = int((x + o * c - x0) * inv + 0.5)
                j = int((y + o * s - y0) * inv + 0.5)
                if i < 0 or j < 0 or i >= nx or j >= ny or not grid[i * ny + j]:
                    return False
            return True

        return is_valid
