"""Laser and costmap against analytic answers."""

import math

import numpy as np
import pytest

from navkit.robot import RobotConfig
from navkit.scenarios import RobotSpec, Scenario
from navkit.sensing import (
    OBSTACLE,
    ROBOT,
    CostmapRenderer,
    Laser,
    SensorConfig,
    ray_circle_ranges,
    ray_segment_ranges,
    relative_goal,
)
from navkit.sim import Simulation


def test_ray_circle_hits_front_surface():
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    r = ray_circle_ranges(0.0, 0.0, dirs, np.array([[2.0, 0.0, 0.5]]), 4.0)
    assert r == pytest.approx([1.5, 4.0, 4.0])
    # Tangent-ish beam: distance along the ray to the circle at (2, 0.3).
    d = np.array([[1.0, 0.0]])
    r = ray_circle_ranges(0.0, 0.3, d, np.array([[2.0, 0.0, 0.5]]), 4.0)
    assert r[0] == pytest.approx(2.0 - math.sqrt(0.25 - 0.09))


def test_ray_segment():
    dirs = np.array([[1.0, 0.0], [math.cos(0.5), math.sin(0.5)]])
    seg = np.array([[1.0, -1.0, 1.0, 1.0]])
    r = ray_segment_ranges(0.0, 0.0, dirs, seg, 4.0)
    assert r == pytest.approx([1.0, 1.0 / math.cos(0.5)])
    assert ray_segment_ranges(0.0, 0.0, -dirs, seg, 4.0) == pytest.approx([4.0, 4.0])


def test_laser_rotates_with_heading():
    cfg = SensorConfig(n_beams=181)
    laser = Laser(cfg)
    circles = np.array([[0.0, 2.0, 0.5]])
    r = laser.scan(0.0, 0.0, math.pi / 2, circles, np.zeros((0, 4)))
    assert r[90] == pytest.approx(1.5)  # the centre beam looks along +y
    assert r[0] == cfg.max_range and r[-1] == cfg.max_range


def test_costmap_marks_robot_and_returns():
    robot = RobotConfig()
    cfg = SensorConfig()
    cm = CostmapRenderer(cfg, robot)
    ranges = np.full(cfg.n_beams, cfg.max_range)
    centre = cfg.n_beams // 2
    ranges[centre] = 2.0  # one return 2 m ahead
    img = cm.render(ranges)
    assert img.shape == (84, 84) and img.dtype == np.uint8
    row, col = cm.cell_of(
        2.0 * math.cos(cfg.beam_angles[centre]), 2.0 * math.sin(cfg.beam_angles[centre])
    )
    assert img[row, col] == OBSTACLE
    assert (img == OBSTACLE).sum() == 1
    # The footprint: 0.3 m x 0.2 m at 0.05 m cells = 6 x 4 cells.
    assert (img == ROBOT).sum() == 6 * 4
    assert cfg.view_ahead >= 2.5


def test_simulated_scan_sees_wall_and_obstacle():
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), circles=((4.0, 5.0, 0.5),))
    sim = Simulation(sc)
    obs = sim.observe(0, costmap=True)
    sensor_x = 1.0 + sc.robot.center_offset
    mid = len(obs.laser) // 2
    # Beam angles are symmetric; with an even count the two centre beams straddle 0.
    a = obs.laser_angles[mid]
    expected = (4.0 - sensor_x) * math.cos(a) - math.sqrt(
        0.25 - ((4.0 - sensor_x) * math.sin(a)) ** 2
    )
    assert obs.laser[mid] == pytest.approx(expected, abs=1e-9)
    assert obs.costmap is not None and (obs.costmap == OBSTACLE).sum() > 5


def test_relative_goal():
    g = relative_goal(1.0, 1.0, math.pi / 2, np.array([1.0, 3.0, math.pi]))
    assert g == pytest.approx([2.0, 0.0, math.pi / 2])


def test_box_and_arena_rays_match_segment_rays():
    from navkit.geometry import rect_segments
    from navkit.sensing import ray_arena_ranges, ray_box_ranges

    rng = np.random.default_rng(0)
    ang = np.linspace(-math.pi, math.pi, 721)
    dirs = np.column_stack((np.cos(ang), np.sin(ang)))
    for _ in range(20):
        rects = np.column_stack(
            (
                rng.uniform(0, 10, (5, 2)),
                rng.uniform(0.2, 1.0, (5, 2)),
                rng.uniform(-math.pi, math.pi, 5),
            )
        )
        o = rng.uniform(0, 10, 2)
        a = ray_box_ranges(o[0], o[1], dirs, rects, 20.0)
        b = ray_segment_ranges(o[0], o[1], dirs, rect_segments(rects), 20.0)
        inside = (b < 20.0) & (a == 0.0)
        assert np.allclose(a[~inside], b[~inside], atol=1e-9)
    walls = np.array([[0, 0, 10, 0], [10, 0, 10, 6], [10, 6, 0, 6], [0, 6, 0, 0]], float)
    o = (3.0, 2.0)
    assert np.allclose(
        ray_arena_ranges(*o, dirs, 10.0, 6.0, 50.0),
        ray_segment_ranges(*o, dirs, walls, 50.0),
        atol=1e-9,
    )
