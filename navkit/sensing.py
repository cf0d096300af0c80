"""The robot's sensing, as in the paper: a 180-degree 2D laser and an 84x84 egocentric
costmap built from its returns and the robot's own footprint; plus the relative goal pose.

The laser is mounted at the footprint centre, facing forward. Ranges are computed
analytically (ray-disc and ray-segment intersection) for all beams against all nearby
obstacles at once: no Python loop over beams. Obstacles are culled by distance first, which
is what keeps a step fast in large maps.

Costmap layout (defaults): 84 x 84 cells of 0.05 m (a 4.2 m square). The footprint centre sits
at column 42 (centred laterally) and 21 cells from the bottom edge, so the map shows 3.15 m
ahead, 1.05 m behind and 2.1 m to each side. Why: the laser only sees the front half-plane,
so a robot-centred map would waste half its cells; 3.15 m ahead is over 5 s of travel at the
top speed of 0.6 m/s (at least 2.5 m is the requirement) and eight times PathRL's 0.4 m path;
0.05 m cells draw the 0.3 m x 0.2 m robot as 6 x 4 cells and resolve 1-degree beams up to
about 3 m. Row 0 is the far (forward) edge, column 0 the left edge: image convention, so the
map reads like a picture of the scene in front of the robot. Values: 0 free, 255 laser return,
128 the robot's footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navkit.config import require
from navkit.geometry import FloatArray
from navkit.robot import RobotConfig

FREE = 0
ROBOT = 128
OBSTACLE = 255


@dataclass(frozen=True)
class SensorConfig:
    """Laser and costmap parameters."""

    n_beams: int = 180
    """Number of laser beams, evenly spread over the field of view."""
    fov: float = math.pi
    """Laser field of view [rad], centred on the heading."""
    max_range: float = 4.0
    """Laser maximum range [m]; beams with no return report this value."""
    costmap_size: int = 84
    """Costmap side [cells]."""
    costmap_resolution: float = 0.05
    """Costmap cell side [m]."""
    costmap_rows_behind: int = 21
    """Cells between the footprint centre and the costmap's rear (bottom) edge."""
    sensor_range: float = 4.0
    """Range [m] within which obstacles and agents are reported to planners (``oracle``
    planners get everything)."""

    def __post_init__(self) -> None:
        require(self.n_beams >= 2, "n_beams", f"must be >= 2, got {self.n_beams}")
        require(0 < self.fov <= 2 * math.pi, "fov", "must be in (0, 2 pi]")
        require(self.max_range > 0, "max_range", "must be positive")
        require(self.costmap_size >= 8, "costmap_size", "must be >= 8")
        require(self.costmap_resolution > 0, "costmap_resolution", "must be positive")
        require(
            0 <= self.costmap_rows_behind < self.costmap_size,
            "costmap_rows_behind",
            "must lie inside the map",
        )
        require(self.sensor_range > 0, "sensor_range", "must be positive")

    @property
    def beam_angles(self) -> FloatArray:
        """Beam angles [rad] in the robot frame, from right (-fov/2) to left (+fov/2)."""
        return np.linspace(-0.5 * self.fov, 0.5 * self.fov, self.n_beams)

    @property
    def view_ahead(self) -> float:
        """Distance [m] the costmap shows ahead of the footprint centre."""
        return (self.costmap_size - self.costmap_rows_behind) * self.costmap_resolution


def ray_circle_ranges(
    ox: float, oy: float, dirs: FloatArray, circles: FloatArray, max_range: float
) -> FloatArray:
    """Range [m] along each unit direction ``dirs (B, 2)`` from ``(ox, oy)`` to the nearest
    disc of ``circles (M, 3)``; ``max_range`` where nothing is hit, 0 if inside a disc.

    Arrays are laid out ``(M, B)`` so the final reduction runs over the leading axis, which
    numpy does several times faster than over a short trailing axis.
    """
    if len(circles) == 0:
        return np.full(len(dirs), max_range)
    cx = (circles[:, 0] - ox)[:, None]
    cy = (circles[:, 1] - oy)[:, None]
    proj = cx * dirs[:, 0] + cy * dirs[:, 1]  # (M, B)
    c2 = cx * cx + cy * cy - (circles[:, 2] ** 2)[:, None]  # (M, 1) < 0 if origin inside
    disc = proj * proj - c2
    t = proj - np.sqrt(np.maximum(disc, 0.0))
    miss = (disc < 0.0) | (t < 0.0)
    t[miss] = max_range
    t[np.broadcast_to(c2 < 0.0, t.shape)] = 0.0
    return np.minimum(t.min(axis=0), max_range)


def ray_segment_ranges(
    ox: float, oy: float, dirs: FloatArray, segments: FloatArray, max_range: float
) -> FloatArray:
    """Range [m] along each unit direction ``dirs (B, 2)`` to the nearest of ``segments
    (S, 4)``; ``max_range`` where nothing is hit. Layout ``(S, B)`` as above."""
    if len(segments) == 0:
        return np.full(len(dirs), max_range)
    px = (segments[:, 0] - ox)[:, None]
    py = (segments[:, 1] - oy)[:, None]
    ex = (segments[:, 2] - segments[:, 0])[:, None]
    ey = (segments[:, 3] - segments[:, 1])[:, None]
    ux = dirs[:, 0]
    uy = dirs[:, 1]
    den = ux * ey - uy * ex  # (S, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (px * ey - py * ex) * inv
        s = (px * uy - py * ux) * inv
    bad = ~((t >= 0.0) & (s >= 0.0) & (s <= 1.0))  # NaN/inf from den == 0 fail too
    t[bad] = max_range
    return np.minimum(t.min(axis=0), max_range)


def ray_box_ranges(
    ox: float, oy: float, dirs: FloatArray, rects: FloatArray, max_range: float
) -> FloatArray:
    """Range [m] along each unit direction ``dirs (B, 2)`` to the nearest oriented box of
    ``rects (K, 5)`` (slab method in each box's frame; 0 if the origin is inside a box).
    About 2.5 times fewer array elements than testing the boxes' four edges as segments."""
    if len(rects) == 0:
        return np.full(len(dirs), max_range)
    c = np.cos(rects[:, 4])[:, None]
    s = np.sin(rects[:, 4])[:, None]
    dx = ox - rects[:, 0:1]
    dy = oy - rects[:, 1:2]
    px = c * dx + s * dy  # origin in each box frame, (K, 1)
    py = -s * dx + c * dy
    ux = c * dirs[:, 0] + s * dirs[:, 1]  # (K, B)
    uy = -s * dirs[:, 0] + c * dirs[:, 1]
    hx = 0.5 * rects[:, 2:3]
    hy = 0.5 * rects[:, 3:4]
    with np.errstate(divide="ignore", invalid="ignore"):
        ix = 1.0 / ux
        iy = 1.0 / uy
        ax = (-hx - px) * ix
        bx = (hx - px) * ix
        ay = (-hy - py) * iy
        by = (hy - py) * iy
    t_near = np.maximum(np.minimum(ax, bx), np.minimum(ay, by))
    t_far = np.minimum(np.maximum(ax, bx), np.maximum(ay, by))
    hit = t_far >= np.maximum(t_near, 0.0)  # NaN (ray parallel on a face) -> no hit
    t = np.maximum(t_near, 0.0)
    t[~hit] = max_range
    return np.minimum(t.min(axis=0), max_range)


def ray_arena_ranges(
    ox: float, oy: float, dirs: FloatArray, width: float, height: float, max_range: float
) -> FloatArray:
    """Range [m] along each unit direction to the inside of the arena walls
    ``[0, width] x [0, height]`` from a point inside it (closed form, no segments)."""
    ux = dirs[:, 0]
    uy = dirs[:, 1]
    with np.errstate(divide="ignore"):
        tx = np.where(ux > 0, (width - ox) / ux, np.where(ux < 0, -ox / ux, np.inf))
        ty = np.where(uy > 0, (height - oy) / uy, np.where(uy < 0, -oy / uy, np.inf))
    return np.minimum(np.minimum(tx, ty), max_range).clip(0.0)


class Laser:
    """A planar laser scanner; :meth:`scan` returns ranges [m] for the configured beams."""

    def __init__(self, config: SensorConfig) -> None:
        self.config = config
        self.angles = config.beam_angles
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)
        self.cos_angles = self._cos
        """cos of each beam angle (for the grid laser kernel)."""
        self.sin_angles = self._sin

    def scan(
        self,
        x: float,
        y: float,
        theta: float,
        circles: FloatArray,
        segments: FloatArray,
        rects: FloatArray | None = None,
        arena: tuple[float, float] | None = None,
    ) -> FloatArray:
        """Ranges [m] from the sensor pose ``(x, y, theta)`` against discs, segments,
        oriented boxes and (if ``arena`` = (width, height) is given) the arena's walls.
        Callers may cull far-away obstacles first; the result is the same."""
        c, s = math.cos(theta), math.sin(theta)
        dirs = np.empty((len(self.angles), 2))
        dirs[:, 0] = c * self._cos - s * self._sin
        dirs[:, 1] = s * self._cos + c * self._sin
        r = self.config.max_range
        out = ray_circle_ranges(x, y, dirs, circles, r)
        if len(segments):
            out = np.minimum(out, ray_segment_ranges(x, y, dirs, segments, r))
        if rects is not None and len(rects):
            out = np.minimum(out, ray_box_ranges(x, y, dirs, rects, r))
        if arena is not None:
            out = np.minimum(out, ray_arena_ranges(x, y, dirs, arena[0], arena[1], r))
        return out


class CostmapRenderer:
    """Rasterises laser returns and the robot's footprint into the egocentric costmap."""

    def __init__(self, config: SensorConfig, robot: RobotConfig) -> None:
        self.config = config
        n = config.costmap_size
        res = config.costmap_resolution
        self._n = n
        self._res = res
        # Footprint-centre cell: column n/2 and row (n - rows_behind) from the top.
        self._row0 = n - config.costmap_rows_behind
        self._col0 = n // 2
        angles = config.beam_angles
        self._cos = np.cos(angles)
        self._sin = np.sin(angles)
        # The footprint mask is constant in the robot frame.
        base = np.zeros((n, n), dtype=np.uint8)
        xs = (self._row0 - np.arange(n) - 0.5) * res  # forward coordinate of each row centre
        ys = (self._col0 - np.arange(n) - 0.5) * res  # leftward coordinate of each column
        fx = np.abs(xs)[:, None] <= 0.5 * robot.length
        fy = np.abs(ys)[None, :] <= 0.5 * robot.width
        base[fx & fy] = ROBOT
        self._base = base

    def render(self, ranges: FloatArray) -> np.ndarray:
        """The ``(n, n)`` uint8 costmap for one scan ``ranges`` [m]."""
        img = self._base.copy()
        hit = ranges < self.config.max_range
        if hit.any():
            r = ranges[hit]
            fwd = r * self._cos[hit]
            left = r * self._sin[hit]
            rows = np.floor(self._row0 - fwd / self._res).astype(np.intp)
            cols = np.floor(self._col0 - left / self._res).astype(np.intp)
            ok = (rows >= 0) & (rows < self._n) & (cols >= 0) & (cols < self._n)
            img[rows[ok], cols[ok]] = OBSTACLE
        return img

    def cell_of(self, fwd: float, left: float) -> tuple[int, int]:
        """(row, col) of a point given in the sensor frame [m] (for tests and plots)."""
        return (
            math.floor(self._row0 - fwd / self._res),
            math.floor(self._col0 - left / self._res),
        )


def relative_goal(x: float, y: float, theta: float, goal: FloatArray) -> FloatArray:
    """Goal ``(x, y, alpha)`` [m, m, rad] in the frame of the pose ``(x, y, theta)``."""
    c, s = math.cos(theta), math.sin(theta)
    dx, dy = goal[0] - x, goal[1] - y
    a = (goal[2] - theta + math.pi) % (2 * math.pi) - math.pi
    return np.array([c * dx + s * dy, -s * dx + c * dy, a])
