"""navkit/Velocity-v0 (PPO / SAC / PSD baselines): checkers, action map, rewards against
hand-computed values, frame history, pedestrian map, held-out seeds, planner consistency."""

from __future__ import annotations

import math

import numpy as np
import pytest
from navkit.learned.psd import PedestrianMapRenderer
from navkit.learned.velocity_env import (
    VelocityEnv,
    VelocityEnvConfig,
    VelocityRewardConfig,
    action_to_command,
)

from navkit.config import ConfigError
from navkit.scenarios import RobotSpec, Scenario
from navkit.sensing import SensorConfig


def _line_scene(circles: tuple[tuple[float, float, float], ...] = ()) -> Scenario:
    """Robot at (2, 5) facing +x, goal 4 m straight ahead; optional obstacles."""
    return Scenario(robots=(RobotSpec((2.0, 5.0, 0.0), (6.0, 5.0, 0.0)),), circles=circles)


def test_both_checkers_pass() -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    for ped in (False, True):
        cfg = VelocityEnvConfig(families=("dyn4x4",), pedestrian_map=ped)
        check_env(VelocityEnv(cfg), skip_render_check=True)
        sb3_check_env(VelocityEnv(cfg))


def test_layout_matches_pathrl_extractor() -> None:
    import torch
    from navkit.learned.networks import PathRLExtractor

    for ped, ch in ((False, 3), (True, 6)):
        env = VelocityEnv(VelocityEnvConfig(pedestrian_map=ped, include_velocity=False))
        space = env.observation_space
        assert space["costmap"].shape == (ch, 84, 84) and space["goal"].shape == (9,)
        ext = PathRLExtractor(space)
        obs, _ = env.reset(seed=0)
        t = {k: torch.as_tensor(v)[None] for k, v in obs.items()}
        assert ext(t).shape == (1, 128)


def test_action_mapping_endpoints() -> None:
    assert action_to_command([-1, -1], 0.6, 0.785) == pytest.approx((0.0, -0.785))
    assert action_to_command([1, 1], 0.6, 0.785) == pytest.approx((0.6, 0.785))
    assert action_to_command([0, 0], 0.6, 0.785) == pytest.approx((0.3, 0.0))
    assert action_to_command([5, -5], 0.2, 0.785) == pytest.approx((0.2, -0.785))  # clipped


def test_progress_reward_and_arrival_step_count() -> None:
    # Full speed ahead: v ramps 0.1 m/s per step (max_accel 1 m/s^2) to 0.6 m/s. The robot
    # covers 0.01 k m in step k <= 6 (0.21 m after 6 steps), then 0.06 m per step; it is
    # within 0.2 m of the goal 4 m away after 6 + 60 = 66 steps (3.81 m >= 3.8 m).
    env = VelocityEnv(VelocityEnvConfig())
    env.reset(seed=0, options={"scenario": _line_scene()})
    _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
    assert info["r_progress"] == pytest.approx(80.0 * 0.01, rel=1e-6)
    assert info["r_steer"] == 0.0 and info["r_steer_change"] == 0.0
    assert r == pytest.approx(0.8, rel=1e-6)
    total_progress = info["r_progress"]
    steps = 1
    while not (term or trunc):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
        total_progress += info["r_progress"]
        steps += 1
    assert steps == 66 and term and not trunc
    assert info["is_success"] and info["outcome"] == "success"
    assert info["r_arrival"] == 500.0
    assert total_progress == pytest.approx(80.0 * 3.81, rel=1e-6)


def test_collision_reward_and_scale() -> None:
    env = VelocityEnv(VelocityEnvConfig(reward_scale=0.01))
    env.reset(seed=0, options={"scenario": _line_scene(((3.0, 5.0, 0.3),))})
    term = trunc = False
    while not (term or trunc):
        _, r, term, trunc, info = env.step(np.array([1.0, 0.0]))
    assert term and not info["is_success"] and info["outcome"] == "collision_static"
    assert info["r_collision"] == -700.0
    raw = sum(
        info[k]
        for k in ("r_arrival", "r_collision", "r_progress", "r_steer", "r_steer_change", "r_time")
    )
    assert r == pytest.approx(0.01 * raw)


def test_steering_penalties() -> None:
    # Standing still (v = 0) and steering fully left: delta rises 0.2 rad per step (steering
    # rate 2 rad/s), so the change penalty is 5 * 0.2 = 1 and the magnitude penalty starts
    # once |delta| > 0.4 rad: step 3 has delta = 0.6, penalty 2 * 0.2 = 0.4.
    env = VelocityEnv(VelocityEnvConfig())
    env.reset(seed=0, options={"scenario": _line_scene()})
    infos = [env.step(np.array([-1.0, 1.0]))[4] for _ in range(4)]
    assert [i["delta"] for i in infos] == pytest.approx([0.2, 0.4, 0.6, 0.785])
    assert infos[0]["r_steer_change"] == pytest.approx(-1.0)
    assert infos[1]["r_steer"] == pytest.approx(0.0)
    assert infos[2]["r_steer"] == pytest.approx(-0.4)
    assert infos[3]["r_steer_change"] == pytest.approx(-5 * 0.185)
    assert all(i["r_progress"] == 0.0 for i in infos)


def test_timeout_is_truncation() -> None:
    env = VelocityEnv(VelocityEnvConfig(time_limit=1.0))
    env.reset(seed=0, options={"scenario": _line_scene()})
    for k in range(10):
        _, _, term, trunc, info = env.step(np.array([-1.0, 0.0]))
        assert not term
        assert trunc == (k == 9)
    assert info["outcome"] == "timeout" and not info["is_success"]


def test_stall_ends_the_episode_only_when_enabled() -> None:
    # Standing still (v = 0): no progress, so the 1 s window closes at step 10 with a stall.
    reward = VelocityRewardConfig(stall=700.0, stall_window=1.0, stall_distance=0.25)
    env = VelocityEnv(VelocityEnvConfig(time_limit=5.0, reward=reward))
    env.reset(seed=0, options={"scenario": _line_scene()})
    for k in range(10):
        _, r, term, trunc, info = env.step(np.array([-1.0, 0.0]))
        assert term == (k == 9) and not trunc
    assert info["outcome"] == "stall" and not info["is_success"]
    assert info["r_stall"] == -700.0 and r == pytest.approx(-700.0)
    # Driving at full speed gains 0.6 m/s * 1 s > 0.25 m per window: no stall.
    env.reset(seed=0, options={"scenario": _line_scene()})
    for _ in range(25):
        _, _, term, _, info = env.step(np.array([1.0, 0.0]))
        assert not term and info["r_stall"] == 0.0
    # Off by default: the same standstill runs into the time limit.
    env = VelocityEnv(VelocityEnvConfig(time_limit=2.0))
    env.reset(seed=0, options={"scenario": _line_scene()})
    for _ in range(20):
        _, _, term, trunc, info = env.step(np.array([-1.0, 0.0]))
        assert not term
    assert trunc and info["outcome"] == "timeout"


def test_frame_history_shifts_and_velocity_entries() -> None:
    env = VelocityEnv(VelocityEnvConfig(families=("static16",)))
    o0, _ = env.reset(seed=5)
    assert (o0["costmap"][0] == o0["costmap"][2]).all()
    assert np.allclose(o0["goal"][0:3], o0["goal"][6:9])
    o1, *_ = env.step(np.array([1.0, 0.5]))
    o2, *_, info = env.step(np.array([1.0, 0.5]))
    assert (o2["costmap"][1] == o1["costmap"][2]).all()
    assert (o2["costmap"][0] == o1["costmap"][1]).all()
    assert np.allclose(o2["goal"][3:6], o1["goal"][6:9])
    assert o2["goal"][9] == pytest.approx(info["v"] / 0.6, rel=1e-5)
    assert o2["goal"][10] == pytest.approx(info["delta"] / 0.785, rel=1e-5)


def test_set_stage_changes_families() -> None:
    env = VelocityEnv(VelocityEnvConfig(families=("static4",)))
    env.reset(seed=0)
    env.set_stage(["ped6"], [1.0])
    assert {env.reset()[1]["family"] for _ in range(3)} == {"ped6"}


def test_bad_configs_are_refused() -> None:
    with pytest.raises(ConfigError, match="several robots"):
        VelocityEnvConfig(families=("agents8",))
    with pytest.raises(ConfigError, match="unknown family"):
        VelocityEnvConfig(families=("static5",))
    with pytest.raises(ConfigError, match="unknown key"):
        VelocityEnvConfig.from_mapping({"max_sped": 0.2})


def test_pedestrian_map_cells_and_velocity_encoding() -> None:
    sensor = SensorConfig()
    ren = PedestrianMapRenderer(sensor, speed_scale=1.0)
    # Robot sensor at (5, 5) facing +y; a pedestrian 1 m ahead (world (5, 6)) walking in +x
    # at 0.5 m/s, i.e. to the robot's right: forward velocity 0, leftward -0.5.
    m = ren.render(
        5.0, 5.0, math.pi / 2, np.array([[5.0, 6.0]]), np.array([[0.5, 0.0]]), np.array([0.3])
    )
    occ = m[0] == 255
    n_cells = int(occ.sum())
    # A 0.3 m disc on 0.05 m cells covers about pi * 6^2 = 113 cells.
    assert 100 <= n_cells <= 125
    rows, cols = np.nonzero(occ)
    # Centre cell of 1 m forward, 0 m left: row 63 - 20 = 43 (row centre 42.5), col 42.
    assert rows.mean() == pytest.approx(63 - 1.0 / 0.05, abs=0.6)
    assert cols.mean() == pytest.approx(42 - 0.0, abs=0.6)
    assert set(np.unique(m[1][occ])) == {128}
    assert set(np.unique(m[2][occ])) == {round(128 - 127 * 0.5)}
    assert (m[1][~occ] == 0).all() and (m[2][~occ] == 0).all()
    # Behind the map's back edge (more than 1.05 m behind): nothing drawn.
    far = ren.render(
        5.0, 5.0, math.pi / 2, np.array([[5.0, 3.0]]), np.zeros((1, 2)), np.array([0.3])
    )
    assert far.sum() == 0


def test_psd_env_draws_pedestrians() -> None:
    env = VelocityEnv(VelocityEnvConfig(families=("ped6",), pedestrian_map=True))
    seen = 0
    env.reset(seed=2)
    for _ in range(60):
        o, _, te, tr, _ = env.step(np.array([0.0, 0.0]))
        seen += int((o["costmap"][3] == 255).any())
        if te or tr:
            env.reset()
    assert seen > 0


# -- planners ------------------------------------------------------------------------------


def _random_checkpoint(tmp_path: object, algo: str, env_cfg: VelocityEnvConfig) -> str:
    from navkit.learned.networks import policy_kwargs
    from navkit.learned.velocity_planners import save_checkpoint_folder
    from stable_baselines3 import PPO

    env = VelocityEnv(env_cfg)
    kw = policy_kwargs(share_features_extractor=True)
    model = PPO(
        "MultiInputPolicy", env, n_steps=64, batch_size=64, policy_kwargs=kw, seed=0, device="cpu"
    )
    folder = f"{tmp_path}/{algo}"
    save_checkpoint_folder(model, algo, env_cfg, folder)
    return folder


def test_planner_reproduces_env_rollout(tmp_path: object) -> None:
    """The planner inside run_episode sees the env's observations: same actions."""
    from navkit.learned.velocity_planners import PPOPlanner

    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    cfg = VelocityEnvConfig(families=("static16",))
    folder = _random_checkpoint(tmp_path, "ppo", cfg)
    planner = PPOPlanner(checkpoint=folder)
    assert planner.kind == "command" and planner.needs_costmap
    assert planner.policy.model.rollout_buffer is None  # not copied with every robot's planner
    sc = make_scenario("static16", 4)
    ep = run_episode(sc, planner, seed=sc.seed, max_steps=40, record_scene=False)[0]
    env = VelocityEnv(cfg)
    obs, _ = env.reset(options={"scenario": sc})
    model = planner.policy.model
    cmds = []
    for _ in range(len(ep.commands)):
        act, _ = model.predict(obs, deterministic=True)
        obs, _, te, tr, info = env.step(act)
        cmds.append((info["v"], info["delta"]))
        if te or tr:
            break
    assert np.allclose(np.array(cmds), ep.commands, atol=1e-9)
