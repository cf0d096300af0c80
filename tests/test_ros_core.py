"""The ROS node's core without ROS: observations built from scan and odometry data, and
episodes driven through it equal to ``navkit run`` (runs everywhere; the ROS transport is
tested in test_ros_node.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit.config import ConfigError
from navkit.metrics import episode_metrics
from navkit.registry import follower_for, make_planner
from navkit.ros.core import (
    NavCore,
    NodeConfig,
    ParameterError,
    Scan,
    coerce_parameter,
    parameter_defaults,
)
from navkit.scenarios import resolve_scenario
from navkit.sim import Simulation, run_episode


def _scan_of(sim: Simulation, f32: bool = True) -> Scan:
    """The simulator's scan as a LaserScan carries it (float32 ranges and angles)."""
    a = sim.laser.angles
    r = sim.scan(0)
    if f32:
        r = r.astype(np.float32).astype(float)
    return Scan(
        r,
        float(np.float32(a[0])),
        float(np.float32((a[-1] - a[0]) / (len(a) - 1))),
        0.0,
        float(np.float32(sim.sensor.max_range)),
        sim.time,
    )


def _feed(core: NavCore, sim: Simulation) -> None:
    s = sim.robots[0].state
    wb = sim.robot_config.wheelbase
    core.set_odom(s.x, s.y, s.theta, s.v, s.v * math.tan(s.delta) / wb, sim.time)
    core.set_scan(_scan_of(sim))


def drive(scenario, config: NodeConfig) -> tuple[str, float, float, Simulation]:
    """Robot 0's episode with commands from the core: (outcome, time [s], length [m], sim)."""
    sim = Simulation(scenario, seed=scenario.seed)
    core = NavCore(config)
    core.set_goal(np.array(scenario.robots[0].goal))
    dt = scenario.robot.dt
    outcome, length, steps = "timeout", 0.0, 0
    for _ in range(round(scenario.time_limit / dt)):
        _feed(core, sim)
        out = core.step(sim.time)
        assert out is not None and out.status != "error", out
        rep = sim.step([(out.v, out.delta)])
        s1 = sim.robots[0].state
        length += abs(s1.v) * dt  # navkit's LEN: driven arc length
        steps += 1
        if rep.collision[0]:
            outcome = "collision_" + rep.collision[0]
            break
        if rep.reached[0]:
            outcome = "success"
            break
    return outcome, steps * dt, length, sim


def test_costmap_from_a_scan_message_equals_the_simulators():
    sc = resolve_scenario("static16", 3)
    sim = Simulation(sc, seed=sc.seed)
    core = NavCore(NodeConfig())
    for _ in range(3):
        _feed(core, sim)
        want = sim.observe(0, costmap=True).costmap
        assert want is not None and (want == 255).sum() > 20  # the scene has returns
        np.testing.assert_array_equal(core.costmap(), want)
        sim.step([(0.5, 0.3)])


def test_straight_through_the_core_equals_navkit_run():
    # Same inputs (the straight planner and pure pursuit read only pose, speed and goal): the
    # same episode to rounding, step for step.
    for family, seed in (("static4", 0), ("empty", 0)):
        sc = resolve_scenario(family, seed)
        ep = run_episode(sc, p := make_planner("straight"), follower_for(p), seed=seed)[0]
        m = episode_metrics(ep)
        outcome, t, length, sim = drive(sc, NodeConfig(planner="straight", trigger="scan"))
        assert outcome == m["outcome"] == "success"
        assert t == pytest.approx(m["time"], abs=1e-9)
        assert length == pytest.approx(m["length"], abs=1e-6)
        np.testing.assert_allclose(sim.robots[0].state.pose, ep.states[-1, :3], atol=1e-9)


def test_pathrl_through_the_core_matches_navkit_run():
    # PathRL's costmap is the simulator's bit for bit; what differs is the obstacle set of its
    # safety interruption (laser returns instead of the true shapes, none behind the robot).
    # On static16 seed 1 the episode is the same to 1 mm.
    sc = resolve_scenario("static16", 1)
    m = episode_metrics(run_episode(sc, p := make_planner("pathrl"), follower_for(p), seed=1)[0])
    outcome, t, length, _ = drive(sc, NodeConfig(planner="pathrl", trigger="scan"))
    assert outcome == m["outcome"] == "success"
    assert t == pytest.approx(m["time"], abs=1e-9)
    assert length == pytest.approx(m["length"], abs=1e-3)


def test_laser_offset_moves_the_returns():
    # one return 1.0 m straight ahead of a laser mounted 0.12 m ahead of and 0.07 m left of
    # the footprint centre lands in the cell of (1.12, 0.07)
    cfg = NodeConfig(laser_x=0.12, laser_y=0.07)
    core = NavCore(cfg)
    n = 181
    r = np.full(n, np.inf)
    r[90] = 1.0
    core.set_scan(Scan(r, -math.pi / 2, math.pi / (n - 1), 0.05, 10.0, 0.0))
    img = core.costmap()
    rows, cols = np.nonzero(img == 255)
    assert list(zip(rows, cols, strict=True)) == [core.renderer.cell_of(1.12, 0.07)]
    # in the odometry frame (robot at (1, 2) facing +y) it is (0.93, 2 + offset + 1.12): the
    # obstacle point is the centre of its 5 cm cell
    core.set_odom(1.0, 2.0, math.pi / 2, 0.0, 0.0, 0.0)
    y = 2.0 + core.robot.center_offset + 1.12
    np.testing.assert_allclose(core.obstacle_points(), [[0.925, 3.225, 0.0]])
    assert abs(y - 3.225) < 0.025


def test_bad_returns_count_as_no_return():
    core = NavCore(NodeConfig(max_range=4.0))
    r = np.array([np.nan, np.inf, -np.inf, 0.01, 2.0, 5.0, 4.0, 1.0])
    core.set_scan(Scan(r, -0.7, 0.2, 0.05, 4.5, 0.0))
    core.set_odom(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    obs = core.observe(0.0, True, None)
    np.testing.assert_array_equal(obs.laser, [4, 4, 4, 4, 2.0, 4, 4, 1.0])
    assert len(obs.circles) == 2  # the 2.0 m and 1.0 m returns
    assert np.isfinite(obs.laser).all()


def test_a_scan_of_other_beams_after_navkits_uses_its_own_angles():
    # the beam angles are kept while the scan's geometry stays; another laser's scan (here
    # 8 beams from -0.7 rad) after a navkit-shaped one is drawn from its own angles, and
    # one obstacle per distinct cell (each return in its own 5 cm cell here)
    core = NavCore(NodeConfig())
    core.set_odom(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    nav = core.sensor.beam_angles
    core.set_scan(Scan(np.full(len(nav), 2.0), float(nav[0]), float(nav[1] - nav[0]), 0, 4, 0))
    np.testing.assert_array_equal(core.observe(0.0, False, None).laser_angles, nav)
    r = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    core.set_scan(Scan(r, -0.7, 0.2, 0.0, 4.0, 0.1))
    obs = core.observe(0.1, False, None)
    np.testing.assert_allclose(obs.laser_angles, -0.7 + 0.2 * np.arange(8))
    off = core.robot.center_offset
    a = -0.7 + 0.2 * np.arange(8)
    cells = np.floor(np.c_[off + np.cos(a), np.sin(a)] / 0.05)
    want = (np.unique(cells, axis=0) + 0.5) * 0.05
    got = obs.circles[np.lexsort(obs.circles[:, 1::-1].T), :2]
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert len(obs.circles) == 8


def test_steering_is_estimated_from_the_yaw_rate_and_held_at_standstill():
    core = NavCore(NodeConfig())
    wb = core.robot.wheelbase
    core.set_odom(0, 0, 0, 0.4, 0.4 * math.tan(0.3) / wb, 0.0)
    assert core.state.delta == pytest.approx(0.3, abs=1e-12)
    core.set_odom(0, 0, 0, 0.0, 0.0, 0.1)
    assert core.state.delta == pytest.approx(0.3, abs=1e-12)
    core.set_odom(0, 0, 0, 0.2, 10.0, 0.2)  # beyond the steering limit: clipped
    assert core.state.delta == core.robot.max_steer


def test_reached_goal_stops_once_then_waits_for_the_next():
    core = NavCore(NodeConfig(planner="straight"))
    core.set_odom(1.0, 1.0, 0.0, 0.3, 0.0, 0.0)
    core.set_scan(Scan(np.full(180, 9.0), -math.pi / 2, math.pi / 179, 0.0, 4.0, 0.0))
    assert core.step(0.0) is None  # no goal yet
    core.set_goal(np.array([1.1, 1.0, 0.0]))
    out = core.step(0.0)
    assert out is not None and (out.status, out.v) == ("reached", 0.0)
    assert core.step(0.1) is None
    core.set_goal(np.array([3.0, 1.0, 0.0]))
    out = core.step(0.2)
    assert out is not None and out.status == "drive" and out.v > 0 and out.path is not None


def test_stale_data_brakes_with_a_timer():
    core = NavCore(NodeConfig(planner="straight", scan_timeout=0.3))
    core.set_odom(1.0, 1.0, 0.0, 0.3, 0.0, 0.0)
    core.set_scan(Scan(np.full(180, 9.0), -math.pi / 2, math.pi / 179, 0.0, 4.0, 0.0))
    core.set_goal(np.array([4.0, 1.0, 0.0]))
    out = core.step(0.1)
    assert out is not None and out.status == "drive"
    out = core.step(0.5)
    assert out is not None and (out.status, out.v) == ("brake", 0.0)


def test_route_subgoal_is_navkits_lookahead_rule():
    core = NavCore(NodeConfig(planner="straight", route_lookahead=0.5))
    scan = Scan(np.full(180, 9.0), -math.pi / 2, math.pi / 179, 0.0, 4.0, 0.0)
    core.set_scan(scan)
    core.set_odom(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    core.set_goal(np.array([2.0, 2.0, 1.0]), np.array([[2.0, 0.0, 0.0]]))  # an L: east, north
    out = core.step(0.0)
    np.testing.assert_allclose(core.goal_array[:2], [0.5, 0.0])  # 0.5 m along the route
    assert out is not None and out.path is not None  # straight to the sub-goal
    np.testing.assert_allclose(out.path[-1, :2], [0.5, 0.0], atol=1e-9)
    core.set_odom(1.8, 0.1, 0.0, 0.3, 0.0, 0.1)
    core.step(0.1)
    np.testing.assert_allclose(core.goal_array[:2], [2.0, 0.3], atol=1e-9)  # round the corner
    core.set_odom(2.0, 1.7, 1.5, 0.3, 0.0, 0.2)
    core.step(0.2)
    np.testing.assert_array_equal(core.goal_array, [2.0, 2.0, 1.0])  # the goal at the end


def test_parameters_of_the_wrong_type_are_refused_in_one_line():
    d = parameter_defaults()
    assert coerce_parameter("control_rate", 20, d["control_rate"]) == 20.0
    for name, bad in (("control_rate", "fast"), ("costmap_size", 8.5), ("planner", 3)):
        with pytest.raises(ParameterError) as e:
            coerce_parameter(name, bad, d[name])
        assert "\n" not in str(e.value) and name in str(e.value)
    with pytest.raises(ConfigError, match="control_rate"):
        NodeConfig(control_rate=-1.0)
    with pytest.raises(ConfigError, match="command_type"):
        NodeConfig(command_type="ackermann")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="wheelbase"):
        NodeConfig(robot_wheelbase=0.0)


def test_route_on_a_shipped_map_reaches_the_goal_as_navkit_run():
    # hall: the simulator's global route handed to the node as a route (a nav_msgs/Path);
    # without the map the node skips the sight pull-back and re-planning of the sub-goal rule,
    # so the episode may differ slightly: same outcome, time within 5 %
    sc = resolve_scenario("hall", 0)
    m = episode_metrics(run_episode(sc, p := make_planner("straight"), follower_for(p), seed=0)[0])
    sim = Simulation(sc, seed=0)
    tracker = sim.trackers[0]
    assert tracker is not None and tracker.route is not None
    core = NavCore(NodeConfig(planner="straight", trigger="scan"))
    core.set_goal(np.array(sc.robots[0].goal), tracker.route.poses[:-1])
    outcome, steps = "timeout", 0
    for _ in range(round(sc.time_limit / sc.robot.dt)):
        _feed(core, sim)
        out = core.step(sim.time)
        assert out is not None and out.status != "error", out
        rep = sim.step([(out.v, out.delta)])
        steps += 1
        if rep.collision[0] or rep.reached[0]:
            outcome = "success" if rep.reached[0] else "collision_" + rep.collision[0]
            break
    assert outcome == m["outcome"] == "success"
    assert steps * sc.robot.dt == pytest.approx(m["time"], rel=0.05)
