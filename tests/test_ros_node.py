"""The ROS 2 node in-process over shared memory: navkit's simulator published as a robot
(scan, odometry, goal), the node driving it, the outcome equal to ``navkit run``.

Needs the ``navkit[ros]`` extra; skipped without it. Every run uses Fast DDS's shared-memory
transport only (no UDP socket) and its own ROS domain.

Tolerance. The node sees what the simulator's planner sees except (a) ranges rounded to
float32 by LaserScan, (b) pose and steering recovered from Odometry (quaternion, yaw rate) to
~1e-15, and (c) obstacles for PathRL's safety interruption taken from the laser returns
instead of the true shapes. The straight planner reads none of (a) and (c): its episode must
equal ``navkit run`` to rounding (same outcome, same number of steps, LEN to 1e-6 m). PathRL
on static16 seed 1 is the same episode too (its costmap is bit-identical after the float32
rounding, and (c) does not trigger a different re-plan there); the test allows one control
period (0.1 s) and 1 % of LEN for (b), and asserts the same outcome.
"""

from __future__ import annotations

import os
import time
import warnings

import pytest

with warnings.catch_warnings():
    warnings.simplefilter("ignore", DeprecationWarning)  # lark-parser, under -W error
    rclpy = pytest.importorskip("rclpy", reason="the ROS 2 extra is not installed (navkit[ros])")
    from rclpy.context import Context

from navkit.metrics import episode_metrics
from navkit.registry import follower_for, make_planner
from navkit.ros import configure_middleware
from navkit.ros.core import ParameterError
from navkit.scenarios import resolve_scenario
from navkit.sim import run_episode

pytestmark = [
    pytest.mark.xdist_group("ros"),
    # rclpy's type-support loader imports lark-parser, which imports deprecated stdlib modules
    pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning"),
]

DOMAIN = int(os.environ.get("NAVKIT_TEST_ROS_DOMAIN", "77"))


@pytest.fixture(scope="module")
def context():
    configure_middleware("shm", DOMAIN)
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _episode(context, planner: str, family: str, seed: int, command_type: str):
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode, drive_lockstep

    sc = resolve_scenario(family, seed)
    params = {"planner": planner, "trigger": "scan", "command_type": command_type, "seed": seed}
    nav = NavkitNode(params, context=context)
    robot = SimRobotNode(sc, seed, command_type, context=context)
    ex = make_executor(context)
    ex.add_node(nav)
    ex.add_node(robot)
    try:
        result = drive_lockstep(ex, robot)
    finally:
        ex.shutdown()
        nav.core.close()
        nav.destroy_node()
        robot.destroy_node()
    m = episode_metrics(run_episode(sc, p := make_planner(planner), follower_for(p), seed=seed)[0])
    return result, m


def test_straight_over_ros_equals_navkit_run(context):
    r, m = _episode(context, "straight", "static4", 0, "twist")
    assert r.outcome == m["outcome"] == "success"
    assert r.time == pytest.approx(m["time"], abs=1e-9)
    assert r.length == pytest.approx(m["length"], abs=1e-6)


def test_lockstep_sends_again_when_the_first_goal_and_scan_are_lost(context):
    # a node still being discovered drops what reaches it first; the episode must still be
    # the one navkit run drives, with no extra command shifting the steps
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode, drive_lockstep

    sc = resolve_scenario("static4", 0)
    nav = NavkitNode({"planner": "straight", "trigger": "scan", "seed": 0}, context=context)
    dropped = {"goal": 0, "scan": 0}
    on_goal, on_scan = nav._on_goal, nav._on_scan

    def lossy(kind, callback):
        def receive(msg):
            if dropped[kind] == 0:
                dropped[kind] += 1
                return
            callback(msg)

        return receive

    # the subscriptions hold the bound methods: swap them in the subscription objects
    for sub in nav.subscriptions:
        if sub.callback == on_goal:
            sub.callback = lossy("goal", on_goal)
        elif sub.callback == on_scan:
            sub.callback = lossy("scan", on_scan)
    robot = SimRobotNode(sc, 0, "twist", context=context)
    ex = make_executor(context)
    ex.add_node(nav)
    ex.add_node(robot)
    try:
        r = drive_lockstep(ex, robot, wait=10.0)
    finally:
        ex.shutdown()
        nav.core.close()
        nav.destroy_node()
        robot.destroy_node()
    m = episode_metrics(run_episode(sc, p := make_planner("straight"), follower_for(p), seed=0)[0])
    assert dropped == {"goal": 1, "scan": 1}
    assert r.outcome == m["outcome"] == "success"
    assert r.steps == round(m["time"] / sc.robot.dt)
    assert r.length == pytest.approx(m["length"], abs=1e-6)


def test_pathrl_over_ros_matches_navkit_run(context):
    r, m = _episode(context, "pathrl", "static16", 1, "steering")
    assert r.outcome == m["outcome"] == "success"
    assert r.time == pytest.approx(m["time"], abs=0.1 + 1e-9)
    assert r.length == pytest.approx(m["length"], rel=0.01)


def test_route_path_is_followed_to_its_end(context):
    import numpy as np

    from navkit.ros import convert
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode

    sc = resolve_scenario("empty", 0)
    nav = NavkitNode({"planner": "straight", "trigger": "scan"}, context=context)
    robot = SimRobotNode(sc, 0, "twist", context=context)
    pub = robot.create_publisher(convert.Path, "route", 10)
    ex = make_executor(context)
    ex.add_node(nav)
    ex.add_node(robot)
    try:
        start = robot.sim.robots[0].state.pose
        goal = robot.sim.goals[0]
        mid = 0.5 * (start + goal) + np.array([0.8, -0.8, 0.0])  # a detour
        pub.publish(convert.path_msg(np.array([mid, goal]), 0.0))
        deadline = time.monotonic() + 5.0
        while nav.core.goal is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        np.testing.assert_allclose(nav.core.goal, goal)
        closest = np.inf
        for _ in range(400):
            n = len(robot.commands)
            robot.publish_sensors()
            while len(robot.commands) == n and time.monotonic() < deadline + 30:
                ex.spin_once(timeout_sec=0.05)
            rep = robot.sim.step([robot.commands[n]])
            s = robot.sim.robots[0].state
            closest = min(closest, float(np.hypot(s.x - mid[0], s.y - mid[1])))
            if rep.reached[0] or rep.collision[0]:
                break
        assert rep.reached[0]
        print("closest to the waypoint", closest)
        assert closest <= 0.5  # it went by the waypoint (the direct line is 1.1 m from it)
    finally:
        ex.shutdown()
        nav.core.close()
        nav.destroy_node()
        robot.destroy_node()


def test_timer_brakes_on_stale_data(context):
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode

    sc = resolve_scenario("empty", 0)
    nav = NavkitNode({"planner": "straight", "scan_timeout": 0.3}, context=context)
    robot = SimRobotNode(sc, 0, "twist", context=context)
    ex = make_executor(context)
    ex.add_node(nav)
    ex.add_node(robot)
    try:
        robot.publish_goal()
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        # sensors stamped with the node's clock, then silence
        now = nav.get_clock().now().nanoseconds * 1e-9
        robot.sim.time = now
        robot.publish_sensors()
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
    finally:
        ex.shutdown()
        nav.core.close()
        nav.destroy_node()
        robot.destroy_node()
    v = [c[0] for c in robot.commands]
    assert v and v[0] > 0  # fresh data: it drives
    assert v[-1] == 0.0  # then stale: it brakes
    assert len(v) >= 5  # a command every period (10 Hz over 1.5 s; loose for a busy machine)


def test_parameters_of_the_wrong_type_are_refused(context):
    from navkit.ros.node import NavkitNode

    for params, needle in (
        ({"control_rate": "fast"}, "control_rate"),
        ({"command_type": "ackermann"}, "command_type"),
        ({"scan_topic": 5}, "scan_topic"),
        ({"no_such": 1.0}, "no_such"),
    ):
        with pytest.raises(ParameterError, match=needle) as e:
            NavkitNode(params, context=context)
        assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    "ros_args, needle",
    [
        (["-p", "control_rate:=fast"], "control_rate"),
        (["-p", "robot.wheelbase:=-1.0"], "robot.wheelbase"),
        (["-p"], "--ros-args"),  # rcl's own parser; its log line is held back
        (["--params-file", "/no/such/navkit.yaml"], "--ros-args"),
    ],
)
def test_cli_refuses_bad_ros_parameters_in_one_line(context, capfd, ros_args, needle):
    # capfd: rcl writes to file descriptor 2 directly
    from navkit.cli import main

    rc = main(["ros", "--planner", "straight", "--ros-args", *ros_args])
    err = capfd.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and needle in err[0], err


def test_navkit_ros_process_drives_the_robot_and_stops_on_sigterm(context):
    # the real command line, in its own process, over shared memory
    import signal
    import subprocess
    import sys

    from navkit.ros.node import make_executor
    from navkit.ros.sim_bridge import SimRobotNode, drive_lockstep

    env = dict(os.environ, FASTDDS_BUILTIN_TRANSPORTS="SHM", ROS_DOMAIN_ID=str(DOMAIN))
    cmd = [sys.executable, "-m", "navkit.cli", "ros", "--planner", "straight"]
    proc = subprocess.Popen(
        [*cmd, "--ros-args", "-p", "trigger:=scan"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    sc = resolve_scenario("empty", 0)
    robot = SimRobotNode(sc, 0, "twist", context=context)
    ex = make_executor(context)
    ex.add_node(robot)
    try:
        deadline = time.monotonic() + 30.0
        while (
            robot.scan_pub.get_subscription_count() == 0
            or robot.goal_pub.get_subscription_count() == 0
            or robot.cmd_sub.get_publisher_count() == 0
        ):
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < deadline, "the node was not discovered"
            ex.spin_once(timeout_sec=0.1)
        # a fresh process may compile its kernels on the first scan: a generous first wait
        r = drive_lockstep(ex, robot, wait=30.0)
    finally:
        ex.shutdown()
        robot.destroy_node()
        proc.send_signal(signal.SIGTERM)
        out = proc.communicate(timeout=20)[0]
    m = episode_metrics(run_episode(sc, p := make_planner("straight"), follower_for(p), seed=0)[0])
    assert (r.outcome, r.time) == (m["outcome"], pytest.approx(m["time"], abs=1e-9))
    assert proc.returncode == 0, out
    assert "SIGTERM" in out and "Traceback" not in out


@pytest.mark.parametrize("frame", ["", "odom", "map12", "odom_frame"])
def test_wire_encoders_and_decoders_equal_rclpys_messages(context, frame):
    # navkit.ros.cdr against rclpy's own serializer: what it writes reads back as the message
    # convert builds (the same length; padding bytes are left unset by rclpy, so not compared)
    import struct

    import numpy as np
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry, Path
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import LaserScan

    from navkit.robot import RobotState
    from navkit.ros import cdr, convert

    rng = np.random.default_rng(len(frame))
    for n in (0, 1, 2, 5):
        for t in (0.0, 12.3, 1e5 + 0.123456789):
            poses = rng.normal(size=(n, 3)) * 5
            want = convert.path_msg(poses, t, frame)
            got = cdr.encode_path(poses, t, frame)
            assert len(got) == len(serialize_message(want))
            assert deserialize_message(got, Path) == want
    want_ts = convert.steering_msg(0.3, -0.2, 5.5, frame)
    assert deserialize_message(cdr.encode_twist_stamped(0.3, -0.2, 5.5, frame), TwistStamped) == (
        want_ts
    )
    assert cdr.encode_twist(0.3, 0.2, 0.25) == serialize_message(convert.twist_msg(0.3, 0.2, 0.25))

    r = rng.random(180) * 5
    r[[3, 50]] = np.nan
    r[[7, 90]] = np.inf
    data = serialize_message(convert.scan_msg(r, np.linspace(-1.5, 1.5, 180), 4.0, 7.25, frame))
    ref = convert.scan_from_msg(deserialize_message(data, LaserScan))
    got_scan = cdr.decode_scan(data)
    assert got_scan is not None
    np.testing.assert_array_equal(got_scan[0], ref.ranges)
    assert got_scan[1:] == (
        ref.angle_min,
        ref.angle_increment,
        ref.range_min,
        ref.range_max,
        ref.stamp,
    )
    for child in ("", "base_link"):
        odom = convert.odom_msg(RobotState(*rng.normal(size=5)), 0.2, 3.3, frame, child)
        data = serialize_message(odom)
        assert cdr.decode_odom(data) == convert.odom_fields(deserialize_message(data, Odometry))

    # big endian (CDR_BE) reads the same; other representations and cut-short data: None
    fb = frame.encode() + b"\0"
    pad = b"\0" * (-len(fb) % 4)
    body = struct.pack(">iII", 7, 250_000_000, len(fb)) + fb + pad
    body += struct.pack(">7f", -1.5, 1.5, 0.5, 0.0, 0.1, 0.0, 4.0) + struct.pack(">I3f", 3, 1, 2, 3)
    be = cdr.decode_scan(b"\x00\x00\x00\x00" + body + struct.pack(">I", 0))
    assert be is not None
    np.testing.assert_array_equal(be[0], [1.0, 2.0, 3.0])
    assert be[1:] == (-1.5, 0.5, 0.0, 4.0, 7.25)
    assert cdr.decode_scan(b"\x00\x07\x00\x00" + body) is None
    assert cdr.decode_scan(data[:40]) is None
    assert cdr.decode_odom(data[:100]) is None


def _path_episode(context, monkeypatch, wire: bool, steps: int):
    """PathRL on static16 seed 1 for ``steps`` control steps over shared memory, with a
    listener on ``local_plan``: (node outputs with their stamps, Paths received, the order of
    the node's publications)."""
    from nav_msgs.msg import Path

    from navkit.ros import node as node_mod
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode, drive_lockstep

    if not wire:
        monkeypatch.setattr(node_mod, "wire_format_matches", lambda: False)
    sc = resolve_scenario("static16", 1)
    nav = NavkitNode({"planner": "pathrl", "trigger": "scan", "seed": 1}, context=context)
    assert nav.wire is wire
    robot = SimRobotNode(sc, 1, "twist", context=context)
    received = []
    robot.create_subscription(Path, "local_plan", received.append, 10)
    outputs = []
    step = nav.core.step

    def recording_step(now):
        out = step(now)
        outputs.append((now, out))
        return out

    nav.core.step = recording_step
    order = []

    class Recording:
        def __init__(self, pub, name):
            self.pub, self.name = pub, name

        def publish(self, msg):
            order.append((self.name, len(outputs)))
            self.pub.publish(msg)

    nav.cmd_pub = Recording(nav.cmd_pub, "cmd")
    nav.path_pub = Recording(nav.path_pub, "path")
    ex = make_executor(context)
    ex.add_node(nav)
    ex.add_node(robot)
    try:
        drive_lockstep(ex, robot, max_steps=steps)
        deadline = time.monotonic() + 2.0
        n_paths = sum(1 for _, out in outputs if out is not None and out.path is not None)
        while len(received) < n_paths and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        nav.core.close()
        nav.destroy_node()
        robot.destroy_node()
    return outputs, received, order


@pytest.mark.parametrize("wire", [True, False], ids=["bytes", "message-objects"])
def test_published_path_is_the_planned_path_sent_after_the_command(context, monkeypatch, wire):
    import numpy as np

    from navkit.ros import convert

    outputs, received, order = _path_episode(context, monkeypatch, wire, steps=40)
    planned = [(now, out.path) for now, out in outputs if out is not None and out.path is not None]
    assert len(planned) >= 2  # PathRL plans again within 4 s
    assert len(received) == len(planned)
    for (now, poses), msg in zip(planned, received, strict=True):
        # pose for pose, as convert builds it from the planned poses
        assert msg == convert.path_msg(poses, now, "odom")
        np.testing.assert_allclose([p.pose.position.x for p in msg.poses], poses[:, 0])
    # each step publishes its command, then (when it planned) its path: never a path first
    steps_with_cmd = [k for name, k in order if name == "cmd"]
    for name, k in order:
        if name == "path":
            assert k in steps_with_cmd
            assert order.index(("cmd", k)) < order.index(("path", k))
    assert len(steps_with_cmd) == len(set(steps_with_cmd)) >= 40  # one command a step
