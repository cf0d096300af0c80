"""Occupancy-grid worlds: ROS ``map_server`` maps (a YAML file and its PGM/PNG image).

The YAML file has the keys of ROS ``map_server``::

    image: office.pgm          # path, relative to the YAML file (or absolute)
    resolution: 0.05           # cell side [m], > 0
    origin: [0.0, 0.0, 0.0]    # pose (x, y, yaw) of the lower-left pixel [m, m, rad]
    negate: 0                  # 0: dark = occupied; 1: light = occupied
    occupied_thresh: 0.65      # occupancy probability above which a cell is occupied
    free_thresh: 0.196         # occupancy probability below which a cell is free
    mode: trinary              # optional: trinary (default) or scale

A pixel's occupancy probability is ``p = (255 - v) / 255`` for ``negate: 0`` and ``v / 255``
for ``negate: 1``, where ``v`` is the pixel's grey value (the mean of its colour channels).
``p > occupied_thresh`` is occupied, ``p < free_thresh`` free, anything else unknown; a fully
transparent pixel (an alpha channel of 0) is unknown. ``trinary`` and ``scale`` classify cells
identically here (navkit's world is binary: ``scale``'s intermediate probabilities are
unknown cells). ``raw`` mode is refused: its values are not image intensities.

Frames. navkit's scene frame has the map's lower-left corner at ``(0, 0)``: a point ``(x, y)``
of the scene is the point ``(x + origin_x, y + origin_y)`` of the ROS map frame
(:meth:`OccupancyMap.to_map_frame`, :meth:`OccupancyMap.to_scene`). The arena of a map scene
is the map's extent. A rotated map (``origin`` yaw other than 0) is refused; ``map_server``
itself documents that much of ROS ignores that yaw.

In the simulated world an unknown cell is solid, like an occupied one (the laser sees it and
the robot collides with it): a map's unknown cells are the unexplored outside of a building
or the inside of walls, where a robot cannot go. Cells are solid squares of side
``resolution``; the laser (:func:`navkit._kernels.grid_laser_scan`) and the footprint
clearance (:func:`navkit._kernels.grid_box_clearance`) treat them exactly as squares.

Planners see the map as oriented boxes: :attr:`OccupancyMap.rects` is a decomposition of the
solid cells into axis-aligned rectangles (maximal horizontal runs merged with identical runs
of the rows above), so every planner that reads ``Observation.rects`` sees the walls without
knowing about grids.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from navkit.config import ConfigError, from_mapping, require
from navkit.geometry import FloatArray

FREE = 0
OCCUPIED = 1
UNKNOWN = 2

MAX_MAP_CELLS = 25_000_000
"""Largest map accepted [cells] (5000 x 5000): a bigger image is almost surely a mistake, and
the distance transforms of a larger one need gigabytes."""


@dataclass(frozen=True)
class MapFile:
    """The keys of a ``map_server`` YAML file (unknown keys refused)."""

    image: str
    """Image file (PGM, PNG, ...), relative to the YAML file or absolute."""
    resolution: float
    """Cell side [m]."""
    origin: tuple[float, float, float]
    """Pose (x, y, yaw) of the lower-left pixel in the map frame [m, m, rad]."""
    negate: int = 0
    """0: dark pixels are occupied; 1: light pixels are occupied."""
    occupied_thresh: float = 0.65
    """Occupancy probability above which a cell is occupied."""
    free_thresh: float = 0.196
    """Occupancy probability below which a cell is free."""
    mode: Literal["trinary", "scale"] = "trinary"
    """How pixel values are read (``raw`` is not supported)."""

    def __post_init__(self) -> None:
        require(self.resolution > 0, "resolution", f"must be positive, got {self.resolution}")
        require(self.negate in (0, 1), "negate", f"must be 0 or 1, got {self.negate}")
        for name in ("occupied_thresh", "free_thresh"):
            v = getattr(self, name)
            require(0.0 <= v <= 1.0, name, f"must be in [0, 1], got {v}")
        require(
            self.free_thresh <= self.occupied_thresh,
            "free_thresh",
            f"must not exceed occupied_thresh ({self.free_thresh} > {self.occupied_thresh})",
        )
        require(
            self.origin[2] == 0.0,
            "origin",
            f"a rotated map (yaw {self.origin[2]} rad) is not supported; rotate the image",
        )


class OccupancyMap:
    """A loaded occupancy grid. ``cells[i, j]`` is the state (:data:`FREE`, :data:`OCCUPIED`,
    :data:`UNKNOWN`) of the cell ``[i r, (i + 1) r] x [j r, (j + 1) r]`` of the scene frame
    (``i`` along x, ``j`` along y, ``r`` the resolution [m])."""

    def __init__(
        self,
        cells: NDArray[np.uint8],
        resolution: float,
        origin: tuple[float, float] = (0.0, 0.0),
        source: str = "map",
    ) -> None:
        cells = np.ascontiguousarray(cells, dtype=np.uint8)
        if cells.ndim != 2 or cells.shape[0] < 1 or cells.shape[1] < 1:
            raise ConfigError(f"{source}: the map must be a non-empty 2-D grid")
        if resolution <= 0:
            raise ConfigError(f"{source}: resolution must be positive, got {resolution}")
        self.cells = cells
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.source = source
        self.nx, self.ny = cells.shape
        self.width = self.nx * self.resolution
        self.height = self.ny * self.resolution
        self.solid = np.ascontiguousarray(cells != FREE, dtype=np.uint8)
        """1 where a cell is occupied or unknown (solid in the simulated world)."""

    # -- frames ---------------------------------------------------------------------------
    def to_map_frame(self, xy: FloatArray) -> FloatArray:
        """Scene coordinates [m] -> ROS map-frame coordinates [m]."""
        return np.asarray(xy, dtype=float) + np.asarray(self.origin)

    def to_scene(self, xy: FloatArray) -> FloatArray:
        """ROS map-frame coordinates [m] -> scene coordinates [m]."""
        return np.asarray(xy, dtype=float) - np.asarray(self.origin)

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """Index ``(i, j)`` of the cell holding scene point ``(x, y)``; None outside."""
        i = math.floor(x / self.resolution)
        j = math.floor(y / self.resolution)
        if 0 <= i < self.nx and 0 <= j < self.ny:
            return i, j
        return None

    def state_at(self, x: float, y: float) -> int:
        """:data:`FREE`, :data:`OCCUPIED` or :data:`UNKNOWN` at scene point ``(x, y)``
        (outside the map is unknown)."""
        c = self.cell_of(x, y)
        return UNKNOWN if c is None else int(self.cells[c])

    # -- derived grids (computed once, on first use) ---------------------------------------
    @cached_property
    def distance(self) -> NDArray[np.float64]:
        """``(nx, ny)`` distance [m] from each cell centre to the nearest solid cell centre,
        the outside of the map counting as solid (0 on solid cells)."""
        from scipy import ndimage

        padded = np.zeros((self.nx + 2, self.ny + 2), dtype=bool)
        padded[1:-1, 1:-1] = self.solid == 0
        d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        return np.ascontiguousarray(d * self.resolution, dtype=np.float64)

    @cached_property
    def skip(self) -> NDArray[np.float64]:
        """``(nx, ny)`` distance [m] that a ray at any point of a cell may travel without
        meeting a solid cell: :attr:`distance` minus the two half-diagonals that separate a
        point from its cell centre and a solid square's centre from its boundary."""
        return np.ascontiguousarray(
            np.maximum(self.distance - math.sqrt(2.0) * self.resolution, 0.0)
        )

    @cached_property
    def runs(self) -> NDArray[np.uint8]:
        """``(nx, ny)`` uint8 for the grid laser: 0 on solid cells, else ``k + 1`` with ``k``
        the whole cells of :attr:`skip` (at most 254)."""
        k = np.minimum(np.floor(self.skip / self.resolution), 254.0).astype(np.uint8) + 1
        k[self.solid != 0] = 0
        return np.ascontiguousarray(k)

    @cached_property
    def rects(self) -> FloatArray:
        """The solid cells as axis-aligned boxes ``(K, 5)`` (cx, cy, length, width, 0) [m]
        (module docstring)."""
        from navkit._kernels import grid_rectangles

        r = grid_rectangles(self.solid)  # (K, 4) cell index ranges i0, i1, j0, j1 (exclusive)
        h = self.resolution
        out = np.zeros((len(r), 5))
        out[:, 0] = 0.5 * (r[:, 0] + r[:, 1]) * h
        out[:, 1] = 0.5 * (r[:, 2] + r[:, 3]) * h
        out[:, 2] = (r[:, 1] - r[:, 0]) * h
        out[:, 3] = (r[:, 3] - r[:, 2]) * h
        return out

    @cached_property
    def rect_radius(self) -> FloatArray:
        """Bounding radius [m] of each of :attr:`rects`."""
        r = self.rects
        return 0.5 * np.hypot(r[:, 2], r[:, 3])

    @cached_property
    def rect_index(self) -> RectIndex:
        """The block index of :attr:`rects` the laser and clearance kernels use."""
        return RectIndex(self.rects, self.width, self.height)

    def rects_near(self, x: float, y: float, reach: float) -> FloatArray:
        """Those of :attr:`rects` that come within ``reach`` [m] of ``(x, y)``."""
        r = self.rects
        if len(r) == 0:
            return r
        dx = np.maximum(np.abs(r[:, 0] - x) - 0.5 * r[:, 2], 0.0)
        dy = np.maximum(np.abs(r[:, 1] - y) - 0.5 * r[:, 3], 0.0)
        return r[dx * dx + dy * dy < reach * reach]

    def box_clearance(self, box: FloatArray, cap: float = 2.0) -> float:
        """Distance [m] from an oriented box (5,) to the nearest solid cell (0 when touching);
        exact below ``cap`` [m], at least ``cap`` beyond it."""
        from navkit._kernels import map_box_clearance

        ix = self.rect_index
        return float(
            map_box_clearance(
                np.asarray(box, dtype=float),
                self.rects,
                ix.block,
                ix.nbx,
                ix.nby,
                ix.starts,
                ix.items,
                ix.stamp,
                ix.buffer,
                self.solid,
                self.distance,
                self.resolution,
                cap,
            )
        )

    def scan_into(
        self,
        out: FloatArray,
        x: float,
        y: float,
        theta: float,
        cos_a: FloatArray,
        sin_a: FloatArray,
        max_range: float,
    ) -> None:
        """Lower laser ranges ``out`` [m] (beams at angles with cosines ``cos_a`` and sines
        ``sin_a``, robot frame) from the sensor pose ``(x, y, theta)`` to the map's cells."""
        from navkit._kernels import map_laser_scan

        rects, block, nbx, nby, starts, items, stamp, buffer, runs, res = self._scan_args
        map_laser_scan(
            out,
            x,
            y,
            theta,
            cos_a,
            sin_a,
            rects,
            block,
            nbx,
            nby,
            starts,
            items,
            stamp,
            buffer,
            runs,
            res,
            max_range,
        )

    @cached_property
    def _scan_args(self) -> tuple[Any, ...]:
        ix = self.rect_index
        return (
            self.rects,
            ix.block,
            ix.nbx,
            ix.nby,
            ix.starts,
            ix.items,
            ix.stamp,
            ix.buffer,
            self.runs,
            self.resolution,
        )

    def fingerprint(self) -> bytes:
        """Bytes that identify the grid (cells, resolution, origin), for caches and hashes."""
        head = np.array([self.resolution, *self.origin, self.nx, self.ny], dtype=float)
        return head.tobytes() + self.cells.tobytes()


class RectIndex:
    """A block index of a map's boxes (CSR lists of the boxes overlapping each block of side
    ``block`` [m]) and the scratch arrays of the kernels that gather from it. Why: the laser
    and the clearance then test only the handful of boxes near the robot, exactly, with the
    same slab and box-distance code as the scene's own boxes; a step on a map costs what a
    step among as many discs and boxes costs."""

    MAX_GATHERED = 48
    """More boxes than this within range and the kernels march the grid instead."""

    def __init__(self, rects: FloatArray, width: float, height: float, block: float = 2.0):
        self.block = float(block)
        self.nbx = max(math.ceil(width / block), 1)
        self.nby = max(math.ceil(height / block), 1)
        lists: list[list[int]] = [[] for _ in range(self.nbx * self.nby)]
        for k, (cx, cy, ln, wd, _) in enumerate(np.asarray(rects).reshape(-1, 5)):
            bx0 = max(math.floor((cx - 0.5 * ln) / block), 0)
            bx1 = min(math.floor((cx + 0.5 * ln) / block), self.nbx - 1)
            by0 = max(math.floor((cy - 0.5 * wd) / block), 0)
            by1 = min(math.floor((cy + 0.5 * wd) / block), self.nby - 1)
            for bx in range(bx0, bx1 + 1):
                for by in range(by0, by1 + 1):
                    lists[bx * self.nby + by].append(k)
        sizes = np.array([len(v) for v in lists], dtype=np.int64)
        self.starts = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
        self.items = np.array([k for v in lists for k in v], dtype=np.int64)
        self.stamp = np.zeros(len(rects) + 1, dtype=np.int64)
        self.buffer = np.zeros(self.MAX_GATHERED, dtype=np.int64)


def _read_image(path: Path, where: str) -> tuple[NDArray[np.float64], NDArray[np.bool_] | None]:
    """Grey values in [0, 255] ``(rows, cols)`` and, if the image has alpha, the mask of fully
    transparent pixels."""
    from PIL import Image, UnidentifiedImageError

    if not path.exists():
        raise ConfigError(f"{where}: image {str(path)!r} does not exist")
    if path.is_dir():
        raise ConfigError(f"{where}: image {str(path)!r} is a directory, not an image")
    try:
        with Image.open(path) as im:
            im.load()
            if im.width * im.height > MAX_MAP_CELLS:
                raise ConfigError(
                    f"{where}: image {str(path)!r} has {im.width} x {im.height} pixels, more "
                    f"than the {MAX_MAP_CELLS:,} supported"
                )
            transparent = None
            if im.mode in ("RGBA", "LA", "PA") or (im.mode == "P" and "transparency" in im.info):
                rgba = np.asarray(im.convert("RGBA"), dtype=np.float64)
                transparent = rgba[:, :, 3] == 0
                grey = rgba[:, :, :3].mean(axis=2)
            elif im.mode in ("L", "1", "P"):
                grey = np.asarray(im.convert("L"), dtype=np.float64)
            elif im.mode in ("I", "I;16", "I;16B", "F"):
                raise ConfigError(
                    f"{where}: image {str(path)!r} has {im.mode} pixels; save it as 8-bit "
                    "grey or colour"
                )
            else:
                grey = np.asarray(im.convert("RGB"), dtype=np.float64).mean(axis=2)
    except ConfigError:
        raise
    except UnidentifiedImageError:
        raise ConfigError(f"{where}: image {str(path)!r} is not a readable image") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise ConfigError(f"{where}: image {str(path)!r} cannot be read ({exc})") from None
    return grey, transparent


def classify(
    grey: NDArray[np.float64],
    transparent: NDArray[np.bool_] | None,
    spec: MapFile,
) -> NDArray[np.uint8]:
    """Cell states ``(rows, cols)`` of an image, in image layout (row 0 at the top)."""
    p = grey / 255.0 if spec.negate else (255.0 - grey) / 255.0
    out = np.full(grey.shape, UNKNOWN, dtype=np.uint8)
    out[p > spec.occupied_thresh] = OCCUPIED
    out[p < spec.free_thresh] = FREE
    if transparent is not None:
        out[transparent] = UNKNOWN
    return out


def load_map(path: str | Path) -> OccupancyMap:
    """Load a ``map_server`` YAML file and its image; every problem is one
    :class:`~navkit.config.ConfigError` naming the file and the key."""
    from navkit.io import load_yaml_mapping

    p = Path(path)
    where = f"map {str(p)!r}"
    data: dict[str, Any] = load_yaml_mapping(p, "map file")
    if "mode" in data and data["mode"] == "raw":
        raise ConfigError(f"{where}: mode raw is not supported (use trinary or scale)")
    spec = from_mapping(MapFile, data, where)
    img_path = Path(spec.image)
    if not img_path.is_absolute():
        img_path = p.parent / img_path
    grey, transparent = _read_image(img_path, where)
    states = classify(grey, transparent, spec)
    # Image rows run from the top (max y) down; cells[i, j] has i along x and j along y.
    cells = np.ascontiguousarray(states[::-1].T)
    return OccupancyMap(cells, spec.resolution, (spec.origin[0], spec.origin[1]), source=str(p))


def save_map(grid: OccupancyMap, yaml_path: str | Path, image_name: str | None = None) -> Path:
    """Write ``grid`` as a ``map_server`` YAML file and a PGM image next to it (free 254,
    occupied 0, unknown 205, as ROS ``map_saver`` writes them); returns the YAML path."""
    import yaml
    from PIL import Image

    yp = Path(yaml_path)
    name = image_name or yp.with_suffix(".pgm").name
    img = np.full(grid.cells.shape, 205, dtype=np.uint8)
    img[grid.cells == FREE] = 254
    img[grid.cells == OCCUPIED] = 0
    Image.fromarray(np.ascontiguousarray(img.T[::-1])).save(yp.parent / name)
    meta = {
        "image": name,
        "resolution": grid.resolution,
        "origin": [grid.origin[0], grid.origin[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "mode": "trinary",
    }
    yp.write_text(yaml.safe_dump(meta, sort_keys=False))
    return yp


_CACHE: dict[str, tuple[tuple[object, ...], OccupancyMap]] = {}


def _file_key(yaml_path: Path) -> tuple[object, ...]:
    """What :func:`cached_map` compares: the YAML's bytes and the image's size and mtime."""
    img = Path(_image_of(yaml_path))
    st = img.stat()
    return (yaml_path.read_bytes(), str(img), st.st_size, st.st_mtime_ns)


def cached_map(path: str | Path) -> OccupancyMap:
    """:func:`load_map`, reusing the loaded map while the YAML and image files are unchanged
    (every episode of a map scene builds its world from the same map)."""
    p = Path(path)
    try:
        key = _file_key(p)
    except (OSError, ConfigError):
        return load_map(p)  # reports the problem
    hit = _CACHE.get(str(p.resolve()))
    if hit is not None and hit[0] == key:
        return hit[1]
    m = load_map(p)
    if len(_CACHE) > 16:
        _CACHE.clear()
    _CACHE[str(p.resolve())] = (key, m)
    return m


def _image_of(yaml_path: Path) -> str:
    from navkit.io import load_yaml_mapping

    data = load_yaml_mapping(yaml_path, "map file")
    img = Path(str(data.get("image", "")))
    return str(img if img.is_absolute() else yaml_path.parent / img)


def map_files(yaml_path: str | Path) -> list[Path]:
    """The files a map is made of (the YAML and its image), for scene identity hashes."""
    p = Path(yaml_path)
    out = [p]
    try:
        out.append(Path(_image_of(p)))
    except (OSError, ConfigError):
        pass
    return out
