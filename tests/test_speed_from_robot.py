"""``speed_from_robot``: a 0.2 m/s policy driven under another speed limit (the paper's
speed-robustness test) commands fractions of the tested robot's ``max_speed``."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from navkit.planning import CommandPlan, PathPlan, PlannerContext
from navkit.registry import make_planner
from navkit.scenarios import resolve_scenario
from navkit.sim import Simulation, run_episode

sys.path.insert(0, str(Path(__file__).parent / "fixtures"))
import fixture_platform as fp
import make_speed_owner_episodes as rec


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

SPEED_CASES = rec.SPEED_CASES
"""Recorded by ``tests/fixtures/make_speed_owner_episodes.py`` (its docstring says on which
code) in ``tests/fixtures/recordings/<platform>/speed_owner_episodes.json``; compared with the
recording of the platform the test runs on (``tests/fixtures/fixture_platform.py``)."""


def test_the_recording_holds_every_case() -> None:
    recorded = fp.require_recording(rec.NAME)["episodes"]
    assert [tuple(r["case"]) for r in recorded] == list(SPEED_CASES)


@pytest.mark.parametrize("case", SPEED_CASES, ids=[f"{c[0]}-{c[1]}-{c[2]}" for c in SPEED_CASES])
def test_fixed_episodes_drive_as_before(case: tuple[str, str, float | None, int, int]) -> None:
    recorded = {tuple(r["case"]): r["metrics"] for r in fp.require_recording(rec.NAME)["episodes"]}
    want = recorded[case]
    got = rec.speed_case(*case)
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
