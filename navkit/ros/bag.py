"""Episodes as ROS 2 bags in MCAP (extra ``navkit[record]``: ``mcap`` and
``mcap-ros2-support``, pure Python, no ROS installation needed).

:func:`record_episode` writes the episodes of one ``navkit run`` (one per robot) as one MCAP
file that Foxglove opens and ``ros2 bag play`` replays. Per robot, at every control step
``k`` (time ``start_time + k * dt``):

============================  ====================================  =====================
topic                         type                                  frame
============================  ====================================  =====================
``scan``                      sensor_msgs/msg/LaserScan             ``laser``
``odom``                      nav_msgs/msg/Odometry                 ``odom`` -> ``base_link``
``cmd_vel``                   geometry_msgs/msg/Twist               (speed, yaw rate)
``cmd_ackermann``             geometry_msgs/msg/TwistStamped        ``base_link`` (speed,
                                                                    front-wheel angle)
``local_plan``                nav_msgs/msg/Path                     ``odom``
``goal_pose``                 geometry_msgs/msg/PoseStamped         ``odom`` (once, at 0)
``/tf``                       tf2_msgs/msg/TFMessage                ``odom`` -> ``base_link``
``/tf_static``                tf2_msgs/msg/TFMessage                ``base_link`` -> ``laser``
============================  ====================================  =====================

States ``0..T`` give ``T + 1`` scans and odometry messages; the ``T`` commands are the ones
the robot applied (after its actuator limits) from step ``k`` to ``k + 1``, stamped at step
``k``; each path handed to the follower is stamped with the time it was planned. With
several robots the topics and frames are prefixed ``robot<i>/`` (the ``odom`` frame, the
world, is shared). The scans are the simulator's own, recomputed by replaying the episode
(:class:`~navkit.sim.Simulation` stepped with the recorded states), so the bag holds what the
planner saw, float32-rounded as LaserScan stores it.
"""

from __future__ import annotations

import importlib.util
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from navkit.config import NavkitError
from navkit.geometry import FloatArray
from navkit.ros import RECORD_INSTALL_HINT
from navkit.scenarios import Scenario
from navkit.sensing import SensorConfig

BAG_SUFFIXES = (".mcap",)

RECORDED_TYPES = (
    "sensor_msgs/LaserScan",
    "nav_msgs/Odometry",
    "geometry_msgs/Twist",
    "geometry_msgs/TwistStamped",
    "nav_msgs/Path",
    "geometry_msgs/PoseStamped",
    "tf2_msgs/TFMessage",
)
"""Message types a bag holds (schema names ``pkg/msg/Type``)."""

# ROS 2 message definitions (Kilted; comments and constants left out), for the bag's schemas.
_DEFS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance",
    "geometry_msgs/Twist": "Vector3  linear\nVector3  angular",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\nTwist twist",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\nTransform transform"
    ),
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\n"
        "float32 angle_increment\nfloat32 time_increment\nfloat32 scan_time\n"
        "float32 range_min\nfloat32 range_max\nfloat32[] ranges\nfloat32[] intensities"
    ),
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist"
    ),
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms",
}


_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)


def _deps(name: str, out: list[str]) -> None:
    pkg = name.split("/")[0]
    for line in _DEFS[name].splitlines():
        t = re.sub(r"\[\d*\]$", "", line.split()[0])
        if t in _PRIMITIVES:
            continue
        full = t if "/" in t else f"{pkg}/{t}"
        if full not in out:
            out.append(full)
            _deps(full, out)


def msgdef(name: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/Type``: its definition, then each type it uses
    (``MSG: pkg/Type`` sections), as ``ros2 bag record`` writes it."""
    deps: list[str] = []
    _deps(name, deps)
    sep = "=" * 80
    parts = [_DEFS[name]] + [f"{sep}\nMSG: {d}\n{_DEFS[d]}" for d in deps]
    return "\n".join(parts) + "\n"


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _quat(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * theta), "w": math.cos(0.5 * theta)}


def _pose(p: FloatArray) -> dict[str, Any]:
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": 0.0},
        "orientation": _quat(float(p[2])),
    }


def _pose_stamped(p: FloatArray, t: float, frame: str) -> dict[str, Any]:
    return {"header": {"stamp": _stamp(t), "frame_id": frame}, "pose": _pose(p)}


def _transform(
    t: float, parent: str, child: str, x: float, y: float, theta: float
) -> dict[str, Any]:
    return {
        "header": {"stamp": _stamp(t), "frame_id": parent},
        "child_frame_id": child,
        "transform": {"translation": {"x": x, "y": y, "z": 0.0}, "rotation": _quat(theta)},
    }


def _replay_scans(
    scenario: Scenario, episodes: Sequence[Any], sensor: SensorConfig
) -> list[FloatArray]:
    """Per robot, the laser ranges (T_i + 1, B) at each recorded state: the simulation
    stepped with the recorded commands, each robot put at its recorded state before it is
    scanned, so agents and other robots are where they were when the planner looked."""
    from navkit.robot import RobotState
    from navkit.sim import Simulation

    sim = Simulation(scenario, sensor, episodes[0].seed)
    n = len(sim.robots)
    if len(episodes) != n:
        raise NavkitError(f"record_episode: {len(episodes)} episodes for {n} robots")
    lengths = [len(ep.commands) for ep in episodes]
    scans: list[list[FloatArray]] = [[] for _ in range(n)]
    for k in range(max(lengths) + 1):
        for i, ep in enumerate(episodes):
            if k <= lengths[i]:
                x, y, th, v, d = (float(c) for c in ep.states[k])
                sim.robots[i].state = RobotState(x, y, th, v, d)
            # as in the run: a robot leaves the world after its last step
            sim.active[i] = k < lengths[i]
        for i in range(n):
            if k <= lengths[i]:
                scans[i].append(sim.scan(i))
        if k < max(lengths):
            cmds: list[tuple[float, float] | None] = [
                (float(ep.commands[k][0]), float(ep.commands[k][1])) if k < lengths[i] else None
                for i, ep in enumerate(episodes)
            ]
            sim.step(cmds)
    return [np.array(s) for s in scans]


def check_bag(path: str | Path, flag: str = "--bag") -> Path:
    """Check a bag's output path and that the writer is installed, before any episode runs
    (one line naming ``flag`` otherwise)."""
    from navkit.io import check_output_file

    out = check_output_file(path, flag, BAG_SUFFIXES)
    if importlib.util.find_spec("mcap_ros2") is None:
        raise NavkitError(f"{flag} needs the mcap packages: {RECORD_INSTALL_HINT}")
    return out


def record_episode(
    scenario: Scenario,
    episodes: Sequence[Any],
    path: str | Path,
    sensor: SensorConfig | None = None,
    start_time: float = 0.0,
) -> Path:
    """Write ``episodes`` (one per robot of ``scenario``, as :func:`navkit.sim.run_episode`
    returns them) as an MCAP ROS 2 bag at ``path`` (``.mcap``); ``start_time`` [s] is the
    stamp of step 0. Returns the path."""
    out = check_bag(path)
    from mcap_ros2.writer import Writer

    sensor = sensor or SensorConfig()
    scans = _replay_scans(scenario, episodes, sensor)
    robot = scenario.robot
    dt = robot.dt
    angles = sensor.beam_angles
    multi = len(episodes) > 1
    with open(out, "wb") as f:
        w = Writer(f)
        schemas = {
            name: w.register_msgdef(name.replace("/", "/msg/"), msgdef(name))
            for name in RECORDED_TYPES
        }

        def put(topic: str, kind: str, msg: dict[str, Any], t: float) -> None:
            ns = round(t * 1e9)
            w.write_message(topic, schemas[kind], msg, log_time=ns, publish_time=ns)

        static = []
        for i in range(len(episodes)):
            pre = f"robot{i}/" if multi else ""
            static.append(
                _transform(
                    start_time, pre + "base_link", pre + "laser", robot.center_offset, 0.0, 0.0
                )
            )
        put("/tf_static", "tf2_msgs/TFMessage", {"transforms": static}, start_time)
        for i, ep in enumerate(episodes):
            pre = f"robot{i}/" if multi else ""
            put(
                pre + "goal_pose",
                "geometry_msgs/PoseStamped",
                _pose_stamped(ep.goal, start_time, "odom"),
                start_time,
            )
        events: list[tuple[float, int, str, str, dict[str, Any]]] = []
        for i, ep in enumerate(episodes):
            pre = f"robot{i}/" if multi else ""
            base, laser = pre + "base_link", pre + "laser"
            for k, (x, y, th, v, d) in enumerate(ep.states):
                t = start_time + k * dt
                yaw_rate = float(v * math.tan(d) / robot.wheelbase)
                events.append(
                    (
                        t,
                        0,
                        pre + "odom",
                        "nav_msgs/Odometry",
                        {
                            "header": {"stamp": _stamp(t), "frame_id": "odom"},
                            "child_frame_id": base,
                            "pose": {"pose": _pose(np.array([x, y, th]))},
                            "twist": {
                                "twist": {"linear": {"x": float(v)}, "angular": {"z": yaw_rate}}
                            },
                        },
                    )
                )
                events.append(
                    (
                        t,
                        1,
                        "/tf",
                        "tf2_msgs/TFMessage",
                        {
                            "transforms": [
                                _transform(t, "odom", base, float(x), float(y), float(th))
                            ]
                        },
                    )
                )
                events.append(
                    (
                        t,
                        2,
                        pre + "scan",
                        "sensor_msgs/LaserScan",
                        {
                            "header": {"stamp": _stamp(t), "frame_id": laser},
                            "angle_min": float(angles[0]),
                            "angle_max": float(angles[-1]),
                            "angle_increment": float((angles[-1] - angles[0]) / (len(angles) - 1)),
                            "time_increment": 0.0,
                            "scan_time": dt,
                            "range_min": 0.0,
                            "range_max": float(sensor.max_range),
                            "ranges": [float(r) for r in scans[i][k]],
                            "intensities": [],
                        },
                    )
                )
            for k, (v, d) in enumerate(ep.commands):
                t = start_time + k * dt
                events.append(
                    (
                        t,
                        4,
                        pre + "cmd_vel",
                        "geometry_msgs/Twist",
                        {
                            "linear": {"x": float(v)},
                            "angular": {"z": float(v * math.tan(d) / robot.wheelbase)},
                        },
                    )
                )
                events.append(
                    (
                        t,
                        5,
                        pre + "cmd_ackermann",
                        "geometry_msgs/TwistStamped",
                        {
                            "header": {"stamp": _stamp(t), "frame_id": base},
                            "twist": {"linear": {"x": float(v)}, "angular": {"z": float(d)}},
                        },
                    )
                )
            for tp, poses in ep.plans:
                t = start_time + tp
                events.append(
                    (
                        t,
                        3,
                        pre + "local_plan",
                        "nav_msgs/Path",
                        {
                            "header": {"stamp": _stamp(t), "frame_id": "odom"},
                            "poses": [_pose_stamped(p, t, "odom") for p in poses],
                        },
                    )
                )
        events.sort(key=lambda e: (round(e[0] * 1e9), e[1]))
        for t, _, topic, kind, msg in events:
            put(topic, kind, msg, t)
        w.add_metadata(
            "navkit",
            {
                "scenario": scenario.name,
                "family": scenario.family,
                "seed": str(episodes[0].seed),
                "planner": str(episodes[0].planner),
                "follower": str(episodes[0].follower),
                "outcomes": ",".join(ep.outcome.value for ep in episodes),
                "dt": repr(dt),
            },
        )
        w.finish()
    return out
