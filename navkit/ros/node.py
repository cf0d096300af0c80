"""The ``navkit ros`` node: any navkit planner as a ROS 2 local planner.

Subscribes ``sensor_msgs/LaserScan`` (``scan``), ``nav_msgs/Odometry`` (``odom``), a goal
``geometry_msgs/PoseStamped`` (``goal_pose``) and optionally a route ``nav_msgs/Path``
(``route``: its last pose is the goal, the others are followed by look-ahead); publishes the
command, ``geometry_msgs/Twist`` (``cmd_vel``: speed and yaw rate) or, with
``command_type:=steering``, ``geometry_msgs/TwistStamped`` (``cmd_ackermann``: speed and
front-wheel angle), and every path handed to the follower as ``nav_msgs/Path``
(``local_plan``). The logic is :class:`navkit.ros.core.NavCore`; this module only moves
messages. Parameters and frames: docs/ros2.md.

Scan and odometry are taken as serialized bytes and read with numpy, and the command and the
path are published as bytes (:mod:`navkit.ros.cdr`: microseconds where rclpy's message
objects take 0.1 ms per odometry and over 1 ms per path), once :func:`wire_format_matches`
has checked those encoders and decoders against rclpy's serializer; where they differ the
node uses message objects.
"""

from __future__ import annotations

import collections
import time
from dataclasses import fields
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import LaserScan

from navkit.config import ConfigError, NavkitError
from navkit.ros import cdr, convert
from navkit.ros.core import (
    FRAMES,
    TOPICS,
    NavCore,
    NodeConfig,
    ParameterError,
    Scan,
    StepOutput,
    coerce_parameter,
    param_name,
    parameter_defaults,
)

NODE_NAME = "navkit"


def _parameter_of(message: str) -> str:
    """A config error ``field: problem`` with the field as the node's parameter name
    (``wheelbase: ...`` -> ``robot.wheelbase: ...``)."""
    from navkit.robot import RobotConfig

    field, sep, rest = message.partition(":")
    node_fields = {f.name for f in fields(NodeConfig)}
    if sep and field not in node_fields:
        if field in {f.name for f in fields(RobotConfig)}:
            field = "robot." + field
        elif field == "sensor_range":
            field = "max_range"
    return f"{field}{sep}{rest}"


def wire_format_matches() -> bool:
    """Whether :mod:`navkit.ros.cdr` writes and reads what rclpy's serializer does here (a
    Path of 3 poses with a 5-character frame, whose first pose needs padding, a
    TwistStamped, a Twist, a LaserScan and an Odometry; padding bytes are not compared:
    rclpy leaves them unset)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from navkit.robot import RobotState

    try:
        poses = np.array([[1.5, -2.25, 0.3], [1.75, -2.0, -3.1], [2.0, -1.5, 1e-3]])
        path = convert.path_msg(poses, 12.345678901, "odom1")
        own = cdr.encode_path(poses, 12.345678901, "odom1")
        ok = len(own) == len(serialize_message(path)) and deserialize_message(own, Path) == path
        cmd = convert.steering_msg(0.4, -0.2, 3.5, "base")
        own = cdr.encode_twist_stamped(0.4, -0.2, 3.5, "base")
        ok = ok and deserialize_message(own, TwistStamped) == cmd
        ok = ok and serialize_message(convert.twist_msg(0.4, 0.3, 0.25)) == cdr.encode_twist(
            0.4, 0.3, 0.25
        )
        angles = np.linspace(-1.5, 1.5, 7)
        scan_bytes = serialize_message(
            convert.scan_msg(np.array([0.5, 1, 2, 4, 5, np.inf, 0.1]), angles, 4.0, 7.25, "l")
        )
        ref = convert.scan_from_msg(deserialize_message(scan_bytes, LaserScan))
        got = cdr.decode_scan(scan_bytes)
        ok = ok and got is not None and np.array_equal(got[0], ref.ranges)
        ok = (
            ok
            and got is not None
            and got[1:]
            == (
                ref.angle_min,
                ref.angle_increment,
                ref.range_min,
                ref.range_max,
                ref.stamp,
            )
        )
        odom = convert.odom_msg(RobotState(1.5, -2.0, 2.5, 0.3, 0.1), 0.25, 9.5, "od", "base")
        ok = ok and cdr.decode_odom(serialize_message(odom)) == convert.odom_fields(odom)
    except Exception:  # any surprise of another middleware: use message objects
        return False
    return bool(ok)


EXECUTORS = ("events", "single")
"""``events``: rclpy's EventsExecutor (about 0.04 ms per hop here against 0.25 ms, and a
p95 of 0.24 ms against 4.6 ms); ``single``: the SingleThreadedExecutor."""


def make_executor(context: Any, kind: str = "events") -> Any:
    """An executor for the node: ``events`` (rclpy.experimental.EventsExecutor, falling back
    to ``single`` where this rclpy has none) or ``single``."""
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            kind = "single"
        else:
            return EventsExecutor(context=context)
    if kind != "single":
        raise NavkitError(f"--executor: unknown {kind!r}; choose from {list(EXECUTORS)}")
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


class NavkitNode(Node):
    """The node. ``overrides`` are parameter values by name (the CLI's flags); ROS's own
    ``--ros-args -p name:=value`` overrides reach it through rclpy."""

    def __init__(self, overrides: dict[str, Any] | None = None, **node_kw: Any) -> None:
        super().__init__(NODE_NAME, **node_kw)
        try:
            self._setup(overrides)
        except BaseException:
            # a refused parameter: the half-made node leaves the graph now, not when the
            # garbage collector gets to it (a second node of this name would warn meanwhile)
            self.destroy_node()
            raise

    def _setup(self, overrides: dict[str, Any] | None) -> None:
        defaults = parameter_defaults()
        overrides = overrides or {}
        for name in overrides:
            if name not in defaults:
                raise ParameterError(f"unknown parameter {name!r}; known: {sorted(defaults)}")
        values: dict[str, Any] = {}
        dyn = ParameterDescriptor(dynamic_typing=True)
        for name, default in defaults.items():
            p = self.declare_parameter(name, overrides.get(name, default), dyn)
            values[name] = coerce_parameter(name, p.value, default)
        self.add_on_set_parameters_callback(self._refuse_changes)
        kw = {f.name: values[param_name(f.name)] for f in fields(NodeConfig)}
        try:
            self.config = NodeConfig(**kw)
        except ConfigError as e:
            raise ParameterError(f"ROS parameter {_parameter_of(str(e))}") from None
        self.topics = {k: values[k] for k in TOPICS}
        self.frames = {k: values[k] for k in FRAMES}
        if not self.topics["cmd_topic"]:
            self.topics["cmd_topic"] = (
                "cmd_vel" if self.config.command_type == "twist" else "cmd_ackermann"
            )
        self.core = NavCore(self.config)
        self.wheelbase = self.core.robot.wheelbase
        reliable = QoSProfile(depth=10)
        t = self.topics
        self.wire = wire_format_matches()
        """Scan and odometry read, command and path written as bytes (:mod:`navkit.ros.cdr`);
        False: as rclpy's message objects."""
        sensors = qos_profile_sensor_data
        raw = self.wire
        self.create_subscription(LaserScan, t["scan_topic"], self._on_scan, sensors, raw=raw)
        self.create_subscription(Odometry, t["odom_topic"], self._on_odom, sensors, raw=raw)
        self.create_subscription(PoseStamped, t["goal_topic"], self._on_goal, reliable)
        self.create_subscription(Path, t["route_topic"], self._on_route, reliable)
        msg_type = Twist if self.config.command_type == "twist" else TwistStamped
        self.cmd_pub = self.create_publisher(msg_type, t["cmd_topic"], reliable)
        self.path_pub = self.create_publisher(Path, t["path_topic"], reliable)
        if self.config.trigger == "timer":
            self.create_timer(1.0 / self.config.control_rate, self._on_timer)
        self.timings: collections.deque[tuple[float, float, float]] = collections.deque(
            maxlen=100_000
        )
        """Per control step: the node's own work up to the command's publication (message
        conversion, observation, follower) [s], the planner's calls in it [s], and the
        publication of a new path after the command [s]."""
        self.last: StepOutput | None = None
        self._conv = 0.0
        self._last_status = ""
        self._pending: float | None = None
        self.get_logger().info(
            f"planner {self.config.planner}"
            + (f", follower {self.core.follower_spec}" if self.core.follower else "")
            + f", {self.config.control_rate:g} Hz ({self.config.trigger}), commands "
            f"{self.config.command_type} on {t['cmd_topic']!r}"
        )

    # -- parameters ------------------------------------------------------------------------
    def _refuse_changes(self, params: list[Any]) -> SetParametersResult:
        names = ", ".join(p.name for p in params)
        return SetParametersResult(
            successful=False,
            reason=f"navkit reads its parameters at start; restart the node to change {names}",
        )

    # -- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry | bytes) -> None:
        t0 = time.perf_counter()
        odom = cdr.decode_odom(msg) if isinstance(msg, bytes) else None
        if odom is None:
            if isinstance(msg, bytes):  # another representation: rclpy reads it
                msg = deserialize_message(msg, Odometry)
            odom = convert.odom_fields(msg)
        self.core.set_odom(*odom)
        self._conv += time.perf_counter() - t0
        if self._pending is not None:
            self._try_scan_step()

    def _on_scan(self, msg: LaserScan | bytes) -> None:
        t0 = time.perf_counter()
        fields_ = cdr.decode_scan(msg) if isinstance(msg, bytes) else None
        if fields_ is not None:
            scan = Scan(*fields_)
        else:
            if isinstance(msg, bytes):
                msg = deserialize_message(msg, LaserScan)
            scan = convert.scan_from_msg(msg)
        self.core.set_scan(scan)
        self._conv += time.perf_counter() - t0
        if self.config.trigger == "scan":
            self._pending = scan.stamp
            self._try_scan_step()

    def _try_scan_step(self) -> None:
        """``trigger=scan``: step at the scan's stamp with the first odometry at or after it
        (so a simulator's scan and odometry of one instant are used together, in either
        arrival order)."""
        odom = self.core.odom_stamp
        if self._pending is not None and odom is not None and odom >= self._pending - 1e-9:
            stamp, self._pending = self._pending, None
            self._control(stamp)

    def _frame_ok(self, frame: str, what: str) -> bool:
        if frame in ("", self.frames["odom_frame"]):
            return True
        self.get_logger().error(
            f"{what} in frame {frame!r} ignored: goals and routes must be in "
            f"{self.frames['odom_frame']!r} (odom_frame; navkit has no tf)"
        )
        return False

    def _on_goal(self, msg: PoseStamped) -> None:
        if self._frame_ok(msg.header.frame_id, "goal"):
            goal = convert.pose_of(msg)
            self.core.set_goal(goal)
            self.get_logger().info(f"goal {tuple(goal.round(3))}")

    def _on_route(self, msg: Path) -> None:
        if not self._frame_ok(msg.header.frame_id, "route"):
            return
        poses = convert.path_poses(msg)
        if not poses:
            self.core.cancel()
            self.get_logger().info("empty route: goal cancelled")
            return
        self.core.set_goal(poses[-1], np.array(poses[:-1]).reshape(-1, 3))
        self.get_logger().info(f"route of {len(poses)} poses to {tuple(poses[-1].round(3))}")

    def stop_robot(self, why: str) -> None:
        """Send one stop command (zero speed, steering held) if a goal is being driven, and
        drop the goal: what the node does when it is shut down."""
        if self.core.active:
            st = self.core.state
            now = convert.stamp_to_sec(self.get_clock().now().to_msg())
            self._publish_command(0.0, st.delta, now)
            self.core.cancel()
            self.get_logger().info(f"{why}: stop command sent, goal dropped")
        else:
            self.get_logger().info(f"{why}: shutting down")

    # -- outputs ---------------------------------------------------------------------------
    def _publish_command(self, v: float, delta: float, now: float) -> None:
        """The command: speed [m/s] and front-wheel angle [rad] at ``now`` [s]."""
        twist = self.config.command_type == "twist"
        if self.wire:
            self.cmd_pub.publish(
                cdr.encode_twist(v, delta, self.wheelbase)
                if twist
                else cdr.encode_twist_stamped(v, delta, now, self.frames["base_frame"])
            )
        else:
            self.cmd_pub.publish(
                convert.twist_msg(v, delta, self.wheelbase)
                if twist
                else convert.steering_msg(v, delta, now, self.frames["base_frame"])
            )

    def _publish_path(self, poses: np.ndarray, now: float) -> None:
        """A path handed to the follower: poses (N, 3) [m, m, rad] in ``odom_frame``."""
        frame = self.frames["odom_frame"]
        if self.wire:
            self.path_pub.publish(cdr.encode_path(poses, now, frame))
        else:
            self.path_pub.publish(convert.path_msg(poses, now, frame))

    # -- control ---------------------------------------------------------------------------
    def _on_timer(self) -> None:
        self._control(convert.stamp_to_sec(self.get_clock().now().to_msg()))

    def _control(self, now: float) -> None:
        t0 = time.perf_counter()
        try:
            out = self.core.step(now)
        except NavkitError as e:
            self.get_logger().error(str(e))
            return
        if out is None:
            return
        self._publish_command(out.v, out.delta, now)
        t1 = time.perf_counter()
        own = t1 - t0 - out.plan_time + self._conv
        self._conv = 0.0
        path_time = 0.0
        if out.path is not None:
            # after the command: the robot is not kept waiting for the path's message
            self._publish_path(out.path, now)
            path_time = time.perf_counter() - t1
        self.timings.append((own, out.plan_time, path_time))
        self.last = out
        if out.status != self._last_status:
            if out.status == "reached":
                self.get_logger().info("goal reached")
            elif out.status == "error":
                self.get_logger().error(f"planner failed: {out.info.get('error')}; braking")
            elif out.status == "brake" and "stale" in out.info:
                self.get_logger().warning(
                    f"scan or odometry {out.info['stale']:.2f} s old; braking"
                )
            self._last_status = out.status
