"""The pathrl planner's path shield (navkit.learned.shield): geometry, choice, behaviour."""

from __future__ import annotations

import math

import numpy as np
import pytest
from navkit.learned import shield

from navkit.config import ConfigError
from navkit.planning import PlannerContext
from navkit.registry import follower_for
from navkit.scenarios import RobotSpec, Scenario
from navkit.sim import Simulation, run_episode


def test_arc_extension_lies_on_its_circle_with_the_arc_heading() -> None:
    kappa, length = 2.0, 0.5
    pose = np.array([1.0, 2.0, 0.3])
    ext = shield.arc_extensions(pose[None], np.array([kappa]), length, 10)[0]
    # centre of the circle: left of the heading by 1/kappa
    cx, cy = 1.0 - math.sin(0.3) / kappa, 2.0 + math.cos(0.3) / kappa
    assert np.hypot(ext[:, 0] - cx, ext[:, 1] - cy) == pytest.approx(np.full(10, 1 / kappa))
    s = length * np.arange(1, 11) / 10
    assert ext[:, 2] == pytest.approx(0.3 + kappa * s)
    straight = shield.arc_extensions(pose[None], np.array([0.0]), length, 5)[0]
    assert straight[-1, :2] == pytest.approx([1.0 + 0.5 * math.cos(0.3), 2.0 + 0.5 * math.sin(0.3)])
    assert straight[:, 2] == pytest.approx(np.full(5, 0.3))


def test_choose_takes_the_best_clear_candidate_else_the_clearest() -> None:
    q = np.array([5.0, 9.0, 7.0, 6.0])
    clear = np.array([0.2, 0.05, 0.3, 0.0])
    assert shield.choose(q, clear, margin=0.1) == 2  # 9 is not clear
    assert shield.choose(q, clear, margin=0.5) == 2  # none clear: the clearest
    assert shield.choose(q, np.array([0.0, 0.01, 0.0, 0.02]), margin=0.1) == 3


def test_candidates_are_in_the_action_cube() -> None:
    g = shield.grid_actions()
    assert g.shape == (27, 3) and len({tuple(r) for r in g}) == 27
    rng = np.random.default_rng(0)
    a = shield.sample_actions(np.array([3.0, -3.0, 0.0]), np.zeros(3), 500, rng)
    assert a.shape == (500, 3) and np.all(np.abs(a) < 1.0)
    assert a[:, 0].mean() > 0.9 and a[:, 1].mean() < -0.9 and abs(a[:, 2].mean()) < 0.1


def _ahead(obstacle_x: float | None) -> Scenario:
    circles = ((obstacle_x, 5.0, 0.1),) if obstacle_x is not None else ()
    return Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), circles=circles)


def _planner(**options: str):  # type: ignore[no-untyped-def]
    from navkit.learned.pathrl_planner import PathRLPlanner

    return PathRLPlanner(**options)


def test_path_clearance_of_a_straight_path_is_the_gap_ahead() -> None:
    p = _planner(shield="true", shield_horizon="0.3")
    sc = _ahead(2.5)
    p.reset(PlannerContext(sc, sc.robot))
    obs = Simulation(sc).observe(0, costmap=True)
    x = np.linspace(1.0, 1.7, 8)
    poses = np.stack([x, np.full(8, 5.0), np.zeros(8)], axis=1)
    r = sc.robot
    front = 1.7 + r.center_offset + 0.5 * r.length
    assert p.path_clearance(poses, obs) == pytest.approx(2.5 - 0.1 - front, abs=1e-9)


def test_shield_keeps_a_clear_path_and_replaces_one_into_an_obstacle() -> None:
    straight = np.zeros(3)
    for obstacle, replaced in ((None, False), (1.9, True)):
        p = _planner(shield="true")
        p.act = lambda _obs: straight.copy()  # type: ignore[method-assign]
        sc = _ahead(obstacle)
        p.reset(PlannerContext(sc, sc.robot))
        obs = Simulation(sc).observe(0, costmap=True)
        a0 = p.act({})
        before = p.path_clearance(p._checked_poses(a0, obs)[0], obs)
        res = p.plan(obs)
        assert res.plan is not None
        chosen = np.asarray(p.actions[-1])
        after = p.path_clearance(p._checked_poses(chosen, obs)[0], obs)
        if replaced:
            assert before < p.config.shield_margin  # the straight path hits the obstacle
            assert after >= p.config.shield_margin
            assert p.shield_events == [(0.0, "replaced")]
        else:
            assert np.array_equal(chosen, straight) and p.shield_events == []


SHIELDED_SEED = 7011
"""A static24 scene in which the shipped default's path gets replaced."""


def test_shielded_episodes_repeat_with_the_same_seed() -> None:
    from navkit.scenarios import make_scenario

    sc = make_scenario("static24", SHIELDED_SEED)
    planners = [_planner(shield="true") for _ in range(2)]
    a, b = (run_episode(sc, p, follower_for(p), seed=SHIELDED_SEED)[0] for p in planners)
    assert planners[0].shield_events  # the shield stepped in (drew candidates)
    assert planners[0].shield_events == planners[1].shield_events
    assert a.outcome == b.outcome
    assert np.array_equal(a.states, b.states)


def test_shield_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="shield_margin"):
        _planner(shield="true", shield_margin="-0.1")
    with pytest.raises(ConfigError, match="shield_samples"):
        _planner(shield_samples="-1")
    with pytest.raises(ConfigError, match="shield_depth"):
        _planner(shield_depth="3")


def test_shielded_planner_passes_the_contract_checker() -> None:
    from navkit.check import check_planner

    check_planner("pathrl:shield=true")


def test_shield_agents_option_decides_whether_agents_count() -> None:
    from navkit.agents import AgentSpec

    ped = AgentSpec(start=(1.9, 5.0), waypoints=((1.9, 5.0),), speed=0.0, radius=0.1)
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), agents=(ped,))
    straight = np.zeros(3)
    for agents, replaced in (("true", True), ("false", False)):
        p = _planner(shield="true", shield_agents=agents)
        p.act = lambda _obs: straight.copy()  # type: ignore[method-assign]
        p.reset(PlannerContext(sc, sc.robot))
        p.plan(Simulation(sc).observe(0, costmap=True))
        assert bool(p.shield_events) is replaced
        assert np.array_equal(p.actions[-1], straight) is not replaced


def test_depth_two_sees_a_dead_end_that_depth_one_drives_into() -> None:
    """A 0.5 m-wide corridor closed 0.2 m beyond the straight path's checked end: each path
    is clear on its own, but no path from its end is (too narrow to turn)."""
    r = _ahead(None).robot
    wall = 2.0 + r.center_offset + 0.5 * r.length + 0.2  # straight path + 0.6 m horizon, + 0.2
    length = wall - 0.3
    rects = (
        (wall + 0.25, 5.0, 0.5, 2.0, 0.0),
        (0.3 + length / 2, 5.5, length, 0.5, 0.0),
        (0.3 + length / 2, 4.5, length, 0.5, 0.0),
    )
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), rects=rects)
    events = {}
    for depth in ("1", "2"):
        p = _planner(shield="true", shield_depth=depth)
        p.act = lambda _obs: np.zeros(3)  # type: ignore[method-assign]
        p.reset(PlannerContext(sc, sc.robot))
        obs = Simulation(sc).observe(0, costmap=True)
        assert p.clearance(obs) == pytest.approx(0.15, abs=1e-9)  # 0.25 m each side
        p.plan(obs)
        events[depth] = [kind for _, kind in p.shield_events]
    assert events == {"1": [], "2": ["no_escape"]}
