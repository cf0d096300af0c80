"""Self-play training: SelfPlayVecEnv and the trainer's run.peers option."""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from navkit.learned.multi_env import MultiRobotEnv, SelfPlayVecEnv
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig
from navkit.learned.trainer import build_config, load_plan, self_play_slots

from navkit.config import ConfigError


def _vec(families: tuple[str, ...], scenes: int, slots: int, seed: int) -> SelfPlayVecEnv:
    venv = SelfPlayVecEnv([MultiRobotEnv("path", families=families) for _ in range(scenes)], slots)
    venv.seed(seed)
    return venv


def test_one_robot_scenes_equal_a_dummy_vec_env() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = PathRLEnvConfig(families=("static4",))
    ref = DummyVecEnv([lambda: PathRLEnv(cfg), lambda: PathRLEnv(cfg)])
    ref.seed(3)
    sp = _vec(("static4",), 2, 1, 3)
    a, b = ref.reset(), sp.reset()
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(25):
        assert isinstance(a, dict) and isinstance(b, dict)
        for k in a:
            assert np.array_equal(a[k], b[k])
        act = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        a, ra, da, ia = ref.step(act)
        b, rb, db, ib = sp.step(act)
        assert np.array_equal(ra, rb) and np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert y["transition"] and np.array_equal(y["decision_action"], act[ib.index(y)])
            assert x.get("outcome") == y.get("outcome")
            if "terminal_observation" in x:
                ends += 1
                assert np.array_equal(
                    x["terminal_observation"]["costmap"], y["terminal_observation"]["costmap"]
                )
    assert ends > 0


def test_every_robot_decision_is_one_transition_with_its_own_action() -> None:
    """agents8: one transition per ended decision of every robot, carrying the action the
    robot decided with; idle robots show the observation they decided on."""
    venv = _vec(("agents8",), 1, 8, 1)
    obs = venv.reset()
    rng = np.random.default_rng(2)
    expected: list[np.ndarray | None] = [None] * 8
    decided_obs: list[Any] = [obs["costmap"][k].copy() for k in range(8)]
    transitions = [0] * 8
    steps = 0
    while steps < 60:
        act = rng.uniform(-1, 1, (8, 3)).astype(np.float32)
        for k in range(8):
            if expected[k] is None:
                expected[k] = act[k].copy()
        scene = venv.envs[0].scenario
        obs, _, _, infos = venv.step(act)
        steps += 1
        for k, info in enumerate(infos):
            if info["transition"]:
                transitions[k] += 1
                exp = expected[k]
                assert exp is not None and np.array_equal(info["decision_action"], exp)
                expected[k] = None
                decided_obs[k] = obs["costmap"][k].copy()
            elif venv.envs[0].scenario is scene and obs["costmap"][k].any():
                # a robot driving its path: the observation of its decision
                assert np.array_equal(obs["costmap"][k], decided_obs[k])
        if venv.envs[0].scenario is not scene:
            break
    assert sum(transitions) < 8 * steps  # robots decide on their own
    assert sum(t > 0 for t in transitions) == 8  # every robot's decisions feed the learner


def test_peers_option() -> None:
    base = {"run": {"curriculum": [{"name": "m", "families": ["agents8", "static4"]}]}}
    cfg = build_config("pathrl", base, "t.yaml")
    assert cfg.run.peers == "self_play" and self_play_slots(cfg) == 8
    straight = build_config("pathrl", {"run": {**base["run"], "peers": "straight"}}, "t.yaml")
    assert self_play_slots(straight) == 0
    assert self_play_slots(build_config("pathrl", {}, "t.yaml")) == 0  # static16 only
    # velocity SAC: agents8 only with self-play (Velocity-v0 drives one robot)
    assert self_play_slots(build_config("sac", base, "t.yaml")) == 8
    with pytest.raises(ConfigError, match="several robots"):
        build_config("sac", {"run": {**base["run"], "peers": "straight"}}, "t.yaml")
    nstep = build_config("sac", {**base, "sac": {"n_steps": 5}}, "t.yaml")  # per robot
    assert self_play_slots(nstep) == 8 and nstep.sac is not None and nstep.sac.n_steps == 5
    with pytest.raises(ConfigError, match=r"run\.peers: 'mirror' is not one of"):
        build_config("pathrl", {"run": {"peers": "mirror"}}, "t.yaml")


#: shipped models made by ``navkit train ALGO --config NAME`` from scratch
OWN_CONFIG_MODELS = {"pathrl/default"}


@pytest.mark.parametrize(
    "name",
    [
        f"{p.parent.name}/{p.stem}"
        for p in sorted((Path(__file__).parents[1] / "learned" / "configs").glob("*/*.yaml"))
        if p.stem != "quick"
    ],
)
def test_shipped_configs_say_how_their_peers_were_driven(name: str) -> None:
    """The models trained from scratch by their own config (its hash is the shipped model's;
    :data:`OWN_CONFIG_MODELS`) were trained in self-play; the other shipped models with
    straight-line peers, and every run of their configs says so."""
    from navkit.learned import model_store

    algo, model = name.split("/")
    plan = load_plan(model, algo)
    meta = model_store.read_metadata(model_store.model_folder(name), name)
    own = plan[-1].config.to_mapping()
    trained_by_config = meta.config_hash == model_store.content_hash(dict(own))
    assert trained_by_config == (name in OWN_CONFIG_MODELS)
    if trained_by_config:
        assert plan[-1].config.run.peers == "self_play"
    else:
        assert {lk.config.run.peers for lk in plan} == {"straight"}


@pytest.mark.slow
@pytest.mark.parametrize(("algo", "n_steps"), [("pathrl", 1), ("sac", 1), ("sac", 3)])
def test_self_play_training_stores_every_robots_transitions(
    algo: str, n_steps: int, tmp_path: Path
) -> None:
    import yaml
    from navkit.learned.trainer import train

    cfg = tmp_path / "sp.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "base": "quick",
                "run": {
                    "total_env_steps": 200,
                    "eval_every": 0,
                    "checkpoint_every": 0,
                    "eval_families": ["static4"],
                    "n_envs": 1,
                    "peers": "self_play",  # quick's base, second-difference, says straight
                    "curriculum": [{"name": "m", "families": ["agents8"]}],
                },
                "sac": {"n_steps": n_steps},
            }
        )
    )
    final = train(algo, cfg, tmp_path / "out", progress=False, resume=False)
    import json

    steps = json.loads((final / "metadata.json").read_text())["training"]["run_env_steps"]
    with open(tmp_path / "out" / "checkpoint" / "replay_buffer.pkl", "rb") as f:
        buf = pickle.load(f)
    assert buf.flat and buf.cols == 1
    assert buf.pos == steps >= 200  # one stored transition per counted env step
    # (read back, a run's open n-step windows are stored as time-outs)
    if n_steps > 1:
        k = np.round(np.log(buf.discounts[: buf.pos, 0]) / np.log(buf.gamma))
        assert set(k.tolist()) <= set(range(1, n_steps + 1)) and (k == n_steps).mean() > 0.5
    # transitions of several robots: decision actions differ, frames shared (~1 per transition)
    assert len({buf.actions[i, 0].tobytes() for i in range(buf.pos)}) == buf.pos
    assert buf.frames_written < 1.6 * buf.pos
