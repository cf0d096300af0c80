"""The compiled kernels agree with the numpy reference implementations."""

import math

import numpy as np
import pytest

from navkit import _kernels as k
from navkit.geometry import box_clearance as np_box_clearance
from navkit.geometry import rect_corners
from navkit.sensing import ray_arena_ranges, ray_box_ranges, ray_circle_ranges


def random_scene(rng, m=12, n=6):
    circles = np.column_stack((rng.uniform(0, 10, (m, 2)), rng.uniform(0.1, 0.5, m)))
    rects = np.column_stack(
        (
            rng.uniform(0, 10, (n, 2)),
            rng.uniform(0.2, 1.0, (n, 2)),
            rng.uniform(-math.pi, math.pi, n),
        )
    )
    return circles, rects


@pytest.mark.parametrize("fov", [math.pi, 2 * math.pi - 0.01])
def test_laser_kernel_matches_reference(fov):
    rng = np.random.default_rng(1)
    angles = np.linspace(-fov / 2, fov / 2, 240)
    for _ in range(30):
        circles, rects = random_scene(rng)
        ox, oy, th = *rng.uniform(0.5, 9.5, 2), rng.uniform(-math.pi, math.pi)
        got = k.laser_scan(ox, oy, th, angles, circles, rects, 10.0, 10.0, True, 4.0)
        dirs = np.column_stack((np.cos(angles + th), np.sin(angles + th)))
        ref = np.minimum.reduce(
            [
                ray_circle_ranges(ox, oy, dirs, circles, 4.0),
                ray_box_ranges(ox, oy, dirs, rects, 4.0),
                ray_arena_ranges(ox, oy, dirs, 10.0, 10.0, 4.0),
            ]
        )
        assert np.allclose(got, ref, atol=1e-9)


def test_clearance_kernel_matches_reference():
    rng = np.random.default_rng(2)
    for _ in range(200):
        circles, rects = random_scene(rng, 6, 4)
        box = np.array([*rng.uniform(1, 9, 2), 0.3, 0.2, rng.uniform(-math.pi, math.pi)])
        got = k.box_clearance(box, circles, rects, 10.0, 10.0, True)
        d_c, d_r = np_box_clearance(box, circles, rects)
        c = rect_corners(box[None])[0]
        d_w = max(min(c[:, 0].min(), c[:, 1].min(), 10 - c[:, 0].max(), 10 - c[:, 1].max()), 0)
        assert got == pytest.approx(min(d_c, d_r, d_w), abs=1e-9)
