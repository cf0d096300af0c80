"""navkit's simulator as a ROS 2 robot: publishes a :class:`~navkit.sim.Simulation`'s laser
scan, odometry and goal, and steps it with the commands it receives (extra ``navkit[ros]``).

:func:`drive_lockstep` runs one episode in lockstep with a node on the same executor: for
each control period it publishes odometry and a scan stamped with the simulation time, waits
for the command the node sends back, and applies it for one period. Used by the tests (the
node against ``navkit run`` on the same scene) and the benchmark; the same publisher can
drive any other ROS 2 local planner on navkit's scenes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from navkit.ros import convert
from navkit.scenarios import Scenario
from navkit.sim import Simulation


class SimRobotNode(Node):
    """Robot 0 of a scenario's simulation, as ROS topics (``scan``, ``odom``, ``goal_pose``
    out; ``cmd_vel`` Twist or ``cmd_ackermann`` TwistStamped in)."""

    def __init__(
        self,
        scenario: Scenario,
        seed: int | None = None,
        command_type: str = "twist",
        name: str = "navkit_sim",
        **node_kw: Any,
    ) -> None:
        super().__init__(name, **node_kw)
        self.sim = Simulation(scenario, seed=scenario.seed if seed is None else seed)
        self.command_type = command_type
        reliable = QoSProfile(depth=10)
        self.scan_pub = self.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.odom_pub = self.create_publisher(convert.Odometry, "odom", qos_profile_sensor_data)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", reliable)
        if command_type == "twist":
            self.cmd_sub = self.create_subscription(Twist, "cmd_vel", self._on_cmd, reliable)
        else:
            self.cmd_sub = self.create_subscription(
                TwistStamped, "cmd_ackermann", self._on_cmd, reliable
            )
        self.commands: list[tuple[float, float]] = []
        self.receive_times: list[float] = []

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        self.receive_times.append(time.perf_counter())
        last = self.sim.robots[0].state.delta
        self.commands.append(convert.command_of(msg, self.sim.robot_config.wheelbase, last))

    def publish_goal(self) -> None:
        self.goal_pub.publish(convert.pose_msg(self.sim.goals[0], self.sim.time))

    def publish_sensors(self) -> float:
        """Publish odometry and the scan at the current simulation time; returns the wall
        time [s, perf_counter] of the scan's publication."""
        sim = self.sim
        st = sim.robots[0].state
        self.odom_pub.publish(convert.odom_msg(st, sim.robot_config.wheelbase, sim.time))
        msg = convert.scan_msg(
            sim.scan(0),
            sim.laser.angles,
            sim.sensor.max_range,
            sim.time,
            "laser",
            sim.robot_config.dt,
        )
        t = time.perf_counter()
        self.scan_pub.publish(msg)
        return t


FIRST_COMMAND_RESEND = 1.0
"""Wait [s] for the first command before :func:`drive_lockstep` sends the goal and the first
scan again (a node that is still being discovered can drop them)."""


@dataclass
class LockstepResult:
    """Outcome of :func:`drive_lockstep`: ``success``, ``collision_<kind>`` or ``timeout``."""

    outcome: str
    time: float
    """Episode time [s] (steps times the control period)."""
    length: float
    """Driven arc length [m] of base_link, ``sum |v| dt`` (navkit's LEN metric)."""
    steps: int
    latencies: list[float]
    """Wall time [s] from each scan's publication to its command's arrival."""


def drive_lockstep(
    executor: Any, robot: SimRobotNode, wait: float = 10.0, max_steps: int | None = None
) -> LockstepResult:
    """Run robot 0's episode with the node(s) on ``executor`` commanding it (``trigger=scan``)
    until it reaches its goal, collides or times out. ``wait`` [s]: longest wait for one
    command (a node that stops answering raises TimeoutError)."""
    sim = robot.sim
    sc = sim.scenario
    dt = sc.robot.dt
    limit = round(sc.time_limit / dt) if max_steps is None else max_steps
    robot.publish_goal()
    # let the goal arrive before the first scan
    deadline = time.monotonic() + 0.2
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    outcome, length, steps = "timeout", 0.0, 0
    lat = []
    for step in range(limit):
        n = len(robot.commands)
        t_pub = robot.publish_sensors()
        deadline = time.monotonic() + wait
        resend_at = time.monotonic() + FIRST_COMMAND_RESEND
        resent = False
        while len(robot.commands) == n:
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f"no command within {wait} s at t = {sim.time:.2f} s")
            if step == 0 and now > resend_at:
                # Discovery is matched on the publisher's side before the subscriber's, so
                # the first goal or scan of a freshly started node can be dropped: send both
                # again (the robot has not moved, so the node sees the same scene).
                robot.publish_goal()
                t_pub = robot.publish_sensors()
                resend_at = now + FIRST_COMMAND_RESEND
                resent = True
            executor.spin_once(timeout_sec=0.05)
        if resent:
            # answers to the repeated first scan belong to step 0 as well: drop them
            settle = time.monotonic() + FIRST_COMMAND_RESEND
            while time.monotonic() < settle:
                executor.spin_once(timeout_sec=0.05)
            del robot.commands[n + 1 :]
            del robot.receive_times[n + 1 :]
        else:
            lat.append(robot.receive_times[n] - t_pub)
        v, delta = robot.commands[n]
        rep = sim.step([(v, delta)])
        s1 = sim.robots[0].state
        length += abs(s1.v) * dt  # navkit's LEN: driven arc length
        steps += 1
        if rep.collision[0] is not None:
            outcome = "collision_" + rep.collision[0]
            break
        if rep.reached[0]:
            outcome = "success"
            break
    return LockstepResult(outcome, steps * dt, length, steps, lat)
