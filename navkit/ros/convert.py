"""ROS 2 messages <-> navkit data: laser scans, odometry, poses, paths and commands.

Needs the message packages of the ``navkit[ros]`` extra (sensor_msgs, nav_msgs,
geometry_msgs); nothing here touches rclpy's middleware. Frames: poses and paths are in the
odometry frame (``odom``), ``base_link`` is navkit's reference point (the rear-axle centre,
x forward, y left), and the scan is in the laser's frame.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import LaserScan

from navkit.geometry import FloatArray
from navkit.robot import RobotState
from navkit.ros.core import Scan


def stamp_to_sec(stamp: Any) -> float:
    """``builtin_interfaces/Time`` -> seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def set_stamp(stamp: Any, t: float) -> None:
    """Write ``t`` [s] (>= 0) into a ``builtin_interfaces/Time``, rounded to the nanosecond."""
    ns = round(t * 1e9)
    stamp.sec = ns // 1_000_000_000
    stamp.nanosec = ns % 1_000_000_000


def yaw_of(q: Any) -> float:
    """Heading [rad] of a quaternion (rotation about z; roll and pitch ignored)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def set_yaw(q: Any, theta: float) -> None:
    """Write the rotation by ``theta`` [rad] about z into a quaternion."""
    q.x = 0.0
    q.y = 0.0
    q.z = math.sin(0.5 * theta)
    q.w = math.cos(0.5 * theta)


def scan_from_msg(msg: LaserScan) -> Scan:
    return Scan(
        ranges=np.asarray(msg.ranges, dtype=float),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        stamp=stamp_to_sec(msg.header.stamp),
    )


def odom_fields(msg: Odometry) -> tuple[float, float, float, float, float, float]:
    """(x, y, theta, v, yaw rate, stamp) of an Odometry message (twist in the child frame)."""
    p = msg.pose.pose
    tw = msg.twist.twist
    return (
        float(p.position.x),
        float(p.position.y),
        yaw_of(p.orientation),
        float(tw.linear.x),
        float(tw.angular.z),
        stamp_to_sec(msg.header.stamp),
    )


def pose_of(msg: PoseStamped) -> FloatArray:
    """(x, y, theta) of a PoseStamped [m, m, rad]."""
    p = msg.pose
    return np.array([p.position.x, p.position.y, yaw_of(p.orientation)], dtype=float)


def scan_msg(
    ranges: FloatArray,
    angles: FloatArray,
    max_range: float,
    t: float,
    frame: str = "laser",
    scan_time: float = 0.1,
) -> LaserScan:
    """A LaserScan of navkit's evenly spaced beams ``angles`` [rad] (what the simulator's
    laser measures; ranges become float32 as the message stores them)."""
    m = LaserScan()
    set_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.angle_min = float(angles[0])
    m.angle_max = float(angles[-1])
    m.angle_increment = float((angles[-1] - angles[0]) / (len(angles) - 1))
    m.time_increment = 0.0
    m.scan_time = scan_time
    m.range_min = 0.0
    m.range_max = float(max_range)
    m.ranges = np.asarray(ranges, dtype=np.float32)
    return m


def odom_msg(
    state: RobotState, wheelbase: float, t: float, frame: str = "odom", child: str = "base_link"
) -> Odometry:
    """Odometry of a navkit robot state: base_link pose, speed and yaw rate
    ``v tan(delta) / wheelbase``."""
    m = Odometry()
    set_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.child_frame_id = child
    m.pose.pose.position.x = float(state.x)
    m.pose.pose.position.y = float(state.y)
    set_yaw(m.pose.pose.orientation, state.theta)
    m.twist.twist.linear.x = float(state.v)
    m.twist.twist.angular.z = float(state.v * math.tan(state.delta) / wheelbase)
    return m


def pose_msg(pose: FloatArray, t: float, frame: str = "odom") -> PoseStamped:
    m = PoseStamped()
    set_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.pose.position.x = float(pose[0])
    m.pose.position.y = float(pose[1])
    set_yaw(m.pose.orientation, float(pose[2]))
    return m


def path_msg(poses: FloatArray, t: float, frame: str = "odom") -> Path:
    """A nav_msgs/Path of poses (N, 3) [m, m, rad]."""
    m = Path()
    set_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.poses = [pose_msg(p, t, frame) for p in np.asarray(poses, dtype=float)]
    return m


def path_poses(msg: Path) -> list[FloatArray]:
    return [pose_of(p) for p in msg.poses]


def twist_msg(v: float, delta: float, wheelbase: float) -> Twist:
    """Twist command: linear.x speed [m/s], angular.z yaw rate ``v tan(delta) / L`` [rad/s]."""
    m = Twist()
    m.linear.x = float(v)
    m.angular.z = float(v * math.tan(delta) / wheelbase)
    return m


def steering_msg(v: float, delta: float, t: float, frame: str = "base_link") -> TwistStamped:
    """Ackermann command as TwistStamped: linear.x speed [m/s], angular.z front-wheel angle
    [rad] (the meaning of teb_local_planner's ``cmd_angle_instead_rotvel``)."""
    m = TwistStamped()
    set_stamp(m.header.stamp, t)
    m.header.frame_id = frame
    m.twist.linear.x = float(v)
    m.twist.angular.z = float(delta)
    return m


def command_of(
    msg: Twist | TwistStamped, wheelbase: float, last_delta: float
) -> tuple[float, float]:
    """(speed [m/s], front-wheel angle [rad]) a robot base reads from a command: from a
    TwistStamped (``steering``) directly; from a Twist, ``delta = atan(omega L / v)``
    (``last_delta`` when the speed is zero, where the yaw rate carries no steering)."""
    if isinstance(msg, TwistStamped):
        return float(msg.twist.linear.x), float(msg.twist.angular.z)
    v = float(msg.linear.x)
    if abs(v) < 1e-9:
        return v, last_delta
    return v, math.atan(float(msg.angular.z) * wheelbase / v)
