"""PPO and PSD self-play: the masked rollout buffer (navkit.learned.ppo_selfplay), its
collector, PSD's pedestrian map in the multi-robot env and the trainer's runs."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from navkit.learned import ppo_selfplay
from navkit.learned.multi_env import MultiRobotEnv, SelfPlayVecEnv
from navkit.learned.networks import policy_kwargs
from navkit.learned.ppo_selfplay import MaskedDictRolloutBuffer, use_masked_rollouts
from navkit.learned.trainer import (
    TrainConfig,
    build_config,
    build_model,
    sb3_kwargs,
    self_play_slots,
)
from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig

from navkit.config import ConfigError

SPACE = spaces.Dict(
    {
        "costmap": spaces.Box(0, 255, (1, 2, 2), dtype=np.uint8),
        "goal": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
    }
)
ACTIONS = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)


def _fill(
    buf: Any,
    rewards: np.ndarray,
    values: np.ndarray,
    dones: np.ndarray,
    masks: np.ndarray | None,
) -> None:
    """Steps of a tiny rollout: ``dones[t]`` is step t's transition done (SB3 stores it as
    step t+1's episode start)."""
    n_steps, n_envs = rewards.shape
    for t in range(n_steps):
        obs = {"costmap": np.full((n_envs, 1, 2, 2), t, np.uint8), "goal": np.zeros((n_envs, 2))}
        start = dones[t - 1] if t else np.zeros(n_envs, bool)
        extra = {} if masks is None else {"mask": masks[t]}
        buf.add(
            obs,
            np.zeros((n_envs, 2), np.float32),
            rewards[t],
            start,
            th.tensor(values[t]),
            th.zeros(n_envs),
            **extra,
        )


def _hand_gae(
    r: list[float], v: list[float], d: list[bool], last: float, gamma: float, lam: float
) -> list[float]:
    """GAE over one slot's transitions in order (scalars); ``last``: the bootstrap value
    after the last one."""
    out = [0.0] * len(r)
    gae = 0.0
    nxt = last
    for k in reversed(range(len(r))):
        nonterm = 0.0 if d[k] else 1.0
        delta = r[k] + gamma * nxt * nonterm - v[k]
        gae = delta + gamma * lam * nonterm * gae
        out[k] = gae
        nxt = v[k]
    return out


def test_masked_gae_equals_hand_computed_gae() -> None:
    gamma, lam = 0.9, 0.8
    rng = np.random.default_rng(0)
    n_steps, n_envs = 6, 3
    rewards = rng.uniform(-1, 1, (n_steps, n_envs)).astype(np.float32)
    values = rng.uniform(-1, 1, (n_steps, n_envs)).astype(np.float32)
    last = np.array([0.5, -0.25, 0.75], np.float32)
    dones = np.zeros((n_steps, n_envs), bool)
    masks = np.ones((n_steps, n_envs), bool)
    # slot 0: an episode ends at step 2, the next one runs to the rollout end (bootstrap)
    dones[2, 0] = True
    # slot 1: its robot ends at step 1; steps 2-4 are masked (the scene goes on), the next
    # episode starts at step 5
    dones[1, 1] = True
    masks[2:5, 1] = False
    # slot 2: masked steps between transitions and after the last one
    masks[[1, 4, 5], 2] = False
    buf = MaskedDictRolloutBuffer(n_steps, SPACE, ACTIONS, "cpu", lam, gamma, n_envs)
    _fill(buf, rewards, values, dones, masks)
    buf.compute_returns_and_advantage(th.tensor(last), dones[-1])

    assert buf.transitions == int(masks.sum()) == 12
    # slot 1 by hand: A1 = r1 - V1 (done), A0 = r0 + g V1 - V0 + g l A1; A5 bootstraps
    r, v = rewards[:, 1], values[:, 1]
    a1 = r[1] - v[1]
    a0 = r[0] + gamma * v[1] - v[0] + gamma * lam * a1
    a5 = r[5] + gamma * last[1] - v[5]
    np.testing.assert_allclose(buf.advantages[[0, 1, 5], 1], [a0, a1, a5], rtol=1e-6)
    for k in range(n_envs):
        steps = np.flatnonzero(masks[:, k])
        want = _hand_gae(
            [float(rewards[t, k]) for t in steps],
            [float(values[t, k]) for t in steps],
            [bool(dones[t, k]) for t in steps],
            float(last[k]),
            gamma,
            lam,
        )
        np.testing.assert_allclose(buf.advantages[steps, k], want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(
            buf.returns[steps, k], buf.advantages[steps, k] + values[steps, k]
        )
    assert not buf.advantages[~masks].any() and not buf.returns[~masks].any()

    # every step a transition: SB3's DictRolloutBuffer, bit for bit, and the same minibatches
    from stable_baselines3.common.buffers import DictRolloutBuffer

    ref = DictRolloutBuffer(n_steps, SPACE, ACTIONS, "cpu", lam, gamma, n_envs)
    full = MaskedDictRolloutBuffer(n_steps, SPACE, ACTIONS, "cpu", lam, gamma, n_envs)
    _fill(ref, rewards, values, dones, None)
    _fill(full, rewards, values, dones, None)
    ref.compute_returns_and_advantage(th.tensor(last), dones[-1])
    full.compute_returns_and_advantage(th.tensor(last), dones[-1])
    assert np.array_equal(ref.advantages, full.advantages)
    assert np.array_equal(ref.returns, full.returns)
    np.random.seed(3)  # noqa: NPY002 - SB3's minibatch RNG
    a = [b.advantages.numpy() for b in ref.get(4)]
    np.random.seed(3)  # noqa: NPY002 - SB3's minibatch RNG
    b = [b.advantages.numpy() for b in full.get(4)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    # masked steps never come out of get(): the masked buffer's minibatches hold its
    # transitions, each once per epoch
    got = np.concatenate([s.observations["costmap"][:, 0, 0, 0].numpy() for s in buf.get(5)])
    assert sorted(got.tolist()) == sorted(np.nonzero(masks.T)[1].tolist())


def _cfg(algo: str = "ppo", seed: int = 4) -> TrainConfig:
    return build_config(
        algo,
        {
            "run": {
                "seed": seed,
                "n_envs": 1,
                "curriculum": [{"name": "m", "families": ["agents8"]}],
            },
            "env": {"time_limit": 2.0, "reward_scale": 0.01, "pedestrian_map": algo == "psd"},
            "network": {"features_dim": 32, "net_arch": [32], "channels": [4, 8, 8]},
            "ppo": {"n_steps": 24, "batch_size": 64, "n_epochs": 2},
        },
        "t.yaml",
    )


def _mixed_model(cfg: TrainConfig, callback: Any = None) -> Any:
    """A self-play PPO model on one agents8 scene and one static4 scene (7 unused slots),
    time limit 2 s (robots end within a rollout), with one rollout collected."""
    from stable_baselines3.common.logger import configure

    scenes = [MultiRobotEnv("velocity", cfg.env, (f,)) for f in ("agents8", "static4")]
    model = build_model(cfg, SelfPlayVecEnv(scenes, 8))
    model.set_logger(configure(None, []))
    _, callback = model._setup_learn(10**6, callback=callback)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
    return model


def _params(model: Any) -> dict[str, th.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_masked_steps_have_no_effect_on_the_update() -> None:
    """Rewards, values, observations, actions and log-probabilities of masked steps changed:
    the same advantages at the transitions and the same parameters after PPO's update; a
    transition's reward changed: other parameters (the test can fail)."""
    model = _mixed_model(_cfg())
    buf = model.rollout_buffer
    masks = buf.masks.copy()
    assert 0 < buf.transitions < masks.size and not masks[:, 9:].any()  # static4: slot 8 only
    # the collector's rollout-end values (one forward over the live slots)
    last = ppo_selfplay._last_values(model, model._last_obs, ppo_selfplay._live(model.env))
    dones = model._last_episode_starts.copy()
    state = (
        copy.deepcopy(model.policy.state_dict()),
        copy.deepcopy(model.policy.optimizer.state_dict()),
    )
    saved = copy.deepcopy(buf)

    def update(b: MaskedDictRolloutBuffer) -> dict[str, th.Tensor]:
        model.policy.load_state_dict(state[0])
        model.policy.optimizer.load_state_dict(state[1])
        model.rollout_buffer = b
        np.random.seed(0)  # noqa: NPY002 - SB3's minibatch RNG
        th.manual_seed(0)
        model.train()
        return _params(model)

    before = update(copy.deepcopy(saved))
    rng = np.random.default_rng(1)
    junk = copy.deepcopy(saved)
    off = ~masks
    junk.rewards[off] = rng.uniform(-50, 50, off.sum())
    junk.values[off] = rng.uniform(-50, 50, off.sum())
    junk.log_probs[off] = rng.uniform(-50, 0, off.sum())
    junk.actions[off] = rng.uniform(-1, 1, (off.sum(), 2))
    junk.observations["costmap"][off] = rng.integers(
        0, 256, junk.observations["costmap"][off].shape
    )
    junk.observations["goal"][off] = rng.uniform(-1, 1, junk.observations["goal"][off].shape)
    junk.compute_returns_and_advantage(last, dones)
    assert np.array_equal(junk.advantages[masks], saved.advantages[masks])
    after = update(junk)
    assert all(th.equal(before[k], after[k]) for k in before)

    moved = copy.deepcopy(saved)
    t, k = np.argwhere(masks)[len(np.argwhere(masks)) // 2]
    moved.rewards[t, k] += 5.0
    moved.compute_returns_and_advantage(last, dones)
    changed = update(moved)
    assert any(not th.equal(before[n], changed[n]) for n in before)


def test_bootstraps_at_time_outs_and_at_the_rollout_end() -> None:
    """A robot's time-out: its reward plus gamma V(terminal observation), and the recursion
    cut there; a robot still running at the rollout end: bootstrapped with the value of its
    current observation; a robot that ended: cut at its last transition."""
    from stable_baselines3.common.callbacks import BaseCallback

    steps: list[tuple[np.ndarray, list[dict[str, Any]]]] = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:  # before the collector adds the time-out bootstrap
            steps.append((np.array(self.locals["rewards"]), list(self.locals["infos"])))
            return True

    model = _mixed_model(_cfg(), Record())
    buf = model.rollout_buffer
    gamma = model.gamma
    timeouts = 0
    for t, (raw, infos) in enumerate(steps):
        for k, info in enumerate(infos):
            assert info["transition"] == buf.masks[t, k]
            if not info.get("TimeLimit.truncated"):
                continue
            timeouts += 1
            term = model.policy.obs_to_tensor(info["terminal_observation"])[0]
            with th.no_grad():
                v_term = model.policy.predict_values(term)[0]
            want = np.float32(raw[k]) + np.float32(gamma * v_term.item())
            assert buf.rewards[t, k] == pytest.approx(want, abs=1e-6)
            assert buf.advantages[t, k] == buf.rewards[t, k] - buf.values[t, k]  # cut
    assert timeouts >= 2  # the agents8 robots still running at 2 s, the static4 robot
    last = ppo_selfplay._last_values(model, model._last_obs, ppo_selfplay._live(model.env))
    t = len(steps) - 1
    live = ppo_selfplay._live(model.env)
    assert live is not None
    for k in range(buf.n_envs):
        if not buf.masks[t, k]:
            continue
        nxt = 0.0 if model._last_episode_starts[k] else gamma * float(last[k])
        want = buf.rewards[t, k] + nxt - buf.values[t, k]
        assert buf.advantages[t, k] == pytest.approx(want, abs=1e-6)
        assert live[k] or model._last_episode_starts[k]
    assert buf.masks[t].any() and not model._last_episode_starts[buf.masks[t]].all()


def test_same_seed_same_rollouts() -> None:
    a, b = _mixed_model(_cfg("psd")), _mixed_model(_cfg("psd"))
    c = _mixed_model(_cfg("psd", seed=5))
    ba, bb = a.rollout_buffer, b.rollout_buffer
    for name in ("actions", "rewards", "values", "log_probs", "advantages", "masks"):
        assert np.array_equal(getattr(ba, name), getattr(bb, name)), name
    for key in ba.observations:
        assert np.array_equal(ba.observations[key], bb.observations[key])
    assert not np.array_equal(ba.actions, c.rollout_buffer.actions)
    # the pedestrian map: the 6-channel input, other robots drawn
    assert ba.observations["costmap"].shape[2] == 6 and ba.observations["costmap"][:, :8, 3].any()
    np.random.seed(0)  # noqa: NPY002 - SB3's minibatch RNG
    a.train()
    np.random.seed(0)  # noqa: NPY002 - SB3's minibatch RNG
    b.train()
    pa, pb = _params(a), _params(b)
    assert all(th.equal(pa[k], pb[k]) for k in pa)


def test_one_robot_scene_in_self_play_slots_equals_the_velocity_env() -> None:
    """A one-robot scene (dyn4x4: moving obstacles; PSD's map) in the 8 slots of a self-play
    env: slot 0 gives the single-robot env's transitions for the same actions, and the
    other slots none."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = VelocityEnvConfig(families=("dyn4x4",), time_limit=3.0, pedestrian_map=True)
    ref = DummyVecEnv([lambda: VelocityEnv(cfg)])
    sp = SelfPlayVecEnv([MultiRobotEnv("velocity", cfg, ("dyn4x4",))], 8)
    ref.seed(7)
    sp.seed(7)
    a, b = ref.reset(), sp.reset()
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(70):
        assert isinstance(a, dict) and isinstance(b, dict)
        for key in a:
            assert np.array_equal(a[key][0], b[key][0]) and not b[key][1:].any()
        act = rng.uniform(-1, 1, (8, 2)).astype(np.float32)
        a, ra, da, ia = ref.step(act[:1])
        b, rb, db, ib = sp.step(act)
        assert ra[0] == rb[0] and da[0] == db[0] and ib[0]["transition"]
        assert not any(i["transition"] for i in ib[1:]) and not rb[1:].any()
        for name in ("outcome", "r_progress", "clearance", "TimeLimit.truncated"):
            assert ia[0].get(name) == ib[0].get(name)
        if "terminal_observation" in ia[0]:
            ends += 1
            for key in a:
                assert np.array_equal(
                    ia[0]["terminal_observation"][key], ib[0]["terminal_observation"][key]
                )
    assert ends >= 2


class _CountTransitions:
    """The trainer's self-play count: env steps are robot transitions."""

    def __new__(cls) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        class Count(BaseCallback):
            def _on_step(self) -> bool:
                infos = self.locals["infos"]
                made = sum(bool(i.get("transition", True)) for i in infos)
                self.model.num_timesteps += made - len(infos)
                return True

        return Count()


@pytest.mark.parametrize("scenes, slots", [(2, 1), (1, 8)])
def test_one_robot_scenes_train_as_sb3_ppo(scenes: int, slots: int) -> None:
    """One-robot scenes in self-play (one slot each, or in the 8 slots of a multi-robot
    run): the masked collector and buffer train exactly as SB3's PPO on a DummyVecEnv of
    the single-robot env, bit for bit: the learner's robot gets the same actions,
    transitions, advantages and the same parameters after two updates."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = build_config(
        "ppo",
        {
            "run": {"seed": 2, "n_envs": scenes, "peers": "straight"},
            "env": {"families": ["static4"], "time_limit": 1.5, "reward_scale": 0.01},
            "network": {"features_dim": 32, "net_arch": [32], "channels": [4, 8, 8]},
            "ppo": {"n_steps": 20, "batch_size": 16, "n_epochs": 2},
        },
        "t.yaml",
    )

    def ppo(env: Any, masked: bool) -> Any:
        extra = {"rollout_buffer_class": MaskedDictRolloutBuffer} if masked else {}
        model = PPO(
            "MultiInputPolicy",
            env,
            **sb3_kwargs(cfg),
            **extra,
            policy_kwargs=policy_kwargs(32, (32,), True, (4, 8, 8)) | {"net_arch": [32]},
            seed=cfg.run.seed,
            device="cpu",
        )
        if masked:
            use_masked_rollouts(model)
        # built and trained before the next model draws from the seeded RNGs
        model.learn(40 * scenes, callback=_CountTransitions())
        return model

    ref = ppo(DummyVecEnv([lambda: VelocityEnv(cfg.env) for _ in range(scenes)]), False)
    envs = [MultiRobotEnv("velocity", cfg.env, ("static4",)) for _ in range(scenes)]
    sp = ppo(SelfPlayVecEnv(envs, slots), True)
    assert ref.num_timesteps == sp.num_timesteps == 40 * scenes
    rb, sb = ref.rollout_buffer, sp.rollout_buffer
    assert rb.episode_starts.any()  # episodes ended inside the rollouts
    mine = np.arange(scenes) * slots  # the learner's robot of each scene: slot 0
    assert sb.masks[:, mine].all() and sb.transitions == 20 * scenes
    assert np.array_equal(rb.rewards, sb.rewards[:, mine])  # (steps, envs)
    for name in ("actions", "values", "log_probs", "advantages", "returns"):
        # flattened by get(): (envs x steps) rows, env-major
        a = getattr(rb, name).reshape(scenes, 20, -1)
        b = getattr(sb, name).reshape(scenes * slots, 20, -1)[mine]
        assert np.array_equal(a, b), name
    for key in rb.observations:
        a = rb.observations[key].reshape(scenes, 20, -1)
        assert np.array_equal(a, sb.observations[key].reshape(scenes * slots, 20, -1)[mine])
    pr, ps = _params(ref), _params(sp)
    assert all(th.equal(pr[k], ps[k]) for k in pr)


def test_self_play_options() -> None:
    base = {"run": {"curriculum": [{"name": "m", "families": ["agents8", "static4"]}]}}
    for algo in ("ppo", "psd"):
        data = {**base, "env": {"pedestrian_map": algo == "psd"}}
        assert self_play_slots(build_config(algo, data, "t.yaml")) == 8
        straight = {**data, "run": {**base["run"], "peers": "straight"}}
        with pytest.raises(
            ConfigError, match=r"run\.curriculum\.m: families: .*several robots"
        ) as e:
            build_config(algo, straight, "t.yaml")
        assert str(e.value).endswith("(run.peers: self_play trains on every robot of such a scene)")
        with pytest.raises(ConfigError, match=r"run\.eval_families: families: .*several robots"):
            build_config(algo, {**data, "run": {**base["run"], "eval_families": ["agents8"]}}, "t")
    # masked rollouts need every robot to decide every step: path scenes are refused
    from stable_baselines3 import PPO

    path = SelfPlayVecEnv([MultiRobotEnv("path")], 8)
    model = PPO("MultiInputPolicy", path, n_steps=8, batch_size=8, device="cpu")
    with pytest.raises(ConfigError, match="not MaskedDictRolloutBuffer") as e:
        use_masked_rollouts(model)
    assert "\n" not in str(e.value)
    model = PPO(
        "MultiInputPolicy",
        path,
        n_steps=8,
        batch_size=8,
        device="cpu",
        rollout_buffer_class=MaskedDictRolloutBuffer,
    )
    with pytest.raises(ConfigError, match=r"PPO self-play: scenes of the \['path'\] action") as e:
        use_masked_rollouts(model)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("algo", ["ppo", "psd"])
def test_quick_self_play_run_counts_robot_transitions(
    algo: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``quick`` with agents8 (and static4) in self-play: the run completes, its env steps
    are the robots' transitions, and the final model loads as the planner's PPO model."""
    import yaml
    from navkit.learned.trainer import train
    from navkit.learned.velocity_planners import load_policy

    counted = {"transitions": 0, "slot_steps": 0, "steps": 0}
    step_wait = SelfPlayVecEnv.step_wait

    def counting(self: SelfPlayVecEnv) -> Any:
        out = step_wait(self)
        counted["transitions"] += sum(bool(i["transition"]) for i in out[3])
        counted["slot_steps"] += self.num_envs
        counted["steps"] += 1
        return out

    monkeypatch.setattr(SelfPlayVecEnv, "step_wait", counting)
    cfg = tmp_path / "sp.yaml"
    run = {
        "total_env_steps": 300,
        "eval_every": 0,
        "checkpoint_every": 0,
        "peers": "self_play",
        "curriculum": [{"name": "m", "families": ["agents8", "static4"]}],
    }
    cfg.write_text(
        yaml.safe_dump(
            {
                "base": "quick",
                "run": run,
                "env": {"time_limit": 3.0},
                "ppo": {"n_steps": 16, "batch_size": 64},
            }
        )
    )
    final = train(algo, cfg, tmp_path / "out", progress=False, resume=False)
    meta = json.loads((final / "metadata.json").read_text())
    steps = meta["training"]["run_env_steps"]
    assert steps == counted["transitions"] >= 300
    assert counted["steps"] < steps < counted["slot_steps"]  # several robots; masked slots
    assert meta["model_class"] == "PPO"
    policy = load_policy(algo, final)
    assert policy.model.observation_space["costmap"].shape[0] == (6 if algo == "psd" else 3)


def test_pedestrian_map_in_the_multi_robot_env_is_the_planners() -> None:
    """PSD in agents8: each robot's pedestrian channels are those a deployed planner builds
    from ``Simulation.observe`` (the other robots drawn beside the pedestrians)."""
    from navkit.learned.psd import PedestrianMapRenderer

    env = MultiRobotEnv("velocity", VelocityEnvConfig(pedestrian_map=True), ("agents8",))
    obs, _ = env.reset(seed=0)
    sim = env.env.sim
    assert sim is not None
    draw = PedestrianMapRenderer(env.env.sensor, env.env.config.pedestrian_speed_scale)
    rng = np.random.default_rng(0)
    drawn = 0
    for _ in range(15):
        for a in env.agents:
            i = int(a.split("_")[1])
            seen = sim.observe(i).agents
            want = draw.render(*sim.sensor_pose(i), seen.positions, seen.velocities, seen.radii)
            assert np.array_equal(obs[a]["costmap"][3:], want)
            drawn += int(want[0].any())
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    assert drawn > 0  # robots saw other robots
