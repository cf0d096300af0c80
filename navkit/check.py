"""Contract checker for planners and followers, in the spirit of gymnasium's ``check_env``.

:func:`check_planner` verifies that a planner (an id or an instance):

1. is a :class:`~navkit.planning.Planner` with a valid ``kind`` and a dataclass ``Config``;
2. resets on small scenarios and answers ``plan`` with a :class:`~navkit.planning.PlanResult`
   whose plan matches its kind (validated shapes, finite numbers);
3. is deterministic: two runs of the same scenario and seed give identical trajectories;
4. survives a short closed-loop episode, ending with a valid outcome.

It raises :class:`PlannerCheckError` with the first violated rule.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from navkit.config import NavkitError
from navkit.planning import Follower, Planner, PlannerContext, PlanResult, PlanStatus
from navkit.scenarios import make_scenario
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
