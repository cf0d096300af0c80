"""Ackermann (car-like) robot: kinematic bicycle model with actuator limits.

Model. The reference point is the centre of the rear axle. With wheelbase ``L`` [m], speed
``v`` [m/s] and front-wheel angle ``delta`` [rad]::

    x' = v cos(theta),   y' = v sin(theta),   theta' = v tan(delta) / L

Over one control period ``dt`` [s] the commanded speed and steering angle first pass through
the actuator limits (speed range, acceleration/braking limit, steering range, steering-rate
limit), then are held constant and the motion is integrated exactly (a straight segment or a
circular arc of radius ``L / tan(delta)``), so the simulator has no integration error.

Defaults follow the paper (footprint 0.3 m x 0.2 m, v in [0, 0.6] m/s, |delta| <= 0.785 rad,
control period 0.1 s). Our choices, documented: wheelbase 0.2 m with the rear axle 0.05 m
in front of the rear bumper (so the footprint centre lies mid-wheelbase); acceleration limit
1.0 m/s^2 and braking limit 2.0 m/s^2 (a small indoor platform reaches full speed in 0.6 s);
steering-rate limit 2.0 rad/s (lock to lock in about 0.8 s, typical of hobby-grade servos).
The minimum turning radius of the rear axle is ``L / tan(max_steer)`` = 0.2 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navkit.config import require
from navkit.geometry import FloatArray


@dataclass(frozen=True)
class RobotConfig:
    """Geometry and limits of the Ackermann robot. Units in the field names' docs."""

    length: float = 0.3
    """Footprint length [m] (along the heading)."""
    width: float = 0.2
    """Footprint width [m]."""
    wheelbase: float = 0.2
    """Distance rear axle to front axle [m]."""
    rear_overhang: float = 0.05
    """Distance from the rear bumper to the rear axle (the reference point) [m]."""
    min_speed: float = 0.0
    """Lowest linear speed [m/s] (0: forward only, as in the paper)."""
    max_speed: float = 0.6
    """Highest linear speed [m/s]."""
    max_steer: float = 0.785
    """Largest front-wheel angle magnitude [rad]."""
    max_accel: float = 1.0
    """Acceleration limit [m/s^2]."""
    max_decel: float = 2.0
    """Braking limit [m/s^2] (positive number)."""
    max_steer_rate: float = 2.0
    """Steering-rate limit [rad/s]."""
    dt: float = 0.1
    """Control period [s]."""

    def __post_init__(self) -> None:
        for name in (
            "length",
            "width",
            "wheelbase",
            "max_speed",
            "max_steer",
            "max_accel",
            "max_decel",
            "max_steer_rate",
            "dt",
        ):
            require(getattr(self, name) > 0, name, f"must be positive, got {getattr(self, name)}")
        require(self.rear_overhang >= 0, "rear_overhang", "must be >= 0")
        require(self.rear_overhang <= self.length, "rear_overhang", "must be <= length")
        require(self.min_speed <= self.max_speed, "min_speed", "must be <= max_speed")
        require(self.max_steer < math.pi / 2, "max_steer", "must be < pi/2")

    def cruise_speed(self, requested: float | None = None) -> float:
        """Top speed [m/s] for driving a path: the speed its planner asks for (PathRL's trained
        speed, a TEB band's), never above ``max_speed``; ``max_speed`` when it asks for none.

        The robot config is the one owner of the speed limit: every follower takes its target
        speed from here and the actuator limits (:func:`apply_limits`) clip to the same
        ``max_speed``, so a scenario's ``robot: {max_speed: ...}`` or a variant
        ``family@max_speed=v`` is the only setting that bounds the driven speed."""
        return self.max_speed if requested is None else min(requested, self.max_speed)

    @property
    def min_turning_radius(self) -> float:
        """Smallest radius [m] of the rear-axle path: ``L / tan(max_steer)``."""
        return self.wheelbase / math.tan(self.max_steer)

    @property
    def max_curvature(self) -> float:
        """Largest path curvature [1/m] the robot can follow: ``tan(max_steer) / L``."""
        return math.tan(self.max_steer) / self.wheelbase

    @property
    def center_offset(self) -> float:
        """Distance [m] from the reference point (rear axle) forward to the footprint centre."""
        return 0.5 * self.length - self.rear_overhang

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of the smallest circle about the footprint centre covering the robot."""
        return 0.5 * math.hypot(self.length, self.width)


@dataclass
class RobotState:
    """Pose of the rear axle centre and the actuator state."""

    x: float
    """[m]"""
    y: float
    """[m]"""
    theta: float
    """Heading [rad]."""
    v: float = 0.0
    """Linear speed [m/s]."""
    delta: float = 0.0
    """Front-wheel angle [rad]."""

    @property
    def pose(self) -> FloatArray:
        """``(x, y, theta)`` as an array [m, m, rad]."""
        return np.array([self.x, self.y, self.theta])

    def copy(self) -> RobotState:
        return RobotState(self.x, self.y, self.theta, self.v, self.delta)


def footprint_box(config: RobotConfig, x: float, y: float, theta: float) -> FloatArray:
    """The robot's footprint as an oriented box ``(cx, cy, length, width, yaw)`` [m, rad]."""
    off = config.center_offset
    return np.array(
        [x + off * math.cos(theta), y + off * math.sin(theta), config.length, config.width, theta]
    )


def footprint_boxes(config: RobotConfig, poses: FloatArray) -> FloatArray:
    """:func:`footprint_box` of each pose of ``poses`` (N, 3) [m, m, rad]: (N, 5)."""
    off = config.center_offset
    out = np.empty((len(poses), 5))
    out[:, 0] = poses[:, 0] + off * np.cos(poses[:, 2])
    out[:, 1] = poses[:, 1] + off * np.sin(poses[:, 2])
    out[:, 2] = config.length
    out[:, 3] = config.width
    out[:, 4] = poses[:, 2]
    return out


def apply_limits(
    config: RobotConfig, state: RobotState, v_cmd: float, delta_cmd: float
) -> tuple[float, float]:
    """Speed and steering [m/s, rad] actually applied for a command, given the limits.

    The command is clipped to the ranges, then the change from the current actuator state is
    clipped to what the acceleration/braking and steering-rate limits allow in one period.
    """
    dt = config.dt
    v = min(max(v_cmd, config.min_speed), config.max_speed)
    dv = v - state.v
    dv = min(max(dv, -config.max_decel * dt), config.max_accel * dt)
    v = state.v + dv
    d = min(max(delta_cmd, -config.max_steer), config.max_steer)
    dd = d - state.delta
    lim = config.max_steer_rate * dt
    dd = min(max(dd, -lim), lim)
    return v, state.delta + dd


def integrate(
    x: float, y: float, theta: float, v: float, delta: float, wheelbase: float, dt: float
) -> tuple[float, float, float]:
    """Exact pose after ``dt`` [s] at constant speed ``v`` [m/s] and steering ``delta`` [rad]."""
    omega = v * math.tan(delta) / wheelbase
    if abs(omega) * dt < 1e-9:
        return (x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta + omega * dt)
    th1 = theta + omega * dt
    r = v / omega
    return (
        x + r * (math.sin(th1) - math.sin(theta)),
        y - r * (math.cos(th1) - math.cos(theta)),
        th1,
    )


class AckermannRobot:
    """A robot instance: a config plus a mutable state, stepped once per control period."""

    def __init__(self, config: RobotConfig, state: RobotState) -> None:
        self.config = config
        self.state = state

    def step(self, v_cmd: float, delta_cmd: float) -> tuple[float, float]:
        """Apply one command for one period; returns the applied ``(v, delta)``."""
        s = self.state
        v, d = apply_limits(self.config, s, v_cmd, delta_cmd)
        x, y, th = integrate(s.x, s.y, s.theta, v, d, self.config.wheelbase, self.config.dt)
        th = (th + math.pi) % (2.0 * math.pi) - math.pi
        self.state = RobotState(x, y, th, v, d)
        return v, d

    def footprint(self) -> FloatArray:
        """Current footprint box ``(cx, cy, length, width, yaw)``."""
        s = self.state
        return footprint_box(self.config, s.x, s.y, s.theta)
