"""Batched planning: robots whose planners share a batch key get one plan_batch call per step,
and an episode planned in batches equals the per-robot one, number for number."""

from __future__ import annotations

import copy
import functools
from collections.abc import Hashable
from typing import Any

import numpy as np
import pytest

import navkit.sim as sim_module
from navkit.planning import (
    CommandPlan,
    Follower,
    FollowerCommand,
    Observation,
    PathPlan,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.registry import follower_for, make_follower, make_planner
from navkit.robot import RobotState
from navkit.scenarios import make_scenario
from navkit.sim import Episode, Outcome, Simulation, run_episode

LEARNED = ("pathrl", "ppo", "sac", "psd")
STEPS = 30
"""Control steps of each learned agents8 episode (8 robots; the policies' frame histories
and, for pathrl, several re-plans per robot)."""


def _same(a: list[Episode], b: list[Episode]) -> None:
    """Every robot's record equal (timings excepted)."""
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        r = x.robot_index
        assert x.outcome is y.outcome, f"robot {r}"
        assert np.array_equal(x.states, y.states), f"robot {r} states"
        assert np.array_equal(x.commands, y.commands), f"robot {r} commands"
        assert np.array_equal(x.clearance, y.clearance), f"robot {r} clearance"
        assert x.plan_statuses == y.plan_statuses, f"robot {r} statuses"
        assert x.n_collisions == y.n_collisions and x.error == y.error, f"robot {r}"
        assert len(x.plan_latencies) == len(y.plan_latencies), f"robot {r} plan calls"
        assert len(x.plans) == len(y.plans), f"robot {r} plans"
        for (t0, p0), (t1, p1) in zip(x.plans, y.plans, strict=True):
            assert t0 == t1 and np.array_equal(p0, p1), f"robot {r} plan at {t0}"


def _extractors(planner: Planner) -> list[Any]:
    """The torch feature extractors a policy forward runs through (one call per forward)."""
    from navkit.learned.networks import PathRLExtractor

    p: Any = planner
    net = p.actor if hasattr(p, "actor") else p.policy.model.policy
    return [m for m in net.modules() if isinstance(m, PathRLExtractor)]


@functools.cache
def _loaded(spec: str) -> Planner:
    return make_planner(spec)


def _run_counting(
    spec: str, batch: bool, monkeypatch: pytest.MonkeyPatch
) -> tuple[list[Episode], list[int], list[int]]:
    """An agents8 episode of ``spec``; per control step the policy forwards and the number
    of plan calls (the robots that planned)."""
    planner = copy.deepcopy(_loaded(spec))
    forwards: list[int] = []
    for m in _extractors(planner):  # copies made by run_episode keep the hook
        m.register_forward_hook(lambda *_: forwards.append(1))
    per_step: list[int] = []
    real_advance = sim_module.advance

    def advance(sim: Simulation, *a: Any, **k: Any) -> Any:
        per_step.append(len(forwards))
        return real_advance(sim, *a, **k)

    monkeypatch.setattr(sim_module, "advance", advance)
    eps = run_episode(
        make_scenario("agents8", 0),
        planner,
        follower_for(planner),
        max_steps=STEPS,
        record_scene=False,
        batch_planning=batch,
    )
    counts = np.diff([0, *per_step]).tolist()
    calls = [0] * len(per_step)
    for e in eps:
        steps_planned = {round(t / e.dt) for t, _ in e.plans} if spec == "pathrl" else None
        for s in range(len(e.commands)):
            calls[s] += 1 if steps_planned is None else int(s in steps_planned)
    return eps, counts, calls


@pytest.mark.parametrize("spec", LEARNED)
def test_batched_agents8_episode_equals_per_robot(
    spec: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    batched, fw_b, calls = _run_counting(spec, True, monkeypatch)
    single, fw_s, _ = _run_counting(spec, False, monkeypatch)
    _same(batched, single)
    assert any(e.states.shape[0] > 10 for e in batched)
    # per-robot: one forward per robot that planned; batched: one per step where several did
    assert fw_s == calls
    assert fw_b[0] == 1 and fw_s[0] == 8
    if spec == "pathrl":  # re-plans of paths used up mid-step are single forwards
        assert all(min(c, 1) <= b <= c for b, c in zip(fw_b, calls, strict=True))
        assert sum(fw_b) < sum(fw_s)
    else:  # velocity policies act every step: one forward for all robots
        assert fw_b == [1 if c >= 2 else c for c in calls]
        lat = [e.plan_latencies[0] for e in batched]
        assert lat == [lat[0]] * 8  # the batch's wall time, split evenly


def test_pathrl_act_batch_is_bit_identical_to_act() -> None:
    p: Any = copy.deepcopy(_loaded("pathrl"))
    sc = make_scenario("agents8", 1)
    sim = Simulation(sc)
    pobs = []
    for i in range(8):
        p.reset(PlannerContext(sc, sc.robot, i, 1))
        pobs.append(p._policy_obs(sim.observe(i, costmap=True)))
    rng = np.random.default_rng(0)
    pobs.append(
        {
            "costmap": rng.integers(0, 256, pobs[0]["costmap"].shape, dtype=np.uint8),
            "goal": rng.normal(size=pobs[0]["goal"].shape).astype(np.float32),
        }
    )
    batch = p.act_batch(pobs)
    assert batch.shape == (9, 3)
    for k, o in enumerate(pobs):
        assert np.array_equal(batch[k], p.act(o)), f"observation {k}"


def test_sampled_velocity_actions_are_not_batched() -> None:
    assert make_planner("ppo").batch_key() is not None
    assert make_planner("ppo:deterministic=false").batch_key() is None


class Steer(Planner):
    """Command planner: a fixed speed and a steering that depends on the robot index,
    with a batch key; counts its calls in the class."""

    kind = "command"
    plan_calls = 0
    batch_calls: list[int] = []  # noqa: RUF012 - a test's shared record
    key: Hashable | None = "steer"
    fail_batch = False

    def _reset(self, ctx: PlannerContext) -> None:
        self.k = ctx.robot_index

    def _plan(self, obs: Observation) -> PlanResult:
        type(self).plan_calls += 1
        return PlanResult(PlanStatus.OK, CommandPlan(0.3, 0.05 * (self.k % 3 - 1)))

    def batch_key(self) -> Hashable | None:
        return self.key

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        type(self).batch_calls.append(len(planners))
        if self.fail_batch:
            raise RuntimeError("batch failed")
        return [p._plan(o) for p, o in zip(planners, observations, strict=True)]


@pytest.fixture
def steer() -> type[Steer]:
    Steer.plan_calls = 0
    Steer.batch_calls = []
    Steer.key = "steer"
    Steer.fail_batch = False
    return Steer


def test_host_makes_one_batch_call_per_step(steer: type[Steer]) -> None:
    sc = make_scenario("agents8", 2)
    a = run_episode(sc, steer(), max_steps=20, record_scene=False)
    n_calls = steer.plan_calls
    assert steer.batch_calls and len(steer.batch_calls) <= 20
    assert sum(steer.batch_calls) == n_calls == sum(len(e.commands) for e in a)
    assert all(e.plan_latencies for e in a)
    steer.plan_calls, steer.batch_calls = 0, []
    b = run_episode(sc, steer(), max_steps=20, record_scene=False, batch_planning=False)
    assert steer.batch_calls == [] and steer.plan_calls == n_calls
    _same(a, b)


def test_planners_without_a_key_plan_one_by_one(steer: type[Steer]) -> None:
    steer.key = None
    run_episode(make_scenario("agents8", 2), steer(), max_steps=5, record_scene=False)
    assert steer.batch_calls == [] and steer.plan_calls > 8


def test_failed_batch_ends_its_robots_with_planner_error(steer: type[Steer]) -> None:
    steer.fail_batch = True
    eps = run_episode(make_scenario("agents8", 2), steer(), max_steps=5, record_scene=False)
    assert {e.outcome for e in eps} == {Outcome.PLANNER_ERROR}
    assert all(e.error and "batch failed" in e.error for e in eps)


def test_plan_batch_checks_its_inputs(steer: type[Steer]) -> None:
    sc = make_scenario("agents8", 2)
    sim = Simulation(sc)
    ps = [steer(), steer()]
    for i, p in enumerate(ps):
        p.reset(PlannerContext(sc, sc.robot, i, 0))
    obs = [sim.observe(0), sim.observe(1)]
    res = ps[0].plan_batch(ps, obs)
    assert [r.info["batch_size"] for r in res] == [2, 2]
    assert res[0].latency == res[1].latency > 0
    with pytest.raises(ValueError, match="observations"):
        ps[0].plan_batch(ps, obs[:1])
    with pytest.raises(ValueError, match="batch_key"):
        ps[0].plan_batch([ps[0], make_planner("straight")], obs)


class ShortPaths(Planner):
    """Path planner of 0.3 m straight paths, batchable; with :class:`DoneEarly` the path is
    used up mid-step, so the robot plans again at once, alone."""

    kind = "path"
    singles = 0
    batched = 0

    def _reset(self, ctx: PlannerContext) -> None:
        pass

    def _plan(self, obs: Observation) -> PlanResult:
        st = obs.state
        s = np.linspace(0.0, 0.3, 7)
        poses = np.column_stack(
            [st.x + s * np.cos(st.theta), st.y + s * np.sin(st.theta), np.full(7, st.theta)]
        )
        return PlanResult(PlanStatus.OK, PathPlan(poses, speed=0.3))

    def plan(self, obs: Observation) -> PlanResult:
        type(self).singles += 1
        return super().plan(obs)

    def batch_key(self) -> Hashable | None:
        return "short"

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        type(self).batched += len(planners)
        return [p._plan(o) for p, o in zip(planners, observations, strict=True)]


class DoneEarly(Follower):
    """Pure pursuit that reports every second command of a path as the path's end."""

    def __init__(self) -> None:
        super().__init__()
        self.inner = make_follower("pure_pursuit")
        self.n = 0

    def _reset(self, robot: Any) -> None:
        self.inner.reset(robot)

    def new_path(self, path: Any) -> None:
        self.n = 0
        self.inner.new_path(path)

    def command(self, state: RobotState, path: Any, goal_is_path_end: bool) -> FollowerCommand:
        self.n += 1
        c = self.inner.command(state, path, goal_is_path_end)
        return FollowerCommand(c.v, c.delta, done=c.done or self.n == 2)


def test_path_used_up_mid_step_replans_alone_and_equals_per_robot() -> None:
    sc = make_scenario("agents8", 3)
    ShortPaths.singles = ShortPaths.batched = 0
    a = run_episode(sc, ShortPaths(), copy.deepcopy(DoneEarly()), max_steps=12)
    singles, batched = ShortPaths.singles, ShortPaths.batched
    assert singles > 0 and batched > 0  # re-plans of used-up paths are single calls
    ShortPaths.singles = ShortPaths.batched = 0
    b = run_episode(sc, ShortPaths(), DoneEarly(), max_steps=12, batch_planning=False)
    assert ShortPaths.batched == 0 and ShortPaths.singles == singles + batched
    _same(a, b)


class WrongBatch(Steer):
    """Its batched plans differ from its own plans: the contract checker must catch it."""

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        res = super()._plan_batch(planners, observations)
        for r in res:
            assert isinstance(r.plan, CommandPlan)
            r.plan.v += 1e-9
        return res


def test_check_planner_compares_plan_batch_with_plan(steer: type[Steer]) -> None:
    from navkit.check import PlannerCheckError, check_planner

    check_planner(steer(), max_steps=10)
    with pytest.raises(PlannerCheckError, match="plan_batch differs"):
        check_planner(WrongBatch(), max_steps=10)
