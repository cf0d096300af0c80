"""Planar geometry shared by the world, the sensors and the planners.

Conventions (used everywhere in navkit):

* A pose is ``(x, y, theta)``: position [m] and heading [rad], counter-clockwise from +x.
* A circle is a row ``(cx, cy, r)`` [m]; a set of circles is an ``(M, 3)`` array.
* A rectangle (oriented box) is a row ``(cx, cy, length, width, yaw)``: centre [m], extent
  along its own x axis (length) and y axis (width) [m], orientation [rad]. A set of
  rectangles is a ``(K, 5)`` array.
* A segment is a row ``(x0, y0, x1, y1)`` [m]; a set is an ``(S, 4)`` array.

All functions are vectorised over their leading dimension. They are written in numpy rather
than taken from shapely because they sit in the simulator's inner loop, where shapely's
per-geometry object overhead (microseconds per call) is larger than the whole query here.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

EMPTY_CIRCLES: FloatArray = np.zeros((0, 3))
EMPTY_RECTS: FloatArray = np.zeros((0, 5))
EMPTY_SEGMENTS: FloatArray = np.zeros((0, 4))


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return float((a + np.pi) % (2.0 * np.pi) - np.pi)


def wrap_angles(a: FloatArray) -> FloatArray:
    """Wrap angles [rad] elementwise to [-pi, pi)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def rot(theta: float) -> FloatArray:
    """2x2 rotation matrix for angle ``theta`` [rad]."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def to_frame(points: FloatArray, pose: FloatArray | tuple[float, float, float]) -> FloatArray:
    """Express world points ``(N, 2)`` [m] in the frame of ``pose`` (x, y, theta)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = np.cos(th), np.sin(th)
    dx = points[..., 0] - x
    dy = points[..., 1] - y
    return np.stack((c * dx + s * dy, -s * dx + c * dy), axis=-1)


def from_frame(points: FloatArray, pose: FloatArray | tuple[float, float, float]) -> FloatArray:
    """Map points ``(N, 2)`` [m] given in the frame of ``pose`` to the world frame."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = np.cos(th), np.sin(th)
    px = points[..., 0]
    py = points[..., 1]
    return np.stack((c * px - s * py + x, s * px + c * py + y), axis=-1)


def rect_corners(rects: FloatArray) -> FloatArray:
    """Corners ``(K, 4, 2)`` [m] of rectangles ``(K, 5)``, counter-clockwise."""
    rects = np.atleast_2d(rects)
    hl = 0.5 * rects[:, 2:3]
    hw = 0.5 * rects[:, 3:4]
    lx = np.concatenate((hl, -hl, -hl, hl), axis=1)  # (K, 4)
    ly = np.concatenate((hw, hw, -hw, -hw), axis=1)
    c = np.cos(rects[:, 4:5])
    s = np.sin(rects[:, 4:5])
    x = rects[:, 0:1] + c * lx - s * ly
    y = rects[:, 1:2] + s * lx + c * ly
    return np.stack((x, y), axis=-1)


def rect_segments(rects: FloatArray) -> FloatArray:
    """The 4 edges of each rectangle as segments ``(4K, 4)`` [m]."""
    if len(rects) == 0:
        return EMPTY_SEGMENTS
    c = rect_corners(rects)
    nxt = np.roll(c, -1, axis=1)
    return np.concatenate((c, nxt), axis=-1).reshape(-1, 4)


def point_rect_distance(points: FloatArray, rects: FloatArray) -> FloatArray:
    """Signed-free distance [m] from points ``(N, 2)`` to rectangles ``(K, 5)``: ``(N, K)``.

    Zero for points inside a rectangle (the distance to a solid box).
    """
    points = np.atleast_2d(points)
    if len(rects) == 0:
        return np.full((len(points), 0), np.inf)
    dx = points[:, None, 0] - rects[None, :, 0]
    dy = points[:, None, 1] - rects[None, :, 1]
    c = np.cos(rects[None, :, 4])
    s = np.sin(rects[None, :, 4])
    lx = np.abs(c * dx + s * dy) - 0.5 * rects[None, :, 2]
    ly = np.abs(-s * dx + c * dy) - 0.5 * rects[None, :, 3]
    return np.hypot(np.maximum(lx, 0.0), np.maximum(ly, 0.0))


def point_circle_distance(points: FloatArray, circles: FloatArray) -> FloatArray:
    """Distance [m] from points ``(N, 2)`` to solid discs ``(M, 3)``: ``(N, M)``, 0 inside."""
    points = np.atleast_2d(points)
    d = np.hypot(points[:, None, 0] - circles[None, :, 0], points[:, None, 1] - circles[None, :, 1])
    return np.maximum(d - circles[None, :, 2], 0.0)


def _sat_overlap(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    """Separating-axis test between one box ``a`` (5,) and boxes ``b`` (K, 5): overlap mask."""
    ca = rect_corners(a[None])[0]  # (4, 2)
    cb = rect_corners(b)  # (K, 4, 2)
    axes_a = np.array([[np.cos(a[4]), np.sin(a[4])], [-np.sin(a[4]), np.cos(a[4])]])  # (2, 2)
    axes_b = np.stack(
        (
            np.stack((np.cos(b[:, 4]), np.sin(b[:, 4])), axis=-1),
            np.stack((-np.sin(b[:, 4]), np.cos(b[:, 4])), axis=-1),
        ),
        axis=1,
    )  # (K, 2, 2)
    axes = np.concatenate((np.broadcast_to(axes_a, (len(b), 2, 2)), axes_b), axis=1)  # (K,4,2)
    pa = np.einsum("kad,cd->kac", axes, ca)  # (K, 4 axes, 4 corners)
    pb = np.einsum("kad,kcd->kac", axes, cb)
    separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
    return ~separated.any(axis=1)


def box_clearance(box: FloatArray, circles: FloatArray, rects: FloatArray) -> tuple[float, float]:
    """Clearance [m] of one oriented box (5,) to discs and boxes: (to circles, to rects).

    0 where they overlap; ``inf`` where the set is empty. For disjoint convex polygons the
    minimum distance is attained between a vertex of one and an edge of the other, so the
    box-box distance is the minimum of the corner-to-box distances both ways.
    """
    d_c = np.inf
    if len(circles):
        # Distance from disc centres to the box, minus radii.
        d = point_rect_distance(circles[:, :2], box[None])[:, 0] - circles[:, 2]
        d_c = max(float(d.min()), 0.0)
    d_r = np.inf
    if len(rects):
        overlap = _sat_overlap(box, rects)
        if overlap.any():
            d_r = 0.0
        else:
            ca = rect_corners(box[None])[0]
            cb = rect_corners(rects).reshape(-1, 2)
            d1 = point_rect_distance(ca, rects).min()
            d2 = point_rect_distance(cb, box[None]).min()
            d_r = float(min(d1, d2))
    return d_c, d_r


def box_collides(box: FloatArray, circles: FloatArray, rects: FloatArray) -> bool:
    """True if the oriented box (5,) overlaps any disc ``(M, 3)`` or box ``(K, 5)``."""
    if len(circles):
        d = point_rect_distance(circles[:, :2], box[None])[:, 0]
        if bool((d < circles[:, 2]).any()):
            return True
    return bool(len(rects) and _sat_overlap(box, rects).any())


def points_in_free_space(
    points: FloatArray, circles: FloatArray, rects: FloatArray, margin: float = 0.0
) -> NDArray[np.bool_]:
    """Mask ``(N,)`` of points whose distance to every obstacle exceeds ``margin`` [m]."""
    points = np.atleast_2d(points)
    ok = np.ones(len(points), dtype=bool)
    if len(circles):
        ok &= (point_circle_distance(points, circles) > margin).all(axis=1)
    if len(rects):
        ok &= (point_rect_distance(points, rects) > margin).all(axis=1)
    return ok


def mark_near_obstacles(
    mask: NDArray[np.bool_], cell: float, circles: FloatArray, rects: FloatArray, margin: float
) -> None:
    """Set, in place, the cells of the grid ``mask`` ``(nx, ny)`` (cells of side ``cell`` [m],
    cell ``(i, j)`` centred at ``((i + 0.5) cell, (j + 0.5) cell)``) whose centre lies within
    ``margin`` [m] of a disc ``(M, 3)`` or an oriented box ``(K, 5)``.

    Only a window around each obstacle is tested (cells farther than its reach in the max norm
    are clear of it for certain), with the same elementwise formulas as a full-grid test, so
    the result is identical and 20-40x cheaper. Used for the scene generator's corridor check
    and the global planner's solid grid.
    """
    nx, ny = mask.shape
    xs = (np.arange(nx) + 0.5) * cell
    ys = (np.arange(ny) + 0.5) * cell

    def window(cx: float, cy: float, reach: float) -> tuple[slice, slice]:
        i0 = max(int((cx - reach) / cell) - 1, 0)
        i1 = min(int((cx + reach) / cell) + 2, nx)
        j0 = max(int((cy - reach) / cell) - 1, 0)
        j1 = min(int((cy + reach) / cell) + 2, ny)
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))

    for cx, cy, r in np.asarray(circles, dtype=float).reshape(-1, 3):
        si, sj = window(cx, cy, r + margin)
        gx, gy = np.meshgrid(xs[si], ys[sj], indexing="ij")
        mask[si, sj] |= np.hypot(gx - cx, gy - cy) <= r + margin
    for rect in np.asarray(rects, dtype=float).reshape(-1, 5):
        si, sj = window(rect[0], rect[1], 0.5 * math.hypot(rect[2], rect[3]) + margin)
        gx, gy = np.meshgrid(xs[si], ys[sj], indexing="ij")
        pts = np.column_stack((gx.ravel(), gy.ravel()))
        mask[si, sj] |= (point_rect_distance(pts, rect[None]) <= margin).reshape(gx.shape)
