"""``navkit ros``: run a navkit planner as a ROS 2 node (extra ``navkit[ros]``).

This module imports nothing from ROS until the command runs, so ``navkit --help`` works
without the extra; without it ``navkit ros`` prints how to install it and exits with 2.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import os
import signal
import sys
import tempfile
import warnings
from collections.abc import Iterator
from typing import Any

from navkit.config import NavkitError
from navkit.ros import ROS_INSTALL_HINT, TRANSPORTS, configure_middleware


def _domain_id(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= v <= 232:
        raise argparse.ArgumentTypeError(f"must be in [0, 232], got {v}")
    return v


def add_ros_parser(sub: Any) -> None:
    """Add the ``ros`` sub-command to navkit's sub-parsers."""
    p = sub.add_parser(
        "ros",
        help="run a planner as a ROS 2 node (scan, odom, goal in; commands, path out)",
        description="Run a navkit planner as a ROS 2 node. Parameters (topics, frames, rates, "
        "robot limits) are ROS parameters: --ros-args -p name:=value or --params-file FILE; "
        "see docs/ros2.md.",
    )
    p.add_argument("--planner", required=True, help="planner spec, ID[:key=value,...]")
    p.add_argument(
        "--follower", default=None, help="follower spec of path planners (default: its own)"
    )
    p.add_argument(
        "--command-type",
        choices=("twist", "steering"),
        default=None,
        help="twist: Twist (speed, yaw rate) on cmd_vel (default); steering: TwistStamped "
        "(speed, front-wheel angle) on cmd_ackermann",
    )
    p.add_argument(
        "--transport",
        choices=sorted(TRANSPORTS),
        default=None,
        help="Fast DDS transport: shm (this machine only; the default unless "
        "FASTDDS_BUILTIN_TRANSPORTS is set), udp, or default (Fast DDS's own: SHM and UDP)",
    )
    p.add_argument(
        "--domain-id", type=_domain_id, default=None, help="ROS_DOMAIN_ID (default: the env's)"
    )
    p.add_argument(
        "--executor",
        choices=("events", "single"),
        default="events",
        help="rclpy executor: events (EventsExecutor, the fastest) or single "
        "(SingleThreadedExecutor)",
    )
    p.add_argument(
        "--ros-args",
        dest="ros_args",
        nargs=argparse.REMAINDER,
        default=[],
        help="the rest of the line goes to ROS (e.g. -p control_rate:=20.0 -r scan:=front/scan)",
    )
    p.set_defaults(func=_cmd_ros)


def _import_rclpy() -> Any:
    if importlib.util.find_spec("rclpy") is None:
        raise NavkitError(f"navkit ros needs the ROS 2 packages: {ROS_INSTALL_HINT}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # lark-parser, under -W error
        try:
            import rclpy
        except ImportError as e:
            raise NavkitError(
                f"rclpy is installed but does not import ({e}); {ROS_INSTALL_HINT}"
            ) from None
    return rclpy


class _Held:
    text = ""


@contextlib.contextmanager
def _stderr_held() -> Iterator[_Held]:
    """Hold what C code writes to file descriptor 2 (rcl's log lines) during the block; the
    caller prints it if the block succeeds."""
    held = _Held()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield held
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            held.text = tmp.read().decode(errors="replace")


def _cmd_ros(args: argparse.Namespace) -> int:
    configure_middleware(args.transport, args.domain_id)
    rclpy = _import_rclpy()
    from navkit.ros.node import NavkitNode, make_executor

    overrides: dict[str, Any] = {"planner": args.planner}
    if args.follower is not None:
        overrides["follower"] = args.follower
    if args.command_type is not None:
        overrides["command_type"] = args.command_type
    ros_args = ["navkit", "--ros-args", *args.ros_args] if args.ros_args else ["navkit"]
    from rclpy.context import Context

    context = Context()
    try:
        with _stderr_held() as held:
            rclpy.init(args=ros_args, context=context)
    except Exception as e:  # rcl's argument parser: bad -p / -r syntax, unreadable file
        # rcl has logged its own line too; ours replaces it
        raise NavkitError(f"--ros-args: {str(e).strip().splitlines()[0]}") from None
    sys.stderr.write(held.text)
    node = None
    stop: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop.append(signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = NavkitNode(overrides, context=context)
        executor = make_executor(context, args.executor)
        executor.add_node(node)
        while not stop and context.ok():
            executor.spin_once(timeout_sec=0.1)
        if stop:
            node.stop_robot(f"signal {signal.Signals(stop[0]).name}")
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.core.close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return 0
