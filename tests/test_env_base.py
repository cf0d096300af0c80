"""The learning environments' shared base: registry ids, checkers, seeds, reset options."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from navkit.learned import ENVIRONMENTS
from navkit.learned.env_base import FrameStack, LearningEnv
from navkit.learned.pathrl_env import PathRLEnv
from navkit.learned.velocity_env import VelocityEnv

from navkit.config import ConfigError
from navkit.seeds import seed_range, split_of

IDS = sorted(ENVIRONMENTS)


def _make(env_id: str, **config: Any) -> Any:
    return gym.make(env_id, config={"families": ["static4"], **config}).unwrapped


def test_every_environment_is_registered_and_is_a_learning_env() -> None:
    assert IDS == ["navkit/PathRL-v0", "navkit/Velocity-v0"]
    for env_id in IDS:
        env = _make(env_id)
        assert isinstance(env, LearningEnv)
        assert env.reward_terms, env_id
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    check_env(_make(env_id), skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout(env_id: str) -> None:
    def rollout(seed: int) -> list[float]:
        env = _make(env_id, families=["static16", "dyn4x4"])
        env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out: list[float] = []
        for _ in range(30):
            o, r, te, tr, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            out += [r, float(o["goal"].sum()), float(o["costmap"].sum())]
            if te or tr:
                env.reset()
        return out

    assert rollout(3) == rollout(3)
    assert rollout(3) != rollout(4)


@pytest.mark.parametrize("env_id", IDS)
def test_sampled_scenes_come_from_the_train_seeds(env_id: str) -> None:
    env = _make(env_id, new_scene_prob=1.0)
    env.reset(seed=0)
    seeds = [env.reset()[1]["scene_seed"] for _ in range(20)]
    assert all(split_of(s) == "train" for s in seeds)
    assert len(set(seeds)) == len(seeds)


@pytest.mark.parametrize("env_id", IDS)
def test_reset_options_pin_the_scene(env_id: str) -> None:
    env = _make(env_id)
    s = seed_range("validation").start + 7
    o1, info = env.reset(seed=1, options={"family": "static16", "scene_seed": s})
    assert (info["family"], info["scene_seed"], info["scenario"]) == (
        "static16",
        s,
        f"static16-{s}",
    )
    o2, _ = env.reset(seed=2, options={"family": "static16", "scene_seed": s})
    assert np.array_equal(o1["costmap"], o2["costmap"]) and np.array_equal(o1["goal"], o2["goal"])
    # the family alone: a training seed is drawn
    _, info = env.reset(options={"family": "static16"})
    assert info["family"] == "static16" and split_of(info["scene_seed"]) == "train"


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("key", ["seed", "scenario_seed", "famly"])
def test_unknown_reset_options_are_refused(env_id: str, key: str) -> None:
    env = _make(env_id)
    with pytest.raises(ConfigError, match=f"reset options: unknown key.*{key}.*scene_seed"):
        env.reset(options={key: 3})


@pytest.mark.parametrize("env_id", IDS)
def test_set_stage_checks_and_applies_families(env_id: str) -> None:
    env = _make(env_id)
    with pytest.raises(ConfigError, match="families"):
        env.set_stage(["static99"])
    with pytest.raises(ConfigError, match="weights"):
        env.set_stage(["static4", "static16"], [1.0])
    env.set_stage(["static16"])
    env.reset(seed=0)
    assert {env.reset()[1]["family"] for _ in range(5)} == {"static16"}


def test_scene_pool_reuses_scenes_and_explicit_seed_clears_it() -> None:
    env = VelocityEnv({"families": ["static4"], "new_scene_prob": 0.0, "scene_pool": 3})
    env.reset(seed=5)
    first = env.scenario
    names = {env.reset()[1]["scenario"] for _ in range(10)}
    assert names == {first.name}  # never a new scene: the pool holds the first one
    env.reset(seed=6)
    assert env.scenario is not first


def test_velocity_env_refuses_multi_robot_stage() -> None:
    env = VelocityEnv()
    with pytest.raises(ConfigError, match="one robot"):
        env.set_stage(["agents8"])


def test_frame_stack_keeps_the_newest_frames_oldest_first() -> None:
    fs = FrameStack(2, 1, n_frames=3)
    fs.reset(np.full((2, 2), 1, np.uint8), np.array([1.0], np.float32))
    fs.push(np.full((2, 2), 2, np.uint8), np.array([2.0], np.float32))
    obs = fs.observation()
    assert obs["costmap"][:, 0, 0].tolist() == [1, 1, 2]
    assert obs["goal"].tolist() == [1.0, 1.0, 2.0]
    for v in (3.0, 4.0):
        fs.push(np.full((2, 2), int(v), np.uint8), np.array([v], np.float32))
    assert fs.observation()["goal"].tolist() == [2.0, 3.0, 4.0]
    obs["goal"][:] = 0  # observations are copies
    assert fs.goals[0, 0] == 2.0


def test_info_carries_every_reward_term_and_their_sum() -> None:
    for env in (PathRLEnv({"families": ["static4"]}), VelocityEnv({"families": ["static4"]})):
        env.reset(seed=0)
        _, r, *_, info = env.step(np.zeros(env.action_space.shape, np.float32))
        scale = getattr(env.config, "reward_scale", 1.0)
        assert r == pytest.approx(scale * sum(info[k] for k in env.reward_terms))
        assert info["outcome"] is None or isinstance(info["outcome"], str)
