"""The multi-robot PettingZoo environment (navkit.learned.multi_env)."""

from __future__ import annotations

import hashlib
import warnings
from typing import Any

import numpy as np
import pytest
from navkit.learned.multi_env import MultiRobotEnv, agent_name
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig
from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig
from pettingzoo.test import parallel_api_test

from navkit.config import ConfigError
from navkit.scenarios import make_scenario


def _digest(obs: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(obs):
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()


def _rollout(env: MultiRobotEnv, seed: int, max_steps: int = 60) -> list[Any]:
    """(agent, obs digest, reward, terminated, truncated, outcome) of every agent and step."""
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    trace: list[Any] = [sorted((a, _digest(o)) for a, o in obs.items())]
    for _ in range(max_steps):
        if not env.agents:
            break
        acts = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents}
        obs, rew, term, trunc, info = env.step(acts)
        trace.append(
            sorted(
                (a, _digest(obs[a]), rew[a], term[a], trunc[a], info[a].get("outcome")) for a in obs
            )
        )
    return trace


@pytest.mark.parametrize("kind", ["path", "velocity"])
def test_parallel_api(kind: str) -> None:
    env = MultiRobotEnv(kind)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the API test's reset option {"options": 1}
        parallel_api_test(env, num_cycles=200)
    assert env.possible_agents == [agent_name(i) for i in range(8)]


@pytest.mark.parametrize("kind", ["path", "velocity"])
def test_same_seed_same_episode(kind: str) -> None:
    a = _rollout(MultiRobotEnv(kind), 5)
    b = _rollout(MultiRobotEnv(kind), 5)
    c = _rollout(MultiRobotEnv(kind), 6)
    assert a == b
    assert a[0] != c[0]


@pytest.mark.parametrize(
    ("kind", "single"),
    [
        ("path", PathRLEnv(PathRLEnvConfig(families=("static4",)))),
        ("velocity", VelocityEnv(VelocityEnvConfig(families=("static4",)))),
    ],
)
def test_one_robot_scene_equals_the_single_robot_env(kind: str, single: Any) -> None:
    """Robot 0 of a one-robot scene: the same observations, rewards and reward terms."""
    multi = MultiRobotEnv(kind, single.config, families=("static4",))
    o1, _ = single.reset(seed=11)
    om, _ = multi.reset(seed=11)
    assert _digest(o1) == _digest(om["robot_0"])
    rng = np.random.default_rng(0)
    for _ in range(400):
        act = rng.uniform(-1, 1, single.action_space.shape)
        o1, r1, te1, tr1, i1 = single.step(act)
        om, rm, tem, trm, im = multi.step({"robot_0": act})
        assert _digest(o1) == _digest(om["robot_0"])
        assert (r1, te1, tr1) == (rm["robot_0"], tem["robot_0"], trm["robot_0"])
        for term in single.reward_terms:
            assert i1[term] == im["robot_0"][term]
        if te1 or tr1:
            assert multi.agents == []
            break
    else:
        pytest.fail("no episode end in 400 steps")


def test_path_agents_decide_on_their_own() -> None:
    """Paths end at different times: non-deciding agents get reward 0 and their actions are
    ignored (the same world whatever they send)."""
    env = MultiRobotEnv("path")
    env.reset(seed=2)
    rng = np.random.default_rng(1)
    partial = False
    for _ in range(15):
        if not env.agents:
            break
        acts = {a: rng.uniform(-1, 1, 3) for a in env.agents}
        _, rew, term, trunc, info = env.step(acts)
        idle = [a for a in rew if not info[a]["deciding"] and not (term[a] or trunc[a])]
        for a in idle:
            assert rew[a] == 0.0 and "r_goal" not in info[a]
        partial = partial or (0 < len(idle) < len(rew))
        deciders = [a for a in rew if info[a]["deciding"]]
        for a in deciders:
            assert "r_curvature" in info[a] and info[a]["control_steps"] >= 0
    assert partial, "every agent decided at every step"

    def world_after(idle_action: float) -> list[Any]:
        env.reset(seed=2)
        r = np.random.default_rng(1)
        out = []
        deciding = set(env.agents)
        for _ in range(6):
            if not env.agents:
                break
            acts = {}
            for a in env.agents:
                x = r.uniform(-1, 1, 3)
                acts[a] = x if a in deciding else np.full(3, idle_action)
            obs, rew, _, _, info = env.step(acts)
            deciding = {a for a in env.agents if info[a]["deciding"]}
            out.append(sorted((a, _digest(o), rew[a]) for a, o in obs.items()))
        return out

    assert world_after(1.0) == world_after(-1.0)


def test_bad_actions_are_refused() -> None:
    env = MultiRobotEnv("velocity")
    with pytest.raises(ConfigError, match="before reset"):
        env.step({})
    env.reset(seed=0)
    acts = {a: np.zeros(2) for a in env.agents}
    with pytest.raises(ConfigError, match=r"agent\(s\) \['robot_9'\] not present"):
        env.step({**acts, "robot_9": np.zeros(2)})
    with pytest.raises(ConfigError, match="robot_3 is not finite"):
        env.step({**acts, "robot_3": np.array([0.0, np.nan])})
    with pytest.raises(ConfigError, match="shape"):
        env.step({**acts, "robot_3": np.zeros(3)})
    with pytest.raises(ConfigError, match=r"no action for deciding agent\(s\) \['robot_0'\]"):
        env.step({a: v for a, v in acts.items() if a != "robot_0"})
    with pytest.raises(ConfigError, match="unknown 'legs'"):
        MultiRobotEnv("legs")


def test_single_robot_env_refuses_a_multi_robot_scene() -> None:
    with pytest.raises(ConfigError, match=r"several robots.*MultiRobotEnv"):
        VelocityEnvConfig(families=("agents8",))
    env = VelocityEnv()
    with pytest.raises(ConfigError, match="has 8 robots; Velocity-v0 drives one robot"):
        env.reset(seed=0, options={"scenario": make_scenario("agents8", 0)})


def test_a_given_scenario_sets_the_agents() -> None:
    env = MultiRobotEnv("path", families=("static4",))
    assert env.possible_agents == ["robot_0"]
    obs, info = env.reset(seed=0, options={"scenario": make_scenario("agents8", 3)})
    assert env.agents == env.possible_agents == [agent_name(i) for i in range(8)]
    assert set(obs) == set(env.agents) and info["robot_7"]["scenario"].startswith("agents8")


def test_flat_observation_is_the_same_values_in_a_box() -> None:
    flat = MultiRobotEnv("velocity", flat_observation=True)
    plain = MultiRobotEnv("velocity")
    fo, _ = flat.reset(seed=4)
    po, _ = plain.reset(seed=4)
    space = flat.observation_space("robot_0")
    for a in po:
        want = np.concatenate([po[a]["costmap"].ravel(), po[a]["goal"]])
        assert np.array_equal(fo[a], want.astype(np.float32)) and space.contains(fo[a])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(flat, num_cycles=50)


@pytest.mark.slow
def test_docs_example_trains_through_supersuit() -> None:
    """docs/training.md's example: SB3 PPO on the ParallelEnv through SuperSuit."""
    ss = pytest.importorskip("supersuit")
    from stable_baselines3 import PPO

    env = MultiRobotEnv("velocity", families=("agents8",), flat_observation=True)
    venv = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(env))
    venv = ss.concat_vec_envs_v1(venv, 1, num_cpus=0, base_class="stable_baselines3")
    assert venv.num_envs == 8
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
