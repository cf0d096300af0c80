"""Kinematic bicycle against analytic answers."""

import math

import numpy as np
import pytest

from navkit.config import ConfigError, from_mapping
from navkit.robot import AckermannRobot, RobotConfig, RobotState, apply_limits, integrate


def test_straight_line_covers_v_t():
    cfg = RobotConfig()
    r = AckermannRobot(cfg, RobotState(1.0, 2.0, 0.3, v=0.5, delta=0.0))
    for _ in range(50):
        r.step(0.5, 0.0)
    d = 0.5 * 50 * cfg.dt
    assert r.state.x == pytest.approx(1.0 + d * math.cos(0.3), abs=1e-12)
    assert r.state.y == pytest.approx(2.0 + d * math.sin(0.3), abs=1e-12)
    assert r.state.theta == pytest.approx(0.3, abs=1e-12)


@pytest.mark.parametrize("delta", [0.1, 0.4, -0.6, 0.785])
def test_constant_steering_traces_radius_l_over_tan_delta(delta):
    cfg = RobotConfig()
    r = AckermannRobot(cfg, RobotState(0.0, 0.0, 0.0, v=0.4, delta=delta))
    radius = cfg.wheelbase / math.tan(abs(delta))
    centre = np.array([0.0, math.copysign(radius, delta)])
    for _ in range(200):
        r.step(0.4, delta)
        d = math.hypot(r.state.x - centre[0], r.state.y - centre[1])
        assert d == pytest.approx(radius, rel=1e-9)
    # Heading advanced by arc length / radius.
    arc = 0.4 * 200 * cfg.dt
    expected = math.copysign(arc / radius, delta)
    assert (r.state.theta - expected + math.pi) % (2 * math.pi) - math.pi == pytest.approx(
        0.0, abs=1e-9
    )


def test_integrate_matches_fine_euler():
    x, y, th = integrate(0.0, 0.0, 0.2, 0.6, 0.5, 0.2, 0.1)
    xe, ye, te = 0.0, 0.0, 0.2
    n = 100000
    h = 0.1 / n
    for _ in range(n):
        xe += 0.6 * math.cos(te) * h
        ye += 0.6 * math.sin(te) * h
        te += 0.6 * math.tan(0.5) / 0.2 * h
    assert (x, y, th) == pytest.approx((xe, ye, te), abs=1e-5)


def test_actuator_limits():
    cfg = RobotConfig()
    s = RobotState(0, 0, 0, v=0.0, delta=0.0)
    v, d = apply_limits(cfg, s, 5.0, 3.0)
    assert v == pytest.approx(cfg.max_accel * cfg.dt)
    assert d == pytest.approx(cfg.max_steer_rate * cfg.dt)
    s = RobotState(0, 0, 0, v=0.6, delta=0.7)
    v, d = apply_limits(cfg, s, -1.0, 0.9)
    assert v == pytest.approx(0.6 - cfg.max_decel * cfg.dt)
    assert d == pytest.approx(cfg.max_steer)  # range clip before the rate limit
    v, _ = apply_limits(cfg, RobotState(0, 0, 0, v=0.05), -1.0, 0.0)
    assert v == 0.0  # never below min_speed (forward only)


def test_min_turning_radius():
    cfg = RobotConfig()
    assert cfg.min_turning_radius == pytest.approx(0.2 / math.tan(0.785))
    assert cfg.max_curvature * cfg.min_turning_radius == pytest.approx(1.0)


def test_config_rejects_unknown_and_bad_values():
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(RobotConfig, {"max_sped": 1.0}, "robot")
    with pytest.raises(ConfigError, match=r"robot\.wheelbase"):
        from_mapping(RobotConfig, {"wheelbase": -0.1}, "robot")
    with pytest.raises(ConfigError, match=r"robot\.max_speed"):
        from_mapping(RobotConfig, {"max_speed": "fast"}, "robot")
    assert from_mapping(RobotConfig, {"max_speed": 0.2}, "robot").max_speed == 0.2


def test_footprint_boxes_match_footprint_box_pose_by_pose() -> None:
    from navkit.robot import footprint_box, footprint_boxes

    cfg = RobotConfig()
    poses = np.array([[1.0, 2.0, 0.0], [0.5, -1.0, 1.2], [3.0, 3.0, -2.5]])
    boxes = footprint_boxes(cfg, poses)
    for pose, box in zip(poses, boxes, strict=True):
        assert np.allclose(box, footprint_box(cfg, *pose), atol=1e-15)


def test_cruise_speed_is_the_request_under_the_limit():
    r = RobotConfig(max_speed=0.4)
    assert r.cruise_speed() == 0.4  # no request: the limit
    assert r.cruise_speed(0.25) == 0.25
    assert r.cruise_speed(0.9) == 0.4
    assert r.cruise_speed(0.0) == 0.0
