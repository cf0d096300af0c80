"""Metrics on analytic cases."""

import math

import numpy as np
import pytest

from navkit.metrics import average_curvature, driven_length, polyline_length, steering_change
from navkit.robot import AckermannRobot, RobotConfig, RobotState


def drive(v: float, delta: float, steps: int) -> np.ndarray:
    r = AckermannRobot(RobotConfig(), RobotState(0.0, 0.0, 0.0, v=v, delta=delta))
    rows = [[0.0, 0.0, 0.0, v, delta]]
    for _ in range(steps):
        r.step(v, delta)
        s = r.state
        rows.append([s.x, s.y, s.theta, s.v, s.delta])
    return np.array(rows)


@pytest.mark.parametrize("delta", [0.1, 0.3, -0.5])
def test_circle_has_curvature_one_over_r(delta):
    st = drive(0.5, delta, 300)  # several laps: heading wraps
    radius = RobotConfig().wheelbase / math.tan(abs(delta))
    assert average_curvature(st, 0.1) == pytest.approx(1.0 / radius, rel=1e-9)


def test_straight_run_has_zero_curvature_and_steering_change():
    st = drive(0.6, 0.0, 100)
    assert average_curvature(st, 0.1) == 0.0
    assert steering_change(st) == 0.0
    cmds = st[1:, 3:5]
    assert driven_length(cmds, 0.1) == pytest.approx(6.0)
    assert polyline_length(st[:, :2]) == pytest.approx(6.0)


def test_steering_change_alternating():
    st = np.zeros((5, 5))
    st[:, 4] = [0.0, 0.1, -0.1, 0.1, 0.1]
    assert steering_change(st) == pytest.approx((0.1 + 0.2 + 0.2 + 0.0) / 4)


def test_standing_still_is_zero():
    st = np.zeros((10, 5))
    st[:, 4] = 0.3
    assert average_curvature(st, 0.1) == 0.0
