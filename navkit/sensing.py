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
top speed of 0.6 m/s (the issue asks for at least 2.5 m) and eight times PathRL's 0.4 m path;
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
    disc of ``circles (M, 3)``; ``max_range`` where nothing is hit, 0 if inside a disc."""
    if len(circles) == 0:
        return np.full(len(dirs), max_range)
    cx = circles[:, 0] - ox
    cy = circles[:, 1] - oy
    proj = dirs[:, 0:1] * cx + dirs[:, 1:2] * cy  # (B, M)
    c2 = cx * cx + cy * cy - circles[:, 2] ** 2  # (M,) <0 if origin inside
    disc = proj * proj - c2
    hit = (disc >= 0.0) & ((proj > 0.0) | (c2 < 0.0))
    t = proj - np.sqrt(np.where(hit, disc, 0.0))
    t = np.where(hit, np.maximum(t, 0.0), max_range)
    return np.minimum(t.min(axis=1), max_range)


def ray_segment_ranges(
    ox: float, oy: float, dirs: FloatArray, segments: FloatArray, max_range: float
) -> FloatArray:
    """Range [m] along each unit direction ``dirs (B, 2)`` to the nearest of ``segments
    (S, 4)``; ``max_range`` where nothing is hit."""
    if len(segments) == 0:
        return np.full(len(dirs), max_range)
    px = segments[:, 0] - ox
    py = segments[:, 1] - oy
    ex = segments[:, 2] - segments[:, 0]
    ey = segments[:, 3] - segments[:, 1]
    ux = dirs[:, 0:1]
    uy = dirs[:, 1:2]
    den = ux * ey - uy * ex  # (B, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / den
        t = (px * ey - py * ex) * inv
        s = (px * uy - py * ux) * inv
    ok = (np.abs(den) > 1e-12) & (t >= 0.0) & (s >= 0.0) & (s <= 1.0)
    t = np.where(ok, t, max_range)
    return np.minimum(t.min(axis=1), max_range)


class Laser:
    """A planar laser scanner; :meth:`scan` returns ranges [m] for the configured beams."""

    def __init__(self, config: SensorConfig) -> None:
        self.config = config
        self.angles = config.beam_angles
        self._cos = np.cos(self.angles)
        self._sin = np.sin(self.angles)

    def scan(
        self,
        x: float,
        y: float,
        theta: float,
        circles: FloatArray,
        segments: FloatArray,
    ) -> FloatArray:
        """Ranges [m] from the sensor pose ``(x, y, theta)`` against discs and segments
        (already culled to the neighbourhood by the caller or not: both are correct)."""
        c, s = math.cos(theta), math.sin(theta)
        dirs = np.empty((len(self.angles), 2))
        dirs[:, 0] = c * self._cos - s * self._sin
        dirs[:, 1] = s * self._cos + c * self._sin
        r = self.config.max_range
        a = ray_circle_ranges(x, y, dirs, circles, r)
        b = ray_segment_ranges(x, y, dirs, segments, r)
        return np.minimum(a, b)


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
