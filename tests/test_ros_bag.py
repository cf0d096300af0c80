"""Episodes as MCAP ROS 2 bags, read back with the mcap reader (extra ``navkit[record]``)."""

from __future__ import annotations

import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from navkit.config import NavkitError
from navkit.registry import make_planner
from navkit.scenarios import resolve_scenario
from navkit.sim import Simulation, run_episode

pytest.importorskip("mcap_ros2", reason="the record extra is not installed (navkit[record])")

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from navkit.registry import follower_for
from navkit.ros.bag import _DEFS, RECORDED_TYPES, check_bag, record_episode


def _read(path: Path) -> dict[str, list]:
    """Messages by topic: (log time [ns], decoded message)."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, ros_msg in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, ros_msg))
    return out


def _sec(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def test_bag_holds_the_episode(tmp_path, monkeypatch):
    # dyn4x4: pedestrians move, so the replayed scans must put them where they were
    sc = resolve_scenario("dyn4x4", 2)
    seen: list[np.ndarray] = []
    real_scan = Simulation.scan

    def scan(self, i):
        r = real_scan(self, i)
        seen.append(r)
        return r

    monkeypatch.setattr(Simulation, "scan", scan)
    ep = run_episode(sc, p := make_planner("straight"), follower_for(p), seed=2)[0]
    monkeypatch.setattr(Simulation, "scan", real_scan)
    T = len(ep.commands)
    assert T > 20 and len(seen) == T and len(ep.plans) >= 1
    path = record_episode(sc, [ep], tmp_path / "ep.mcap")
    msgs = _read(path)
    counts = {k: len(v) for k, v in msgs.items()}
    assert counts == {
        "scan": T + 1,
        "odom": T + 1,
        "/tf": T + 1,
        "cmd_vel": T,
        "cmd_ackermann": T,
        "local_plan": len(ep.plans),
        "goal_pose": 1,
        "/tf_static": 1,
    }
    dt = sc.robot.dt
    log = [m[0] for v in msgs.values() for m in v]
    assert min(log) == 0 and max(log) == round(T * dt * 1e9)
    for k, (log_ns, m) in enumerate(msgs["scan"]):
        assert log_ns == round(k * dt * 1e9)
        assert _sec(m.header.stamp) == pytest.approx(k * dt, abs=1e-9)
        assert m.header.frame_id == "laser"
        if k < T:  # what the planner saw at step k, float32-rounded
            np.testing.assert_array_equal(
                np.array(m.ranges, dtype=np.float32), seen[k].astype(np.float32)
            )
    for k in (0, T // 2, T):
        o = msgs["odom"][k][1]
        x, y, th, v, d = ep.states[k]
        q = o.pose.pose.orientation
        assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
        assert (o.pose.pose.position.x, o.pose.pose.position.y) == (x, y)
        assert math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z) == pytest.approx(th, abs=1e-12)
        assert o.twist.twist.linear.x == v
        tf = msgs["/tf"][k][1].transforms[0]
        assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_link")
        assert tf.transform.translation.x == x
    for k in (0, T - 1):
        log_ns, c = msgs["cmd_ackermann"][k]
        assert log_ns == round(k * dt * 1e9)
        assert (c.twist.linear.x, c.twist.angular.z) == tuple(ep.commands[k])
        tw = msgs["cmd_vel"][k][1]
        v, d = ep.commands[k]
        assert tw.angular.z == pytest.approx(v * math.tan(d) / sc.robot.wheelbase)
    for (_, m), (t, poses) in zip(msgs["local_plan"], ep.plans, strict=True):
        assert _sec(m.header.stamp) == pytest.approx(t, abs=1e-9)
        got = [(p.pose.position.x, p.pose.position.y) for p in m.poses]
        np.testing.assert_array_equal(got, poses[:, :2])
    g = msgs["goal_pose"][0][1].pose.position
    assert (g.x, g.y) == tuple(ep.goal[:2])
    st = msgs["/tf_static"][0][1].transforms[0]
    assert (st.header.frame_id, st.child_frame_id) == ("base_link", "laser")
    assert st.transform.translation.x == sc.robot.center_offset


def test_several_robots_get_prefixed_topics_and_frames(tmp_path):
    sc = resolve_scenario("agents8", 0)
    eps = run_episode(sc, p := make_planner("straight"), follower_for(p), seed=0, max_steps=15)
    msgs = _read(record_episode(sc, eps, tmp_path / "swarm.mcap"))
    for i, ep in enumerate(eps):
        scans = msgs[f"robot{i}/scan"]
        assert len(scans) == len(ep.commands) + 1
        assert scans[0][1].header.frame_id == f"robot{i}/laser"
        assert msgs[f"robot{i}/odom"][0][1].child_frame_id == f"robot{i}/base_link"
    assert len(msgs["/tf_static"][0][1].transforms) == len(eps)


def test_bad_bag_paths_are_refused_before_any_work(tmp_path, monkeypatch):
    with pytest.raises(NavkitError, match="--bag"):
        check_bag(tmp_path / "ep.bag")
    with pytest.raises(NavkitError, match="--bag"):
        check_bag(tmp_path / "no_such_dir" / "ep.mcap")
    import navkit.ros.bag as bag

    real = bag.importlib.util.find_spec
    monkeypatch.setattr(
        bag.importlib.util, "find_spec", lambda n, *a: None if n == "mcap_ros2" else real(n, *a)
    )
    with pytest.raises(NavkitError, match=r"navkit\[record\]"):
        check_bag(tmp_path / "ep.mcap")


def _normalised(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        line = line.split("#")[0].strip()
        if line and "=" not in line.split()[-1]:  # constants are not recorded
            out.append(" ".join(line.split()))
    return out


def test_schemas_match_the_installed_message_definitions():
    # the ros extra's message wheels install their .msg files under <prefix>/share
    share = Path(sys.prefix) / "share"
    if not (share / "sensor_msgs" / "msg" / "LaserScan.msg").exists():
        pytest.skip("the ROS 2 message packages are not installed (navkit[ros])")
    checked = 0
    for name in _DEFS:
        pkg, typ = name.split("/")
        f = share / pkg / "msg" / f"{typ}.msg"
        if not f.exists():
            continue  # tf2_msgs has no wheel
        want = _normalised(f.read_text())
        got = _normalised(_DEFS[name])
        assert got == want, name
        checked += 1
    assert checked >= 10
    assert all(re.fullmatch(r"\w+/\w+", t) for t in RECORDED_TYPES)
