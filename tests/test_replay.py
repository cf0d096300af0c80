"""DictNStepReplayBuffer against hand-computed n-step returns."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from navkit.learned.replay import DictNStepReplayBuffer

GAMMA = 0.9


def _buffer(n_steps: int, size: int = 16) -> DictNStepReplayBuffer:
    obs_space = spaces.Dict({"x": spaces.Box(-100.0, 100.0, (1,), np.float32)})
    act_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
    return DictNStepReplayBuffer(
        size, obs_space, act_space, device="cpu", n_envs=1, n_steps=n_steps, gamma=GAMMA
    )


def _add(buf: DictNStepReplayBuffer, t: int, reward: float, done: bool, timeout: bool) -> None:
    obs = {"x": np.array([[t]], np.float32)}
    nxt = {"x": np.array([[t + 0.5]], np.float32)}
    info = [{"TimeLimit.truncated": True}] if timeout else [{}]
    buf.add(obs, nxt, np.array([[0.0]]), np.array([reward]), np.array([done]), info)


def _sample(buf: DictNStepReplayBuffer, t: int) -> tuple[float, float, float, float]:
    s = buf._get_samples(np.array([t]))
    assert s.discounts is not None
    return (
        float(s.rewards[0, 0]),
        float(s.discounts[0, 0]),
        float(s.dones[0, 0]),
        float(s.next_observations["x"][0, 0]),
    )


def test_full_window_sums_n_discounted_rewards() -> None:
    buf = _buffer(3)
    for t in range(6):
        _add(buf, t, reward=t + 1.0, done=False, timeout=False)
    r, disc, done, nxt = _sample(buf, 1)
    assert r == pytest.approx(2.0 + GAMMA * 3.0 + GAMMA**2 * 4.0)
    assert disc == pytest.approx(GAMMA**3)
    assert done == 0.0
    assert nxt == 3.5  # s' of transition 1 + 2


def test_window_stops_at_a_terminal_step() -> None:
    buf = _buffer(4)
    rewards = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    for t, r in enumerate(rewards):
        _add(buf, t, reward=r, done=(t == 2), timeout=False)
    r, disc, done, nxt = _sample(buf, 1)
    assert r == pytest.approx(2.0 + GAMMA * 3.0)  # stops at the terminal step 2
    assert disc == pytest.approx(GAMMA**2)
    assert done == 1.0
    assert nxt == 2.5


def test_time_out_ends_the_window_but_bootstraps() -> None:
    buf = _buffer(4)
    for t in range(6):
        _add(buf, t, reward=1.0, done=(t == 2), timeout=(t == 2))
    r, disc, done, nxt = _sample(buf, 0)
    assert r == pytest.approx(1.0 + GAMMA + GAMMA**2)
    assert disc == pytest.approx(GAMMA**3)
    assert done == 0.0  # a time-out is not a terminal state
    assert nxt == 2.5


def test_window_never_reads_past_the_newest_transition() -> None:
    buf = _buffer(5)
    for t in range(3):
        _add(buf, t, reward=1.0, done=False, timeout=False)
    r, disc, _, nxt = _sample(buf, 1)
    assert r == pytest.approx(1.0 + GAMMA)  # transitions 1 and 2 only
    assert disc == pytest.approx(GAMMA**2)
    assert nxt == 2.5
    assert not buf.timeouts[2].any()  # the temporary mark is undone


def test_one_step_matches_the_plain_dict_buffer() -> None:
    buf = _buffer(1)
    for t in range(4):
        _add(buf, t, reward=float(t), done=(t == 3), timeout=False)
    for t in range(4):
        r, disc, done, nxt = _sample(buf, t)
        assert r == pytest.approx(float(t)) and disc == pytest.approx(GAMMA)
        assert (done, nxt) == (float(t == 3), t + 0.5)


def test_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="n_steps"):
        _buffer(0)


def test_sac_n_steps_config_trains_on_n_step_targets() -> None:
    """``sac.n_steps`` > 1 gives the SAC model the n-step buffer, and its update uses the
    buffer's discounts (a gradient step runs on a filled buffer)."""
    import dataclasses

    from navkit.learned import trainer as tr
    from navkit.learned.curriculum import CurriculumTracker

    base = tr.load_plan("quick", "sac")[-1].config
    assert base.sac is not None
    cfg = dataclasses.replace(
        base,
        run=dataclasses.replace(base.run, n_envs=1, vec="dummy"),
        sac=dataclasses.replace(base.sac, n_steps=4, learning_starts=50, buffer_size=500),
    )
    assert cfg.sac is not None
    env = tr.make_vec_env(cfg, CurriculumTracker(cfg.curriculum), 0)
    model = tr.build_model(cfg, env)
    assert isinstance(model.replay_buffer, DictNStepReplayBuffer)
    assert model.replay_buffer.n_steps == 4 and model.replay_buffer.gamma == cfg.sac.gamma
    model.learn(120)
    sample = model.replay_buffer.sample(16)
    assert sample.discounts is not None
    # each discount is gamma^k for a window of k = 1..4 steps
    k = np.log(sample.discounts.numpy()) / np.log(cfg.sac.gamma)
    assert np.allclose(k, np.round(k), atol=1e-4)
    assert 1 - 1e-4 <= k.min() and k.max() <= 4 + 1e-4
    env.close()
    with pytest.raises(Exception, match="n_steps"):
        tr.build_config("sac", {"sac": {"n_steps": 0}}, "config")
