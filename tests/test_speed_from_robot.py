"""``speed_from_robot``: a 0.2 m/s policy driven under another speed limit (the paper's
speed-robustness test) commands fractions of the tested robot's ``max_speed``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from navkit.planners.straight import StraightLinePlanner

from navkit.metrics import episode_metrics
from navkit.planning import CommandPlan, Observation, PathPlan, PlannerContext, PlanResult
from navkit.registry import make_follower, make_planner
from navkit.scenarios import resolve_scenario
from navkit.sim import Simulation, run_episode


def _first_plan(spec: str, scenario: str) -> object:
    sc = resolve_scenario(scenario, 3)
    planner = make_planner(spec)
    planner.reset(PlannerContext(sc, sc.robot, 0, 3))
    obs = Simulation(sc, None, 3).observe(0, costmap=True)
    return planner.plan(obs).plan


@pytest.mark.parametrize("algo", ["ppo", "psd", "sac"])
def test_velocity_policy_scales_its_speed_action_to_the_robot_limit(algo: str) -> None:
    own = _first_plan(f"{algo}:checkpoint=speed02", "static16@max_speed=0.8")
    scaled = _first_plan(
        f"{algo}:checkpoint=speed02,speed_from_robot=true", "static16@max_speed=0.8"
    )
    assert isinstance(own, CommandPlan) and isinstance(scaled, CommandPlan)
    assert own.v <= 0.2 + 1e-9  # the checkpoint's training limit, whatever the robot allows
    # at rest the observed speed fraction is 0 either way: same action, 4x the speed
    assert scaled.v == pytest.approx(4.0 * own.v, rel=1e-6)
    assert scaled.delta == pytest.approx(own.delta, abs=1e-9)


def test_pathrl_drives_its_paths_at_the_robot_limit() -> None:
    own = _first_plan("pathrl:checkpoint=speed02", "static16@max_speed=0.4")
    scaled = _first_plan(
        "pathrl:checkpoint=speed02,speed_from_robot=true", "static16@max_speed=0.4"
    )
    assert isinstance(own, PathPlan) and isinstance(scaled, PathPlan)
    assert own.speed == pytest.approx(0.2)
    assert scaled.speed == pytest.approx(0.4)


# -- the robot config owns the speed limits: driven speeds unchanged --------------------------

FIXTURE = Path(__file__).parent / "fixtures" / "speed_owner_episodes.json"
"""Metrics of :data:`SPEED_CASES`, recorded by running this file (``python
tests/test_speed_from_robot.py``) on the code before the followers read their speed limits
from :class:`~navkit.robot.RobotConfig` alone."""

SPEED_CASES: tuple[tuple[str, str, float | None, int, int], ...] = (
    # (scenario, follower, path speed [m/s] the planner asks for (None: none), seed, max steps)
    ("empty@max_speed=0.2", "pure_pursuit", None, 0, 400),
    ("empty@max_speed=0.4", "pure_pursuit", None, 1, 300),
    ("empty@max_speed=0.8", "pure_pursuit", None, 2, 200),
    ("empty@max_speed=0.8", "pure_pursuit", 0.3, 0, 300),  # the path's speed, under the limit
    ("empty@max_speed=0.2", "pure_pursuit", 0.5, 1, 400),  # a path faster than the robot
    ("static4@max_speed=0.4", "curvature", None, 3, 300),
    ("static4@max_speed=0.8", "curvature", 1.0, 4, 200),
    ("empty@max_speed=0.4", "mpc", None, 0, 60),
    ("empty@max_speed=0.2", "mpc", 0.6, 1, 60),
)


class SpeedRequestPlanner(StraightLinePlanner):
    """The straight line to the goal, asking for a path speed (PathRL's way of driving)."""

    def __init__(self, speed: float | None) -> None:
        super().__init__()
        self.path_speed = speed

    def _plan(self, obs: Observation) -> PlanResult:
        res = super()._plan(obs)
        assert isinstance(res.plan, PathPlan)
        return PlanResult(res.status, dataclasses.replace(res.plan, speed=self.path_speed))


def _speed_case(scenario: str, follower: str, speed: float | None, seed: int, steps: int) -> dict:
    sc = resolve_scenario(scenario, seed)
    (ep,) = run_episode(
        sc,
        SpeedRequestPlanner(speed),
        make_follower(follower),
        seed=seed,
        max_steps=steps,
        record_scene=False,
    )
    m = {k: v for k, v in episode_metrics(ep).items() if not k.startswith("latency")}
    return {
        **m,
        "steps": len(ep.commands),
        "v_max": float(ep.commands[:, 0].max()),
        "v_sum": float(ep.commands[:, 0].sum()),
        "final": [float(x) for x in ep.states[-1]],
    }


def _record() -> list[dict]:
    return [{"case": list(case), "metrics": _speed_case(*case)} for case in SPEED_CASES]


@pytest.mark.parametrize("case", SPEED_CASES, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in SPEED_CASES])
def test_fixed_episodes_drive_as_before(case: tuple[str, str, float | None, int, int]) -> None:
    recorded = {tuple(r["case"]): r["metrics"] for r in json.loads(FIXTURE.read_text())}
    want = recorded[case]
    got = _speed_case(*case)
    assert got.keys() == want.keys()
    for k, v in want.items():
        if isinstance(v, float):
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        elif isinstance(v, list):
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
        else:
            assert got[k] == v, k
    limit = resolve_scenario(case[0], case[3]).robot.max_speed
    assert got["v_max"] <= limit + 1e-12  # never above the robot's limit
    if case[2] is not None and case[2] < limit:
        assert got["v_max"] <= case[2] + 1e-12  # and never above the path's own speed


if __name__ == "__main__":
    FIXTURE.write_text(json.dumps(_record(), indent=1) + "\n")
    print(f"wrote {FIXTURE}")


@pytest.mark.parametrize("spec", ["pathrl", "ppo", "sac", "psd", "pathrl:speed_from_robot=true"])
def test_the_robot_config_is_the_speed_limit_of_every_learned_planner(spec: str) -> None:
    # policies trained on the default robot (0.6 m/s) driving one limited to 0.3 m/s: whatever
    # the checkpoint or the planner's options request, no driven speed exceeds max_speed
    from navkit.registry import follower_for

    sc = resolve_scenario("static16@max_speed=0.3", 2)
    planner = make_planner(spec)
    ep = run_episode(sc, planner, follower_for(planner), seed=2, max_steps=120)[0]
    speeds = [abs(s[3]) for s in ep.states]
    assert max(speeds) <= sc.robot.max_speed + 1e-9
    assert max(speeds) > 0.25  # the limit binds: the policy asks for more than 0.3 m/s
