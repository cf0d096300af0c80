"""``speed_from_robot``: a 0.2 m/s policy driven under another speed limit (the paper's
speed-robustness test) commands fractions of the tested robot's ``max_speed``."""

from __future__ import annotations

import pytest

from navkit.planning import CommandPlan, PathPlan, PlannerContext
from navkit.registry import make_planner
from navkit.scenarios import resolve_scenario
from navkit.sim import Simulation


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
