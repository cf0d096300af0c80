"""OMPL planner: validity of returned paths, curvature, NO_PATH cases, determinism, loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from navkit.planners.global_route import FootprintGrid, footprint_discs, rect_discs
from navkit.planners.ompl_planner import OmplConfig, OmplPlanner, planning_radius, solve

from navkit.config import ConfigError
from navkit.geometry import box_clearance
from navkit.planning import AgentObservation, PathPlan, PlannerContext, PlanStatus
from navkit.robot import RobotConfig, footprint_box
from navkit.scenarios import RobotSpec, Scenario, make_scenario
from navkit.sim import Simulation, run_episode

pytest.importorskip("ompl")

ROBOT = RobotConfig()


def _grid(sc: Scenario, margin: float = 0.05) -> FootprintGrid:
    offs, r = footprint_discs(sc.robot, 3)
    return FootprintGrid(
        (0.0, 0.0, *sc.arena), sc.circles_array, sc.rects_array, offs, r, margin, 0.02
    )


def _problem(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    return np.array(sc.robots[0].start), np.array(sc.robots[0].goal)


def test_footprint_discs_cover_the_box() -> None:
    offs, r = footprint_discs(ROBOT, 3)
    rng = np.random.default_rng(0)
    # Points of the box (robot frame, rear axle at the origin) all lie in some disc.
    px = rng.uniform(-ROBOT.rear_overhang, ROBOT.length - ROBOT.rear_overhang, 2000)
    py = rng.uniform(-ROBOT.width / 2, ROBOT.width / 2, 2000)
    inside = (np.hypot(px[:, None] - offs[None], py[:, None]) <= r + 1e-12).any(axis=1)
    assert inside.all()
    assert r == pytest.approx(math.hypot(0.05, 0.1))


def test_rect_discs_cover_the_box() -> None:
    rect = np.array([[2.0, 3.0, 0.8, 0.3, 0.7]])
    discs = rect_discs(rect, 0.15)
    rng = np.random.default_rng(1)
    u = rng.uniform(-0.4, 0.4, 3000)
    w = rng.uniform(-0.15, 0.15, 3000)
    c, s = math.cos(0.7), math.sin(0.7)
    pts = np.column_stack((2.0 + c * u - s * w, 3.0 + s * u + c * w))
    d = np.hypot(pts[:, None, 0] - discs[None, :, 0], pts[:, None, 1] - discs[None, :, 1])
    assert (d <= discs[None, :, 2] + 1e-12).any(axis=1).all()
    assert discs[0, 2] <= 0.15 / math.sqrt(2) + 1e-12


def test_grid_lookup_is_conservative() -> None:
    """A pose the grid calls valid has true disc clearance >= margin (exact geometry)."""
    sc = make_scenario("static16", 2)
    g = _grid(sc)
    offs, r = footprint_discs(sc.robot, 3)
    rng = np.random.default_rng(2)
    poses = np.column_stack((rng.uniform(0, 10, (20000, 2)), rng.uniform(-np.pi, np.pi, 20000)))
    ok = g.valid_poses(poses)
    assert 0.3 < ok.mean() < 0.95
    circles = np.concatenate((sc.circles_array, rect_discs(sc.rects_array, 0.05)))
    for p in poses[ok][:3000]:
        for o in offs:
            cx, cy = p[0] + o * math.cos(p[2]), p[1] + o * math.sin(p[2])
            # Walls and discs (boxes covered finely: their cover only over-approximates).
            assert min(cx, cy, 10 - cx, 10 - cy) > r + 0.05
        box = footprint_box(sc.robot, *p)
        assert min(box_clearance(box, sc.circles_array, sc.rects_array)) > 0.05
    assert len(circles) > 0


def test_static16_success_rate_and_path_validity() -> None:
    """100 seeded static-16 problems: >= 95 % solved within the budget; every output pose
    is valid on the tight grid, keeps the margin (less what can be lost between two states
    checked ``motion_step`` apart) away from the start and goal, and no path is sharper
    than the planning radius."""
    cfg = OmplConfig(improve_iterations=0)
    radius = planning_radius(cfg, ROBOT)
    solved = 0
    for seed in range(100):
        sc = make_scenario("static16", seed)
        g = _grid(sc, cfg.margin)
        start, goal = _problem(sc)
        res = solve(g, start, goal[:2], radius, cfg, seed)
        if res.status is not PlanStatus.OK:
            assert res.status is PlanStatus.NO_PATH
            continue
        solved += 1
        poses = res.poses
        assert poses is not None
        assert np.allclose(poses[0, :2], start[:2]) and np.allclose(poses[-1, :2], goal[:2])
        near = (
            np.minimum(
                np.hypot(*(poses[:, :2] - start[:2]).T), np.hypot(*(poses[:, :2] - goal[:2]).T)
            )
            < cfg.relax_radius
        )
        assert g.valid_poses(poses, tight=True).all()
        assert g.valid_poses(poses[~near]).mean() > 0.98
        # Between checked states a disc centre moves at most step/2 (1 + |o|/R).
        loss = 0.5 * cfg.motion_step * (1 + 0.2 / radius)
        for p in poses[~near]:
            box = footprint_box(sc.robot, *p)
            c = min(box_clearance(box, sc.circles_array, sc.rects_array))
            assert c > cfg.margin - loss
            assert min(p[0], p[1], 10 - p[0], 10 - p[1]) > 0.0
        ds = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        dth = np.abs((np.diff(poses[:, 2]) + np.pi) % (2 * np.pi) - np.pi)
        assert (dth / np.maximum(ds, 1e-9))[ds > 1e-6].max() <= 1.0 / radius * 1.02
        assert radius >= ROBOT.min_turning_radius
    assert solved >= 95


def test_enclosed_goal_is_no_path() -> None:
    ring = tuple(
        (5.0 + 0.9 * math.cos(a), 5.0 + 0.9 * math.sin(a), 0.3)
        for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)
    )
    sc = Scenario(robots=(RobotSpec((1.5, 1.5, 0.0), (5.0, 5.0, 0.0)),), circles=ring)
    cfg = OmplConfig(max_iterations=3000)
    res = solve(_grid(sc), *_problem_xy(sc), planning_radius(cfg, ROBOT), cfg, 0)
    assert res.status is PlanStatus.NO_PATH
    assert res.info["reason"] == "no_solution"
    assert res.info["polls"] >= cfg.max_iterations or res.info["budget_hit"]


def _problem_xy(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    s, g = _problem(sc)
    return s, g[:2]


def test_always_invalid_world_returns_at_once() -> None:
    sc = Scenario(robots=(RobotSpec((1.5, 1.5, 0.0), (8.0, 8.0, 0.0)),))
    g = _grid(sc)
    g.set_agents(np.array([[5.0, 5.0]]), np.array([20.0]))  # one disc covering everything
    cfg = OmplConfig()
    res = solve(g, *_problem_xy(sc), planning_radius(cfg, ROBOT), cfg, 0)
    assert res.status is PlanStatus.NO_PATH
    assert res.info["reason"] == "invalid_start"


def test_budget_caps_an_unsolvable_search() -> None:
    """Only the start's neighbourhood is free: the search runs into the wall-clock budget
    (iteration cap set out of reach) and still returns NO_PATH."""
    sc = Scenario(robots=(RobotSpec((1.5, 1.5, 0.0), (8.0, 8.0, 0.0)),))
    g = _grid(sc)
    ring = [(1.5 + 0.7 * math.cos(a), 1.5 + 0.7 * math.sin(a)) for a in np.linspace(0, 6.3, 40)]
    g.set_agents(np.array(ring), np.full(len(ring), 0.15))
    cfg = OmplConfig(max_iterations=10**9, time_budget=0.2)
    res = solve(g, *_problem_xy(sc), planning_radius(cfg, ROBOT), cfg, 0)
    assert res.status is PlanStatus.NO_PATH
    assert res.info["budget_hit"]


def test_same_seed_same_path_other_seed_other_path() -> None:
    sc = make_scenario("static16", 7)
    g = _grid(sc)
    cfg = OmplConfig()
    r = planning_radius(cfg, ROBOT)
    a = solve(g, *_problem_xy(sc), r, cfg, 11)
    b = solve(g, *_problem_xy(sc), r, cfg, 12)
    c = solve(g, *_problem_xy(sc), r, cfg, 11)
    assert a.poses is not None and b.poses is not None and c.poses is not None
    assert np.array_equal(a.poses, c.poses)
    assert a.poses.shape != b.poses.shape or not np.array_equal(a.poses, b.poses)


@pytest.mark.parametrize("name", ["rrtstar", "informed_rrtstar", "bitstar"])
def test_each_planner_solves_a_simple_scene(name: str) -> None:
    sc = make_scenario("static4", 1)
    cfg = OmplConfig(planner=name, improve_iterations=20)
    res = solve(_grid(sc), *_problem_xy(sc), planning_radius(cfg, ROBOT), cfg, 0)
    assert res.status is PlanStatus.OK
    assert res.info["planner"] == name


def test_replans_when_an_agent_blocks_the_path() -> None:
    sc = make_scenario("empty", 0)
    p = OmplPlanner()
    p.reset(PlannerContext(sc, sc.robot, 0, 0))
    sim = Simulation(sc, seed=0)
    obs = sim.observe(0)
    res = p.plan(obs)
    assert res.status is PlanStatus.OK and isinstance(res.plan, PathPlan)
    from navkit.paths import TrackedPath

    tp = TrackedPath(res.plan)
    obs = sim.observe(0, path=tp)
    assert not p.wants_replan(obs)
    mid = res.plan.poses[len(res.plan.poses) // 4]
    obs.agents = AgentObservation(mid[None, :2], np.zeros((1, 2)), np.array([0.25]), ("p",))
    assert p.wants_replan(obs)
    res2 = p.plan(obs)
    assert res2.status is PlanStatus.OK and isinstance(res2.plan, PathPlan)
    d = np.hypot(*(res2.plan.poses[:, :2] - mid[:2]).T)
    assert d.min() > 0.25 + footprint_discs(sc.robot)[1]


def test_agent_horizon_blocks_the_agents_track() -> None:
    """An agent 1 m beside the path walking onto it: invisible at its current disc, a replan
    with ``agent_horizon`` (its track over 3 s crosses the path), and the new path keeps the
    agent margin from every point of the track."""
    sc = make_scenario("empty", 0)
    sim = Simulation(sc, seed=0)
    plans = {}
    for h in (0.0, 3.0):
        p = OmplPlanner(agent_horizon=h)
        p.reset(PlannerContext(sc, sc.robot, 0, 0))
        plans[h] = p
        res = p.plan(sim.observe(0))
        assert res.status is PlanStatus.OK and isinstance(res.plan, PathPlan)
    from navkit.paths import TrackedPath

    poses = res.plan.poses
    mid = poses[len(poses) // 3]
    normal = np.array([-math.sin(mid[2]), math.cos(mid[2])])
    start = mid[:2] + 1.0 * normal
    vel = -0.5 * normal
    obs = sim.observe(0, path=TrackedPath(res.plan))
    obs.agents = AgentObservation(start[None], vel[None], np.array([0.2]), ("p",))
    centres, radii = plans[3.0]._agent_discs(obs)
    along = (centres - start) @ -normal
    assert along.min() == pytest.approx(0.0) and along.max() == pytest.approx(1.5)
    assert np.diff(np.sort(along)).max() <= 0.2 + 1e-9
    assert np.allclose(radii, 0.2)
    assert not plans[0.0].wants_replan(obs)
    assert plans[3.0].wants_replan(obs)
    res2 = plans[3.0].plan(obs)
    assert res2.status is PlanStatus.OK and isinstance(res2.plan, PathPlan)
    offs, r = footprint_discs(sc.robot, 3)
    pts = res2.plan.poses
    for o in offs:
        c = pts[:, :2] + o * np.column_stack((np.cos(pts[:, 2]), np.sin(pts[:, 2])))
        d = np.hypot(c[:, None, 0] - centres[None, :, 0], c[:, None, 1] - centres[None, :, 1])
        near = np.hypot(*(c - pts[0, :2]).T) > 0.3  # the relaxed start
        assert (d[near] > 0.2 + r + 0.15 - 0.02).all()
    with pytest.raises(ConfigError, match="agent_horizon"):
        OmplPlanner(agent_horizon=-1.0)
    with pytest.raises(ConfigError, match="agent_horizon"):
        OmplPlanner(agent_horizon=math.inf)


def test_reeds_shepp_needs_a_reversing_robot() -> None:
    sc = make_scenario("empty", 0)
    p = OmplPlanner(space="reeds_shepp")
    with pytest.raises(ConfigError, match="forward-only"):
        p.reset(PlannerContext(sc, sc.robot, 0, 0))
    with pytest.raises(ConfigError, match="planner"):
        OmplPlanner(planner="prm")


@pytest.mark.parametrize("follower", ["pure_pursuit", "mpc"])
def test_closed_loop_static16(follower: str) -> None:
    from navkit.followers.mpc import MpcFollower
    from navkit.followers.pure_pursuit import PurePursuit

    f = PurePursuit() if follower == "pure_pursuit" else MpcFollower()
    # Five seeds with pure pursuit (>= 4 must arrive), three with the slower MPC (all must;
    # both arrived in 100 of 100 static-16 episodes when measured).
    seeds = range(5) if follower == "pure_pursuit" else range(3)
    results = []
    for seed in seeds:
        sc = make_scenario("static16", seed)
        ep = run_episode(sc, OmplPlanner(), f, seed=seed, record_scene=False)[0]
        assert not ep.outcome.is_collision, (seed, ep.outcome)
        results.append(ep.success)
    assert sum(results) >= len(results) - (1 if follower == "pure_pursuit" else 0), results


def test_contract_checker() -> None:
    from navkit.check import check_planner

    check_planner(OmplPlanner())
