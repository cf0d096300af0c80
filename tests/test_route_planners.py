"""Local planners under the host's global route on the shipped maps (:mod:`navkit.routes`).

TEB under a host route uses that route (``Observation.route``) and plans none of its own; a
short run counts the calls of its OMPL route planner. The slow tests drive every registered
planner along a shipped static route to its goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from navkit.planners.teb import TebPlanner

from navkit.planning import PlannerContext
from navkit.registry import follower_spec_for, make_follower, make_planner, planner_ids
from navkit.scenarios import make_scenario
from navkit.sim import Outcome, Simulation, run_episode


def _run(sc: Any, spec: str, **kwargs: Any) -> Any:
    """One robot's episode of planner ``spec``, with its own follower if it is a path
    planner."""
    planner = make_planner(spec)
    f = follower_spec_for(planner, None)
    follower = None if f == "none" else make_follower(f)
    return run_episode(sc, planner, follower, record_scene=False, **kwargs)[0]


def _count_ompl_route_plans(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Patch the OMPL solve that TEB's own global route calls; returns the call counter."""
    import navkit.planners.ompl_planner as ompl_planner

    calls = [0]
    solve = ompl_planner.solve

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls[0] += 1
        return solve(*args, **kwargs)

    monkeypatch.setattr(ompl_planner, "solve", counting)
    return calls


@pytest.mark.parametrize("planner", ["teb", "teb_path"])
def test_teb_under_a_host_route_plans_no_route_of_its_own(
    monkeypatch: pytest.MonkeyPatch, planner: str
) -> None:
    calls = _count_ompl_route_plans(monkeypatch)
    sc = make_scenario("hall_route0", 0)
    ep = _run(sc, planner, max_steps=20)
    assert ep.route is not None
    assert calls[0] == 0
    # The same planner without the host's route plans its own (the counter counts).
    _run(sc, planner, max_steps=5, route="none")
    assert calls[0] >= 1


def test_teb_under_a_host_route_heads_for_the_route_not_the_subgoal() -> None:
    """TEB's local goal lies on the host's route, and its final goal is the route's end
    (the scene's goal), not the host's sub-goal, which is pulled back near the robot where
    the goal is out of sight."""
    sc = make_scenario("warehouse_route2", 0)
    obs = Simulation(sc).observe(0)
    assert obs.route is not None
    teb = TebPlanner()
    teb.reset(PlannerContext(sc, sc.robot, 0, 0))
    result = teb.plan(obs)
    local = np.asarray(result.info["local_goal"][:2])
    # On a segment of the route.
    seg = np.diff(obs.route[:, :2], axis=0)
    a = obs.route[:-1, :2]
    t = np.clip(np.einsum("ij,ij->i", local - a, seg) / np.einsum("ij,ij->i", seg, seg), 0, 1)
    d = np.hypot(*(a + t[:, None] * seg - local).T).min()
    assert d < 1e-6
    # A robot placed just short of the route's end: the final goal is the scene's goal.
    end = obs.route[-1]
    obs.route = obs.route.copy()
    obs.goal = np.array([end[0] - 1.0, end[1], end[2]])  # a stale, pulled-back sub-goal
    assert np.allclose(teb._final_goal(obs), end)


def test_straight_under_the_route_reaches_a_shipped_static_goal() -> None:
    sc = make_scenario("office_route1", 0)
    ep = _run(sc, "straight")
    assert ep.outcome is Outcome.SUCCESS
    assert ep.route is not None
    # Quality bound: the driven path is at most 25 % longer than the route.
    driven = float(np.hypot(*np.diff(ep.states[:, :2], axis=0).T).sum())
    route = float(np.hypot(*np.diff(ep.route[:, :2], axis=0).T).sum())
    assert driven <= 1.25 * route


@pytest.mark.slow
@pytest.mark.parametrize("planner", planner_ids())
def test_every_planner_reaches_the_goal_under_the_route(planner: str) -> None:
    sc = make_scenario("hall_route0", 0)
    ep = _run(sc, planner)
    assert ep.outcome is Outcome.SUCCESS, ep.outcome
    assert ep.route is not None
    driven = float(np.hypot(*np.diff(ep.states[:, :2], axis=0).T).sum())
    route = float(np.hypot(*np.diff(ep.route[:, :2], axis=0).T).sum())
    assert driven <= 1.3 * route


@pytest.mark.slow
@pytest.mark.parametrize(
    "family",
    [f"{f}_route{k}" for f, n in (("office", 3), ("warehouse", 3), ("hall", 2)) for k in range(n)],
)
def test_teb_follows_the_host_route_on_every_static_route(
    monkeypatch: pytest.MonkeyPatch, family: str
) -> None:
    calls = _count_ompl_route_plans(monkeypatch)
    ep = _run(make_scenario(family, 0), "teb")
    assert ep.outcome is Outcome.SUCCESS, ep.outcome
    assert calls[0] == 0
