"""Contract checker for planners and followers, in the spirit of gymnasium's ``check_env``.

:func:`check_planner` verifies that a planner (an id or an instance):

1. is a :class:`~navkit.planning.Planner` with a valid ``kind`` and a dataclass ``Config``;
2. resets on small scenarios and answers ``plan`` with a :class:`~navkit.planning.PlanResult`
   whose plan matches its kind (validated shapes, finite numbers);
3. is deterministic: two runs of the same scenario and seed give identical trajectories;
4. survives a short closed-loop episode, ending with a valid outcome;
5. if it has a :meth:`~navkit.planning.Planner.batch_key`: ``plan_batch`` of two copies
   gives exactly the plans their own ``plan`` calls give, over two steps.

It raises :class:`PlannerCheckError` with the first violated rule.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from navkit.config import NavkitError
from navkit.planning import (
    CommandPlan,
    Follower,
    PathPlan,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.scenarios import Scenario, make_scenario
from navkit.sim import Simulation, run_episode


class PlannerCheckError(NavkitError, AssertionError):
    """A planner or follower violates the interface contract."""


def _fail(msg: str) -> None:
    raise PlannerCheckError(msg)


def check_planner(
    planner: Planner | str,
    follower: Follower | str | None = None,
    families: tuple[str, ...] = ("empty", "static4"),
    max_steps: int = 60,
    seed: int = 0,
) -> None:
    """Check ``planner`` against the interface contract (see the module docstring)."""
    from navkit.registry import follower_for, make_planner

    p = make_planner(planner) if isinstance(planner, str) else planner
    if not isinstance(p, Planner):
        _fail(f"{type(p).__name__} is not a navkit.planning.Planner")
    if p.kind not in ("path", "command"):
        _fail(f"kind must be 'path' or 'command', got {p.kind!r}")
    # the follower navkit run would give it, unless the caller names one
    f = follower if isinstance(follower, Follower) else follower_for(p, follower)
    if not dataclasses.is_dataclass(p.Config):
        _fail("Config must be a dataclass")
    for fam in families:
        sc = make_scenario(fam, seed)
        sim = Simulation(sc, seed=seed)
        p.reset(PlannerContext(sc, sc.robot, 0, seed))
        obs = sim.observe(0, costmap=p.needs_costmap, oracle=p.oracle)
        if p.needs_costmap and obs.costmap is None:
            _fail("needs_costmap is set but the observation has no costmap")
        res = p.plan(obs)
        if not isinstance(res, PlanResult):
            _fail(f"plan() returned {type(res).__name__}")
        if res.status is PlanStatus.INVALID_OUTPUT:
            _fail(f"plan() output is invalid on {fam}: {res.info.get('error')}")
        if res.latency <= 0.0:
            _fail("plan latency was not recorded")
        runs = [
            run_episode(sc, p, f, seed=seed, max_steps=max_steps, record_scene=False)
            for _ in range(2)
        ]
        a, b = runs[0][0], runs[1][0]
        if a.error:
            _fail(f"the planner raised during an episode on {fam}:\n{a.error}")
        if a.states.shape != b.states.shape or not np.array_equal(a.states, b.states):
            _fail(f"not deterministic: two runs of {fam} seed {seed} gave different trajectories")
        if not np.isfinite(a.states).all():
            _fail("the trajectory contains non-finite states")
        _check_batch(p, sc, seed)


def _same_plan(a: PlanResult, b: PlanResult) -> bool:
    if a.status is not b.status or type(a.plan) is not type(b.plan):
        return False
    if isinstance(a.plan, CommandPlan) and isinstance(b.plan, CommandPlan):
        return a.plan.v == b.plan.v and a.plan.delta == b.plan.delta
    if isinstance(a.plan, PathPlan) and isinstance(b.plan, PathPlan):
        ta, tb = a.plan.times, b.plan.times
        return (
            np.array_equal(a.plan.poses, b.plan.poses)
            and (ta is None) == (tb is None)
            and (ta is None or tb is None or np.array_equal(ta, tb))
            and a.plan.speed == b.plan.speed
            and a.plan.extension == b.plan.extension
        )
    return a.plan is None and b.plan is None


def _check_batch(p: Planner, sc: Scenario, seed: int) -> None:
    """A batchable planner: ``plan_batch`` of two copies equals their own ``plan`` calls."""
    p.reset(PlannerContext(sc, sc.robot, 0, seed))
    if p.batch_key() is None:
        return
    solo = [copy.deepcopy(p) for _ in range(2)]
    batch = [copy.deepcopy(p) for _ in range(2)]
    for q in solo + batch:
        q.reset(PlannerContext(sc, sc.robot, 0, seed))
    if any(q.batch_key() != batch[0].batch_key() for q in batch):
        _fail("copies of one planner must have equal batch_key()")
    sim = Simulation(sc, seed=seed)
    for step in range(2):
        obs = sim.observe(0, costmap=p.needs_costmap, oracle=p.oracle)
        want = [q.plan(obs) for q in solo]
        got = batch[0].plan_batch(batch, [obs, obs])
        if len(got) != 2 or not all(_same_plan(g, w) for g, w in zip(got, want, strict=True)):
            _fail(
                f"plan_batch differs from plan at step {step}: batched planning must not "
                "change results"
            )
        st = sim.robots[0].state
        sim.step([(0.2, st.delta)])


def check_follower(follower: Follower | str, seed: int = 0) -> None:
    """Check a follower: it drives the straight planner's path on an empty scene to the goal,
    deterministically, within the robot's limits."""
    from navkit.registry import make_follower, make_planner

    f = make_follower(follower) if isinstance(follower, str) else follower
    if not isinstance(f, Follower):
        _fail(f"{type(f).__name__} is not a navkit.planning.Follower")
    sc = make_scenario("empty", seed)
    runs = [run_episode(sc, make_planner("straight"), f, seed=seed) for _ in range(2)]
    a, b = runs[0][0], runs[1][0]
    if not a.success:
        _fail(f"the follower did not reach the goal on an empty scene: {a.outcome.value}")
    if not np.array_equal(a.states, b.states):
        _fail("not deterministic")
    v = a.commands[:, 0]
    if (v < sc.robot.min_speed - 1e-9).any() or (v > sc.robot.max_speed + 1e-9).any():
        _fail("applied speeds outside the robot's limits")
