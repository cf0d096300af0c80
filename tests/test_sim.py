"""Closed-loop episodes, agents, outcomes and determinism."""

import numpy as np
import pytest

from navkit.agents import AgentSpec
from navkit.planning import CommandPlan, Planner, PlanResult, PlanStatus
from navkit.registry import follower_for, make_planner
from navkit.scenarios import RobotSpec, Scenario, make_scenario
from navkit.sim import Episode, Outcome, Simulation, advance, run_episode


def episodes(sc: Scenario, planner: Planner, **kw) -> list[Episode]:
    """run_episode with the follower navkit run gives the planner."""
    return run_episode(sc, planner, follower_for(planner), **kw)


def test_straight_reaches_goal_in_empty_scene():
    for seed in range(5):
        sc = make_scenario("empty", seed)
        (ep,) = episodes(sc, make_planner("straight"))
        assert ep.outcome is Outcome.SUCCESS
        d = np.hypot(*(ep.states[-1, :2] - np.array(sc.robots[0].goal[:2])))
        assert d <= sc.goal_tolerance
        v = ep.commands[:, 0]
        assert v.max() <= sc.robot.max_speed + 1e-12 and v.min() >= 0


def test_collision_with_obstacle_on_the_line():
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), circles=((4.5, 5.0, 0.5),))
    (ep,) = episodes(sc, make_planner("straight"))
    assert ep.outcome is Outcome.COLLISION_STATIC
    # It hit the disc: its footprint front reached the disc's surface.
    front = ep.states[-1, 0] + sc.robot.length - sc.robot.rear_overhang
    assert front == pytest.approx(4.0, abs=0.07)


def test_collision_with_scripted_pedestrian():
    ped = AgentSpec(start=(4.0, 2.0), waypoints=((4.0, 8.0),), speed=0.5, radius=0.25)
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), agents=(ped,))
    (ep,) = episodes(sc, make_planner("straight"))
    assert ep.outcome is Outcome.COLLISION_PEDESTRIAN


def test_scripted_agent_follows_waypoints_exactly():
    ped = AgentSpec(start=(1.0, 1.0), waypoints=((3.0, 1.0), (3.0, 2.0)), speed=0.5)
    sc = Scenario(robots=(RobotSpec((1.0, 8.0, 0.0), (6.0, 8.0, 0.0)),), agents=(ped,))
    (ep,) = episodes(sc, make_planner("straight"))
    assert ep.scene is not None
    traj = np.array(ep.scene.agent_positions)[:, 0]
    # After 4 s at 0.5 m/s it is at the first waypoint; after 6 s at the last one.
    assert traj[40] == pytest.approx([3.0, 1.0])
    assert traj[60] == pytest.approx([3.0, 2.0])
    assert traj[-1] == pytest.approx([3.0, 2.0])


def test_timeout():
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), time_limit=2.0)
    (ep,) = episodes(sc, make_planner("straight"))
    assert ep.outcome is Outcome.TIMEOUT and len(ep.commands) == 20


@pytest.mark.parametrize("family", ["static16", "dyn4x4", "agents8"])
def test_same_seed_same_trajectory(family):
    pytest.importorskip("navkit.crowds.orca") if family == "dyn4x4" else None
    sc = make_scenario(family, 3)
    a = episodes(sc, make_planner("straight"), seed=3)
    b = episodes(sc, make_planner("straight"), seed=3)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.states, y.states)
        assert x.outcome == y.outcome


class NaNPlanner(Planner):
    kind = "command"

    def _reset(self, ctx):
        pass

    def _plan(self, obs):
        return PlanResult(PlanStatus.OK, CommandPlan(float("nan"), 0.0))


class CrashPlanner(Planner):
    kind = "command"

    def _reset(self, ctx):
        pass

    def _plan(self, obs):
        raise RuntimeError("boom")


def test_non_finite_command_is_invalid_output_and_robot_brakes():
    sc = make_scenario("empty", 0)
    (ep,) = episodes(sc, NaNPlanner(), max_steps=5)
    assert ep.plan_statuses == {"invalid_output": 5}
    assert (ep.commands[:, 0] == 0).all()


def test_planner_exception_is_an_outcome_not_a_crash():
    (ep,) = episodes(make_scenario("empty", 0), CrashPlanner())
    assert ep.outcome is Outcome.PLANNER_ERROR and ep.error is not None and "boom" in ep.error


def test_multi_robot_each_gets_an_episode():
    sc = make_scenario("agents8", 0)
    eps = episodes(sc, make_planner("straight"))
    assert [e.robot_index for e in eps] == list(range(8))
    # Straight-line robots through the centre collide with each other.
    assert any(e.outcome is Outcome.COLLISION_ROBOT for e in eps)


def test_continue_after_collision_counts_events():
    sc = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),),
        agents=(
            AgentSpec(
                start=(4.0, 3.5),
                waypoints=((4.0, 6.5),),
                speed=0.3,
                radius=0.2,
                on_arrival="pingpong",
            ),
        ),
    )
    (ep,) = episodes(sc, make_planner("straight"), stop_on_collision=False)
    assert ep.n_collisions >= 1
    assert ep.outcome in (Outcome.SUCCESS, Outcome.TIMEOUT)


def test_episode_label_is_the_followers_spec():
    (ep,) = episodes(make_scenario("empty", 0), make_planner("straight"))
    assert ep.follower == "pure_pursuit"


def test_advance_ends_robots_by_the_episode_rules():
    # One robot drives into a disc 0.1 m ahead of its bumper; with stop_on_collision it ends
    # at the first contact, without it the contact is one event however long it lasts.
    sc = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (8.0, 5.0, 0.0)),), circles=((1.65, 5.0, 0.3),)
    )
    for stop in (True, False):
        sim = Simulation(sc, seed=0)
        results = [advance(sim, [(0.6, 0.0)], stop) for _ in range(6)]
        contacts = [r.new_contact[0] for r in results if r.stepped[0]]
        assert sum(contacts) == 1
        ended = [r.ended[0] for r in results if r.ended[0] is not None]
        if stop:
            assert ended == [Outcome.COLLISION_STATIC] and not sim.active[0]
            assert not results[-1].stepped[0]  # an ended robot is not stepped again
        else:
            assert ended == [] and sim.active[0]
    # A robot at its goal ends with success on that step.
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (1.12, 5.0, 0.0)),))
    sim = Simulation(sc, seed=0)
    res = advance(sim, [(0.6, 0.0)])
    assert res.ended == [Outcome.SUCCESS] and sim.active == [False]
    # None commands nothing: the robot keeps its place and its episode.
    sim = Simulation(make_scenario("agents8", 0), seed=0)
    res = advance(sim, [None] * 8)
    assert res.stepped == [False] * 8 and all(sim.active)


def test_a_path_planner_without_a_follower_is_refused() -> None:
    from navkit.config import ConfigError

    sc = make_scenario("static4", 0)
    with pytest.raises(ConfigError, match="needs a follower"):
        run_episode(sc, make_planner("straight"))
    p = make_planner("straight")
    assert run_episode(sc, p, follower_for(p), max_steps=3)[0].follower == "pure_pursuit"
