"""Compiled inner-loop kernels (numba): the laser and the footprint clearance.

Why compiled code: one control step needs a 180-beam scan against ~10 nearby obstacles and a
footprint clearance query. Vectorised numpy does each in 20-40 array operations whose fixed
cost (about 1-2 us each) dominates at these sizes, which put a step at 150-250 us; the same
loops compiled with numba run in a few microseconds. The numpy implementations in
:mod:`navkit.sensing` and :mod:`navkit.geometry` remain the reference, and the tests check
these kernels against them. ``cache=True`` stores the compiled code next to this file, so
only the first process after an install pays the compile time (a few seconds).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navkit.geometry import FloatArray


@njit(cache=True, inline="always")
def _walls_hit(
    out: FloatArray,
    ux: FloatArray,
    uy: FloatArray,
    ox: float,
    oy: float,
    width: float,
    height: float,
) -> None:  # pragma: no cover - compiled
    """Shorten each beam ``out[b]`` [m] (from ``(ox, oy)`` along ``(ux[b], uy[b])``) to its hit
    on the walls of the box ``[0, width] x [0, height]`` [m] it starts in."""
    for b in range(out.shape[0]):
        t = math.inf
        if ux[b] > 0.0:
            t = (width - ox) / ux[b]
        elif ux[b] < 0.0:
            t = -ox / ux[b]
        if uy[b] > 0.0:
            t = min(t, (height - oy) / uy[b])
        elif uy[b] < 0.0:
            t = min(t, -oy / uy[b])
        t = max(t, 0.0)
        if t < out[b]:
            out[b] = t


@njit(cache=True, inline="always")
def _slab_hit(
    out: FloatArray,
    b: int,
    vx: float,
    vy: float,
    px: float,
    py: float,
    hx: float,
    hy: float,
) -> None:  # pragma: no cover - compiled
    """Lower ``out[b]`` to the range [m] at which the ray from ``(px, py)`` along ``(vx, vy)``
    (the box's frame, unit direction) enters the box ``|x| <= hx, |y| <= hy`` (slab method;
    no hit leaves it). Inlined into both beam loops: a call to a separate compiled function
    per beam costs about 100 ns."""
    t0 = -math.inf
    t1 = math.inf
    if vx != 0.0:
        a1 = (-hx - px) / vx
        a2 = (hx - px) / vx
        t0 = max(t0, min(a1, a2))
        t1 = min(t1, max(a1, a2))
    elif abs(px) > hx:
        return
    if vy != 0.0:
        a1 = (-hy - py) / vy
        a2 = (hy - py) / vy
        t0 = max(t0, min(a1, a2))
        t1 = min(t1, max(a1, a2))
    elif abs(py) > hy:
        return
    if t1 >= t0 and t1 >= 0.0:
        t = max(t0, 0.0)
        if t < out[b]:
            out[b] = t


@njit(cache=True)
def _scan_rect(
    out: FloatArray,
    ux: FloatArray,
    uy: FloatArray,
    ox: float,
    oy: float,
    rects: FloatArray,
    k: int,
    max_range: float,
) -> bool:  # pragma: no cover - compiled
    """Lower ``out`` (ranges [m] of beams of world directions ``(ux, uy)`` from ``(ox, oy)``)
    to the hits on box ``rects[k]`` (slab method in the box's frame). True if the origin is
    inside the box (the caller zeroes the scan)."""
    nb = out.shape[0]
    c = math.cos(rects[k, 4])
    s = math.sin(rects[k, 4])
    hx = 0.5 * rects[k, 2]
    hy = 0.5 * rects[k, 3]
    dx = ox - rects[k, 0]
    dy = oy - rects[k, 1]
    if math.sqrt(dx * dx + dy * dy) - math.sqrt(hx * hx + hy * hy) >= max_range:
        return False
    px = c * dx + s * dy
    py = -s * dx + c * dy
    if abs(px) <= hx and abs(py) <= hy:
        return True
    for b in range(nb):
        vx = c * ux[b] + s * uy[b]
        vy = -s * ux[b] + c * uy[b]
        _slab_hit(out, b, vx, vy, px, py, hx, hy)
    return False


@njit(cache=True, fastmath=False)
def laser_scan(
    ox: float,
    oy: float,
    theta: float,
    angles: FloatArray,
    circles: FloatArray,
    rects: FloatArray,
    width: float,
    height: float,
    walls: bool,
    max_range: float,
) -> FloatArray:  # pragma: no cover - compiled
    """Ranges [m] of beams at ``angles`` (robot frame) from the sensor pose, against discs
    ``(M, 3)``, oriented boxes ``(K, 5)`` and, if ``walls``, the arena's inside walls:
    :func:`laser_scan_discs` without extra discs (the same operations in the same order)."""
    return laser_scan_discs(
        ox,
        oy,
        theta,
        angles,
        circles,
        np.empty((0, 2)),
        np.empty(0),
        rects,
        width,
        height,
        walls,
        max_range,
    )


@njit(cache=True, fastmath=False)
def laser_scan_discs(
    ox: float,
    oy: float,
    theta: float,
    angles: FloatArray,
    circles: FloatArray,
    disc_pos: FloatArray,
    disc_rad: FloatArray,
    rects: FloatArray,
    width: float,
    height: float,
    walls: bool,
    max_range: float,
) -> FloatArray:  # pragma: no cover - compiled
    """Ranges [m] of beams at ``angles`` (robot frame) from the sensor pose, against discs
    ``circles (M, 3)`` and more discs, centres ``disc_pos (N, 2)`` and radii ``disc_rad (N,)``
    [m] (the moving agents, without building one array of both), oriented boxes ``(K, 5)`` and,
    if ``walls``, the arena's inside walls."""
    nb = angles.shape[0]
    out = np.full(nb, max_range)
    ct = math.cos(theta)
    st = math.sin(theta)
    ux = np.empty(nb)
    uy = np.empty(nb)
    for b in range(nb):
        ca = math.cos(angles[b])
        sa = math.sin(angles[b])
        ux[b] = ct * ca - st * sa
        uy[b] = st * ca + ct * sa
    half_fov = max(abs(angles[0]), abs(angles[nb - 1]))
    nc = circles.shape[0]
    for m in range(nc + disc_pos.shape[0]):
        if m < nc:
            cx = circles[m, 0] - ox
            cy = circles[m, 1] - oy
            r = circles[m, 2]
        else:
            cx = disc_pos[m - nc, 0] - ox
            cy = disc_pos[m - nc, 1] - oy
            r = disc_rad[m - nc]
        d2 = cx * cx + cy * cy
        if d2 < r * r:
            out[:] = 0.0
            return out
        d = math.sqrt(d2)
        if d - r >= max_range:
            continue
        if half_fov <= 0.5 * math.pi and ct * cx + st * cy + r <= 0.0:
            continue  # entirely behind the sensor
        c2 = d2 - r * r
        for b in range(nb):
            proj = ux[b] * cx + uy[b] * cy
            if proj <= 0.0:
                continue
            disc = proj * proj - c2
            if disc < 0.0:
                continue
            t = proj - math.sqrt(disc)
            if t < out[b]:
                out[b] = t
    for k in range(rects.shape[0]):
        if _scan_rect(out, ux, uy, ox, oy, rects, k, max_range):
            out[:] = 0.0
            return out
    if walls:
        _walls_hit(out, ux, uy, ox, oy, width, height)
    return out


@njit(cache=True)
def _point_box_distance(
    x: float, y: float, cx: float, cy: float, c: float, s: float, hx: float, hy: float
) -> float:  # pragma: no cover - compiled
    dx = x - cx
    dy = y - cy
    lx = abs(c * dx + s * dy) - hx
    ly = abs(-s * dx + c * dy) - hy
    lx = max(lx, 0.0)
    ly = max(ly, 0.0)
    return math.sqrt(lx * lx + ly * ly)


@njit(cache=True)
def _corners(
    cx: float, cy: float, c: float, s: float, hx: float, hy: float
) -> FloatArray:  # pragma: no cover - compiled
    out = np.empty((4, 2))
    sx = (1.0, -1.0, -1.0, 1.0)
    sy = (1.0, 1.0, -1.0, -1.0)
    for i in range(4):
        lx = sx[i] * hx
        ly = sy[i] * hy
        out[i, 0] = cx + c * lx - s * ly
        out[i, 1] = cy + s * lx + c * ly
    return out


@njit(cache=True)
def _box_box_distance(a: FloatArray, b: FloatArray) -> float:  # pragma: no cover - compiled
    ca, sa = math.cos(a[4]), math.sin(a[4])
    cb, sb = math.cos(b[4]), math.sin(b[4])
    ha, wa = 0.5 * a[2], 0.5 * a[3]
    hb, wb = 0.5 * b[2], 0.5 * b[3]
    pa = _corners(a[0], a[1], ca, sa, ha, wa)
    pb = _corners(b[0], b[1], cb, sb, hb, wb)
    # Separating-axis test on the 4 face normals.
    axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb))
    separated = False
    for ax, ay in axes:
        amin = math.inf
        amax = -math.inf
        bmin = math.inf
        bmax = -math.inf
        for i in range(4):
            p = pa[i, 0] * ax + pa[i, 1] * ay
            q = pb[i, 0] * ax + pb[i, 1] * ay
            amin = min(amin, p)
            amax = max(amax, p)
            bmin = min(bmin, q)
            bmax = max(bmax, q)
        if amax < bmin or bmax < amin:
            separated = True
            break
    if not separated:
        return 0.0
    d = math.inf
    for i in range(4):
        d = min(d, _point_box_distance(pa[i, 0], pa[i, 1], b[0], b[1], cb, sb, hb, wb))
        d = min(d, _point_box_distance(pb[i, 0], pb[i, 1], a[0], a[1], ca, sa, ha, wa))
    return d


@njit(cache=True)
def box_clearance(
    box: FloatArray,
    circles: FloatArray,
    rects: FloatArray,
    width: float,
    height: float,
    walls: bool,
) -> float:  # pragma: no cover - compiled
    """Distance [m] from the oriented box (5,) to the nearest disc, box or (if ``walls``)
    arena wall; 0 when touching or overlapping."""
    c = math.cos(box[4])
    s = math.sin(box[4])
    hx = 0.5 * box[2]
    hy = 0.5 * box[3]
    d = math.inf
    for m in range(circles.shape[0]):
        q = _point_box_distance(circles[m, 0], circles[m, 1], box[0], box[1], c, s, hx, hy)
        d = min(d, max(q - circles[m, 2], 0.0))
    rb = math.sqrt(hx * hx + hy * hy)
    for k in range(rects.shape[0]):
        # Bounding-circle lower bound first: skip the exact test when it cannot win.
        dx = rects[k, 0] - box[0]
        dy = rects[k, 1] - box[1]
        rk = 0.5 * math.sqrt(rects[k, 2] ** 2 + rects[k, 3] ** 2)
        if math.sqrt(dx * dx + dy * dy) - rb - rk >= d:
            continue
        d = min(d, _box_box_distance(box, rects[k]))
    if walls:
        p = _corners(box[0], box[1], c, s, hx, hy)
        for i in range(4):
            d = min(d, max(min(p[i, 0], p[i, 1], width - p[i, 0], height - p[i, 1]), 0.0))
    return d


@njit(cache=True)
def disc_clearances(
    box: FloatArray, positions: FloatArray, radii: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    """Distance [m] from the oriented box (5,) to each disc; 0 when overlapping."""
    c = math.cos(box[4])
    s = math.sin(box[4])
    out = np.empty(positions.shape[0])
    for m in range(positions.shape[0]):
        q = _point_box_distance(
            positions[m, 0], positions[m, 1], box[0], box[1], c, s, 0.5 * box[2], 0.5 * box[3]
        )
        out[m] = max(q - radii[m], 0.0)
    return out


@njit(cache=True)
def nearest_disc_clearance(
    box: FloatArray, positions: FloatArray, radii: FloatArray
) -> tuple[float, int]:  # pragma: no cover - compiled
    """The smallest of :func:`disc_clearances` [m] and its index, the first one as
    ``np.argmin`` picks it (a NaN wins); ``(inf, -1)`` without discs."""
    c = math.cos(box[4])
    s = math.sin(box[4])
    best = math.inf
    j = -1
    for m in range(positions.shape[0]):
        q = _point_box_distance(
            positions[m, 0], positions[m, 1], box[0], box[1], c, s, 0.5 * box[2], 0.5 * box[3]
        )
        v = max(q - radii[m], 0.0)
        if v != v:
            return v, m
        if j < 0 or v < best:
            best = v
            j = m
    return best, j


@njit(cache=True)
def boxes_clearance(
    boxes: FloatArray,
    circles: FloatArray,
    rects: FloatArray,
    width: float,
    height: float,
    walls: bool,
) -> FloatArray:  # pragma: no cover - compiled
    """:func:`box_clearance` of each oriented box of ``boxes`` (N, 5): (N,) [m]."""
    out = np.empty(boxes.shape[0])
    for i in range(boxes.shape[0]):
        out[i] = box_clearance(boxes[i], circles, rects, width, height, walls)
    return out


# -- occupancy grids (navkit.maps) ---------------------------------------------------------
# A grid ``solid[i, j]`` (uint8, 1 = solid) has square cells of side ``res`` [m]; cell (i, j)
# covers [i res, (i + 1) res] x [j res, (j + 1) res]. Outside the grid counts as solid.


@njit(cache=True)
def grid_laser_scan(
    ox: float,
    oy: float,
    theta: float,
    cos_a: FloatArray,
    sin_a: FloatArray,
    runs: np.ndarray,
    res: float,
    max_range: float,
) -> FloatArray:  # pragma: no cover - compiled
    """Ranges [m] of beams at angles ``a`` (robot frame, given as ``cos_a = cos(a)`` and
    ``sin_a = sin(a)``) from the sensor pose to the first solid cell (its square's boundary,
    exactly), ``max_range`` if none is met.

    ``runs`` (:attr:`navkit.maps.OccupancyMap.runs`, uint8) is 0 on solid cells and ``k + 1``
    on a free cell from any point of which a ray travels ``k`` cells [``k res`` m] without
    meeting a solid cell. A beam jumps that far while ``k >= 2`` and otherwise walks the
    cells it crosses one by one (Amanatides-Woo traversal, incremental: a comparison, an
    addition and one byte load per cell); the jumps make open space cheap, the walk makes the
    hit distance exact."""
    nb = cos_a.shape[0]
    nx = runs.shape[0]
    ny = runs.shape[1]
    out = np.full(nb, max_range)
    inv = 1.0 / res
    i0 = math.floor(ox * inv)
    j0 = math.floor(oy * inv)
    if i0 < 0 or j0 < 0 or i0 >= nx or j0 >= ny or runs[i0, j0] == 0:
        out[:] = 0.0
        return out
    ct = math.cos(theta)
    st = math.sin(theta)
    for b in range(nb):
        ux = ct * cos_a[b] - st * sin_a[b]
        uy = st * cos_a[b] + ct * sin_a[b]
        t = 0.0
        hit = max_range
        while t < max_range:
            px = ox + t * ux
            py = oy + t * uy
            i = math.floor(px * inv)
            j = math.floor(py * inv)
            if i < 0 or j < 0 or i >= nx or j >= ny:
                hit = t
                break
            c = runs[i, j]
            if c == 0:
                hit = t
                break
            if c >= 3:
                t += (c - 1) * res
                continue
            # Walk cell by cell from (px, py).
            if ux > 0.0:
                si = 1
                dtx = res / ux
                tmx = t + ((i + 1) * res - px) / ux
            elif ux < 0.0:
                si = -1
                dtx = -res / ux
                tmx = t + (i * res - px) / ux
            else:
                si = 0
                dtx = math.inf
                tmx = math.inf
            if uy > 0.0:
                sj = 1
                dty = res / uy
                tmy = t + ((j + 1) * res - py) / uy
            elif uy < 0.0:
                sj = -1
                dty = -res / uy
                tmy = t + (j * res - py) / uy
            else:
                sj = 0
                dty = math.inf
                tmy = math.inf
            jump = False
            while True:
                if tmx < tmy:
                    t = tmx
                    tmx += dtx
                    i += si
                else:
                    t = tmy
                    tmy += dty
                    j += sj
                if t >= max_range:
                    break
                if i < 0 or j < 0 or i >= nx or j >= ny:
                    hit = t
                    break
                c = runs[i, j]
                if c == 0:
                    hit = t
                    break
                if c >= 5:
                    jump = True
                    break
            if not jump:
                break
            t += 1e-9
        out[b] = min(max(hit, 0.0), max_range)
    return out


@njit(cache=True)
def _box_square_distance(
    box: FloatArray, cx: float, cy: float, half: float
) -> float:  # pragma: no cover - compiled
    """Distance [m] from the oriented box (5,) to the axis-aligned square of centre (cx, cy)
    and half side ``half``; 0 when they overlap."""
    sq = np.empty(5)
    sq[0] = cx
    sq[1] = cy
    sq[2] = 2.0 * half
    sq[3] = 2.0 * half
    sq[4] = 0.0
    return _box_box_distance(box, sq)


@njit(cache=True)
def grid_box_clearance(
    box: FloatArray, solid: np.ndarray, distance: FloatArray, res: float, cap: float
) -> float:  # pragma: no cover - compiled
    """Distance [m] from the oriented box (5,) to the nearest solid cell square (0 when
    touching or overlapping; outside the grid is solid).

    ``distance`` is each cell centre's distance to the nearest solid cell centre. With ``d0``
    that distance at the box centre's cell and ``rb`` the box's bounding radius, the nearest
    solid square lies within ``d0 + rb + sqrt(2) res`` of the centre, so only cells that
    close are tested (exactly, square against box). Beyond ``cap`` [m] the lower bound
    ``d0 - sqrt(2) res - rb`` is returned instead of the exact value."""
    nx = solid.shape[0]
    ny = solid.shape[1]
    inv = 1.0 / res
    c = math.cos(box[4])
    s = math.sin(box[4])
    hx = 0.5 * box[2]
    hy = 0.5 * box[3]
    # Outside the grid is solid: the box's corners must lie inside it.
    p = _corners(box[0], box[1], c, s, hx, hy)
    edge = math.inf
    for k in range(4):
        edge = min(edge, p[k, 0], p[k, 1], nx * res - p[k, 0], ny * res - p[k, 1])
    edge = max(edge, 0.0)
    i0 = math.floor(box[0] * inv)
    j0 = math.floor(box[1] * inv)
    if i0 < 0 or j0 < 0 or i0 >= nx or j0 >= ny or solid[i0, j0] != 0:
        return 0.0
    rb = math.sqrt(hx * hx + hy * hy)
    d0 = distance[i0, j0]
    lower = d0 - math.sqrt(2.0) * res - rb
    if lower >= cap:
        return min(lower, edge)
    reach = d0 + rb + math.sqrt(2.0) * res
    ri = math.ceil(reach * inv) + 1
    best = edge
    half = 0.5 * res
    for i in range(max(i0 - ri, 0), min(i0 + ri + 1, nx)):
        xc = (i + 0.5) * res
        for j in range(max(j0 - ri, 0), min(j0 + ri + 1, ny)):
            if solid[i, j] == 0:
                continue
            yc = (j + 0.5) * res
            dx = xc - box[0]
            dy = yc - box[1]
            # Lower bound: centre distance minus the two bounding radii.
            if math.sqrt(dx * dx + dy * dy) - rb - 0.7072 * res >= best:
                continue
            d = _box_square_distance(box, xc, yc, half)
            if d < best:
                best = d
                if best <= 0.0:
                    return 0.0
    return best


@njit(cache=True)
def grid_boxes_clearance(
    boxes: FloatArray, solid: np.ndarray, distance: FloatArray, res: float, cap: float
) -> FloatArray:  # pragma: no cover - compiled
    """:func:`grid_box_clearance` of each box of ``boxes`` (N, 5): (N,) [m]."""
    out = np.empty(boxes.shape[0])
    for k in range(boxes.shape[0]):
        out[k] = grid_box_clearance(boxes[k], solid, distance, res, cap)
    return out


@njit(cache=True)
def grid_rectangles(solid: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Decompose the solid cells into disjoint axis-aligned rectangles ``(K, 4)`` of cell
    index ranges ``(i0, i1, j0, j1)`` (end exclusive): for each row ``j`` (fixed y) the maximal
    runs of solid cells along x; a run identical to a run of the row below extends that
    rectangle instead of starting a new one."""
    nx = solid.shape[0]
    ny = solid.shape[1]
    cap = 1024
    out = np.empty((cap, 4), dtype=np.int64)
    n = 0
    # Open rectangles: indexed by run start i0 (at most one run starts at each i per row).
    open_end = np.full(nx, -1, dtype=np.int64)  # i1 of the open rectangle starting at i0
    open_id = np.full(nx, -1, dtype=np.int64)
    new_end = np.full(nx, -1, dtype=np.int64)
    new_id = np.full(nx, -1, dtype=np.int64)
    for j in range(ny):
        new_end[:] = -1
        new_id[:] = -1
        i = 0
        while i < nx:
            if solid[i, j] == 0:
                i += 1
                continue
            a = i
            while i < nx and solid[i, j] != 0:
                i += 1
            if open_end[a] == i:
                k = open_id[a]
                out[k, 3] = j + 1
            else:
                if n == cap:
                    cap *= 2
                    grown = np.empty((cap, 4), dtype=np.int64)
                    grown[:n] = out[:n]
                    out = grown
                k = n
                out[k, 0] = a
                out[k, 1] = i
                out[k, 2] = j
                out[k, 3] = j + 1
                n += 1
            new_end[a] = i
            new_id[a] = k
        open_end[:] = new_end
        open_id[:] = new_id
    return out[:n].copy()


# -- a map's boxes with a block index (navkit.maps.OccupancyMap.rect_index) -----------------
# Blocks of side ``block`` [m] over the map; ``starts`` (nbx * nby + 1) and ``items`` list, per
# block (index bx * nby + by), the boxes whose axis-aligned extent overlaps it (CSR layout).
# ``stamp`` (K + 1,) de-duplicates boxes met in several blocks; stamp[K] is the running id.


@njit(cache=True)
def gather_rects(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    block: float,
    nbx: int,
    nby: int,
    starts: np.ndarray,
    items: np.ndarray,
    stamp: np.ndarray,
    out: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """Write into ``out`` the indices of the boxes listed in the blocks that overlap the
    rectangle [x0, x1] x [y0, y1] [m], each once; return how many (at most ``len(out)``; the
    count goes on past it so the caller can tell the buffer was too small)."""
    k_id = stamp.shape[0] - 1
    stamp[k_id] += 1
    sid = stamp[k_id]
    bx0 = max(math.floor(x0 / block), 0)
    by0 = max(math.floor(y0 / block), 0)
    bx1 = min(math.floor(x1 / block), nbx - 1)
    by1 = min(math.floor(y1 / block), nby - 1)
    n = 0
    cap = out.shape[0]
    for bx in range(bx0, bx1 + 1):
        for by in range(by0, by1 + 1):
            b = bx * nby + by
            for q in range(starts[b], starts[b + 1]):
                r = items[q]
                if stamp[r] != sid:
                    stamp[r] = sid
                    if n < cap:
                        out[n] = r
                    n += 1
    return n


@njit(cache=True)
def _scan_aabb(
    out: FloatArray,
    ux: FloatArray,
    uy: FloatArray,
    ox: float,
    oy: float,
    rects: FloatArray,
    k: int,
    max_range: float,
) -> bool:  # pragma: no cover - compiled
    """:func:`_scan_rect` for an axis-aligned box (yaw 0, as a map's boxes are)."""
    hx = 0.5 * rects[k, 2]
    hy = 0.5 * rects[k, 3]
    px = ox - rects[k, 0]
    py = oy - rects[k, 1]
    # Distance from the origin to the box; beyond the range no beam can hit it.
    qx = max(abs(px) - hx, 0.0)
    qy = max(abs(py) - hy, 0.0)
    if qx * qx + qy * qy >= max_range * max_range:
        return False
    if abs(px) <= hx and abs(py) <= hy:
        return True
    for b in range(out.shape[0]):
        vx = ux[b]
        vy = uy[b]
        _slab_hit(out, b, vx, vy, px, py, hx, hy)
    return False


@njit(cache=True)
def map_laser_scan(
    out: FloatArray,
    ox: float,
    oy: float,
    theta: float,
    cos_a: FloatArray,
    sin_a: FloatArray,
    rects: FloatArray,
    block: float,
    nbx: int,
    nby: int,
    starts: np.ndarray,
    items: np.ndarray,
    stamp: np.ndarray,
    buffer: np.ndarray,
    runs: np.ndarray,
    res: float,
    max_range: float,
) -> None:  # pragma: no cover - compiled
    """Lower the ranges ``out`` [m] of beams at angles ``a`` (``cos_a``, ``sin_a``, robot
    frame) to the hits on a map's solid cells. The map's boxes within ``max_range`` are
    gathered from the block index and intersected exactly (slab method, as the other boxes);
    where more than ``len(buffer)`` of them are in range (a cluttered, scanned map), the grid
    is marched instead (:func:`grid_laser_scan`). Both give the same ranges (to 1e-9 m)."""
    nb = out.shape[0]
    n = gather_rects(
        ox - max_range,
        oy - max_range,
        ox + max_range,
        oy + max_range,
        block,
        nbx,
        nby,
        starts,
        items,
        stamp,
        buffer,
    )
    if n > buffer.shape[0]:
        g = grid_laser_scan(ox, oy, theta, cos_a, sin_a, runs, res, max_range)
        for b in range(nb):
            if g[b] < out[b]:
                out[b] = g[b]
        return
    ct = math.cos(theta)
    st = math.sin(theta)
    ux = np.empty(nb)
    uy = np.empty(nb)
    for b in range(nb):
        ux[b] = ct * cos_a[b] - st * sin_a[b]
        uy[b] = st * cos_a[b] + ct * sin_a[b]
    w = runs.shape[0] * res
    h = runs.shape[1] * res
    if not (0.0 <= ox < w and 0.0 <= oy < h):
        out[:] = 0.0
        return
    for q in range(n):
        if _scan_aabb(out, ux, uy, ox, oy, rects, buffer[q], max_range):
            out[:] = 0.0
            return
    # The map's edge is solid too.
    _walls_hit(out, ux, uy, ox, oy, w, h)


@njit(cache=True)
def map_box_clearance(
    box: FloatArray,
    rects: FloatArray,
    block: float,
    nbx: int,
    nby: int,
    starts: np.ndarray,
    items: np.ndarray,
    stamp: np.ndarray,
    buffer: np.ndarray,
    solid: np.ndarray,
    distance: FloatArray,
    res: float,
    cap: float,
) -> float:  # pragma: no cover - compiled
    """Distance [m] from the oriented box (5,) to a map's solid cells (0 when touching; the
    map's edge counts): exact below ``cap`` [m], at least ``cap`` beyond. The map's boxes
    within ``cap`` of the box are gathered from the block index and measured exactly; with
    more than ``len(buffer)`` of them, :func:`grid_box_clearance` is used instead."""
    hx = 0.5 * box[2]
    hy = 0.5 * box[3]
    rb = math.sqrt(hx * hx + hy * hy)
    reach = cap + rb
    n = gather_rects(
        box[0] - reach,
        box[1] - reach,
        box[0] + reach,
        box[1] + reach,
        block,
        nbx,
        nby,
        starts,
        items,
        stamp,
        buffer,
    )
    if n > buffer.shape[0]:
        return grid_box_clearance(box, solid, distance, res, cap)
    w = solid.shape[0] * res
    h = solid.shape[1] * res
    c = math.cos(box[4])
    s = math.sin(box[4])
    p = _corners(box[0], box[1], c, s, hx, hy)
    d = cap
    for k in range(4):
        d = min(d, max(min(p[k, 0], p[k, 1], w - p[k, 0], h - p[k, 1]), 0.0))
    for q in range(n):
        k = buffer[q]
        dx = rects[k, 0] - box[0]
        dy = rects[k, 1] - box[1]
        rk = 0.5 * math.sqrt(rects[k, 2] ** 2 + rects[k, 3] ** 2)
        if math.sqrt(dx * dx + dy * dy) - rb - rk >= d:
            continue
        d = min(d, _box_box_distance(box, rects[k]))
        if d <= 0.0:
            return 0.0
    return d
