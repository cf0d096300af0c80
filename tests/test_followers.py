"""The curvature follower and the follower a path planner asks for (analytic answers)."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from navkit.config import ConfigError
from navkit.followers.curvature import CurvatureFollower
from navkit.paths import TrackedPath
from navkit.planning import PathPlan
from navkit.registry import (
    DEFAULT_FOLLOWER,
    follower_for,
    follower_spec_for,
    make_follower,
    make_planner,
)
from navkit.robot import AckermannRobot, RobotConfig, RobotState
from navkit.scenarios import resolve_scenario
from navkit.sim import run_episode


def arc(kappa: float, length: float, n: int = 200) -> np.ndarray:
    """Poses of a left arc of curvature ``kappa`` [1/m] from the origin along +x, with the
    analytic headings."""
    s = np.linspace(0.0, length, n)
    th = kappa * s
    return np.stack([np.sin(th) / kappa, (1 - np.cos(th)) / kappa, th], axis=1)


@pytest.mark.parametrize("kappa", [0.8, -2.5])
def test_curvature_and_heading_along_an_arc(kappa: float) -> None:
    tp = TrackedPath(PathPlan(arc(kappa, 0.4), extension="arc"))
    for s in (0.0, 0.01, 0.2, 0.39, 0.4):
        assert tp.curvature_at(s, 5.0) == pytest.approx(kappa, rel=1e-3)
        assert tp.heading_at(s) == pytest.approx(kappa * s, abs=1e-4)  # chord vs arc length
    # past the end: the arc extension keeps the curvature, the straight one has none
    assert tp.curvature_at(0.5, 5.0) == pytest.approx(kappa, rel=1e-3)
    assert TrackedPath(PathPlan(arc(kappa, 0.4))).curvature_at(0.5, 5.0) == 0.0
    # clipped to the robot's limit
    assert abs(tp.curvature_at(0.2, 0.5)) == pytest.approx(0.5)


@pytest.mark.parametrize("kappa", [0.0, 1.5, -4.0])
def test_curvature_follower_on_its_path_steers_the_path_curvature(kappa: float) -> None:
    """Zero tracking error: the command is the feedforward delta = atan(L kappa)."""
    robot = RobotConfig()
    f = CurvatureFollower()
    f.reset(robot)
    poses = arc(kappa, 0.4) if kappa else np.array([[s, 0.0, 0.0] for s in np.linspace(0, 0.4, 50)])
    tp = TrackedPath(PathPlan(poses, speed=0.4, extension="arc"))
    tp.update(0.0, 0.0)
    cmd = f.command(RobotState(0.0, 0.0, 0.0, 0.4, 0.0), tp, goal_is_path_end=False)
    assert cmd.delta == pytest.approx(math.atan(robot.wheelbase * kappa), abs=1e-3)
    assert not cmd.done


@pytest.mark.parametrize("bandwidth", [2.0, 4.0])
def test_curvature_follower_lateral_error_decays_as_the_designed_second_order_system(
    bandwidth: float,
) -> None:
    """Start 5 cm left of a straight path, aligned: with zeta = 1 the linearised error obeys
    e'' + 2 w e' + w^2 e = 0 in arc length, e(s) = e0 (1 + w s) exp(-w s), which never
    crosses zero. The closed loop (rate-limited steering, exact kinematics) must stay within
    a few millimetres of it and not overshoot."""
    robot_cfg = RobotConfig()
    f = CurvatureFollower(bandwidth=bandwidth, preview=0.0)
    f.reset(robot_cfg)
    xs = np.linspace(0.0, 6.0, 601)
    tp = TrackedPath(PathPlan(np.stack([xs, 0 * xs, 0 * xs], axis=1), speed=0.3))
    e0 = 0.05
    bot = AckermannRobot(robot_cfg, RobotState(0.0, e0, 0.0, 0.3, 0.0))
    errs, dists = [], []
    for _ in range(150):
        st = bot.state
        tp.update(st.x, st.y)
        cmd = f.command(st, tp, goal_is_path_end=False)
        bot.step(cmd.v, cmd.delta)
        errs.append(bot.state.y)
        dists.append(bot.state.x)
    e, s = np.array(errs), np.array(dists)
    w = bandwidth
    model = e0 * (1 + w * s) * np.exp(-w * s)
    assert e.min() > -0.002  # no overshoot beyond 2 mm
    assert np.abs(e - model).max() < 0.006
    assert abs(e[-1]) < 1e-3


def test_follower_spec_for_each_case() -> None:
    cmd = make_planner("ppo")
    path = make_planner("straight")
    assert follower_spec_for(cmd, "curvature") == "none"
    assert follower_spec_for(path, None) == DEFAULT_FOLLOWER == "pure_pursuit"
    path.preferred_follower = "curvature:bandwidth=3"
    assert follower_spec_for(path, None) == "curvature:bandwidth=3"
    assert follower_spec_for(path, "mpc") == "mpc"  # the user's choice wins


def test_follower_for_gives_a_path_planner_its_preferred_follower() -> None:
    sc = resolve_scenario("empty", 0)
    p = make_planner("straight")
    p.preferred_follower = "curvature:bandwidth=3"
    (ep,) = run_episode(sc, p, follower_for(p), seed=0)
    assert ep.follower == "curvature:bandwidth=3"
    assert ep.outcome.value == "success"
    (ep2,) = run_episode(sc, p, make_follower("pure_pursuit"), seed=0, follower_id="pure_pursuit")
    assert ep2.follower == "pure_pursuit"


def test_pathrl_env_rejects_an_unknown_or_misconfigured_follower() -> None:
    from navkit.learned.pathrl_env import PathRLEnvConfig

    with pytest.raises(ConfigError, match=r"follower.*unknown follower 'nope'"):
        PathRLEnvConfig(follower="nope")
    with pytest.raises(ConfigError, match=r"follower.*lookahead_min"):
        PathRLEnvConfig(follower="pure_pursuit:lookahead_min=-1")
    assert PathRLEnvConfig(follower="curvature:bandwidth=3").follower == "curvature:bandwidth=3"


def test_pathrl_planner_prefers_the_follower_its_sidecar_names(tmp_path: Path) -> None:
    from navkit.learned.pathrl_planner import DEFAULT_CHECKPOINT, metadata_path

    cp = tmp_path / "m.zip"
    shutil.copyfile(DEFAULT_CHECKPOINT, cp)
    meta = json.loads(metadata_path(DEFAULT_CHECKPOINT).read_text())
    trained = meta["env"].get("follower", "pure_pursuit")
    meta.pop("follower", None)
    metadata_path(cp).write_text(json.dumps(meta))
    assert make_planner(f"pathrl:checkpoint={cp}").preferred_follower == trained
    meta["follower"] = "pure_pursuit:lookahead_min=0.3"
    metadata_path(cp).write_text(json.dumps(meta))
    p = make_planner(f"pathrl:checkpoint={cp}")
    assert p.preferred_follower == "pure_pursuit:lookahead_min=0.3"


def test_follower_for_makes_a_fresh_follower_or_none() -> None:
    from navkit.followers.curvature import CurvatureFollower
    from navkit.planning import CommandPlan, Planner, PlanResult, PlanStatus

    class Commands(Planner):
        kind = "command"

        def _reset(self, ctx: object) -> None:
            pass

        def _plan(self, obs: object) -> PlanResult:
            return PlanResult(PlanStatus.OK, CommandPlan(0.0, 0.0))

    assert follower_for(Commands(), "curvature") is None  # commands need no follower
    p = make_planner("straight")
    a, b = follower_for(p, "curvature:bandwidth=3"), follower_for(p, "curvature:bandwidth=3")
    assert isinstance(a, CurvatureFollower) and a is not b  # one per episode
    assert a.config.bandwidth == 3 and a.spec == "curvature:bandwidth=3"  # type: ignore[attr-defined]
