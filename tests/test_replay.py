"""DictNStepReplayBuffer against hand-computed n-step returns."""

from __future__ import annotations

from typing import Any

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


# -- FrameReplayBuffer -------------------------------------------------------------------------

FRAME_N = 12  # costmap side of the synthetic frames


def _frame_spaces() -> tuple[spaces.Dict, spaces.Box]:
    obs = spaces.Dict(
        {
            "costmap": spaces.Box(0, 255, (3, FRAME_N, FRAME_N), np.uint8),
            "goal": spaces.Box(-10.0, 10.0, (9,), np.float32),
        }
    )
    return obs, spaces.Box(-1.0, 1.0, (3,), np.float32)


def _fill(buffers: list, n_envs: int, steps: int, seed: int, max_len: int = 6) -> None:
    """Path-style frame stacks (FrameStack, as the environments build them) of ``n_envs``
    envs with episodes of random length, added to every buffer (SB3's add arguments; the
    last transition of an episode has done, a time-out now and then)."""
    from navkit.learned.env_base import FrameStack

    rng = np.random.default_rng(seed)
    stacks = [FrameStack(FRAME_N, 3) for _ in range(n_envs)]
    left = [0] * n_envs

    def frame() -> tuple[np.ndarray, np.ndarray]:
        return (
            rng.integers(0, 256, (FRAME_N, FRAME_N), dtype=np.uint8),
            rng.normal(size=3).astype(np.float32),
        )

    for _ in range(steps):
        obs, nxt, done, infos = [], [], [], []
        for e in range(n_envs):
            if left[e] == 0:
                stacks[e].reset(*frame())
                left[e] = int(rng.integers(1, max_len + 1))
            obs.append(stacks[e].observation())
            stacks[e].push(*frame())
            nxt.append(stacks[e].observation())
            left[e] -= 1
            done.append(left[e] == 0)
            infos.append({"TimeLimit.truncated": bool(left[e] == 0 and rng.uniform() < 0.3)})
        o = {k: np.stack([x[k] for x in obs]) for k in obs[0]}
        n = {k: np.stack([x[k] for x in nxt]) for k in nxt[0]}
        act = rng.uniform(-1, 1, (n_envs, 3)).astype(np.float32)
        rew = rng.normal(size=n_envs).astype(np.float32)
        for b in buffers:
            b.add(
                {k: v.copy() for k, v in o.items()},
                {k: v.copy() for k, v in n.items()},
                act,
                rew,
                np.array(done),
                infos,
            )


def _same_samples(a: Any, b: Any) -> None:
    for k in a.observations:
        assert np.array_equal(a.observations[k].numpy(), b.observations[k].numpy()), k
        assert np.array_equal(a.next_observations[k].numpy(), b.next_observations[k].numpy()), k
    for f in ("actions", "rewards", "dones"):
        assert np.array_equal(getattr(a, f).numpy(), getattr(b, f).numpy()), f


@pytest.mark.parametrize("n_envs", [1, 3])
def test_frame_buffer_samples_equal_the_plain_buffer(n_envs: int) -> None:
    """A fixed fill (wrapped around once): the same batches as SB3's DictReplayBuffer of full
    stacks, drawn from the same seed, with about one stored frame per transition."""
    from navkit.learned.replay import FrameReplayBuffer
    from stable_baselines3.common.buffers import DictReplayBuffer

    obs_space, act_space = _frame_spaces()
    size = 50
    plain = DictReplayBuffer(size, obs_space, act_space, device="cpu", n_envs=n_envs)
    shared = FrameReplayBuffer(
        size, obs_space, act_space, device="cpu", n_envs=n_envs, frame_ratio=2.0
    )
    _fill([plain, shared], n_envs, 80, seed=4)
    assert shared.full and shared.pos == plain.pos
    for s in range(5):
        np.random.seed(s)  # noqa: NPY002 - SB3 samples with numpy's global RNG
        a = plain.sample(32)
        np.random.seed(s)  # noqa: NPY002
        b = shared.sample(32)
        _same_samples(a, b)
    # episodes of 1..6 transitions: (L + 1) / L frames each, 1.4 on average; never 3 or 6
    per_transition = shared.frames_written / (80 * n_envs)
    assert 1.0 < per_transition < 1.7


def test_frame_buffer_never_samples_a_transition_that_lost_a_frame() -> None:
    """With fewer frames kept than the transitions need, every sampled transition is still
    one that was added, whole (matched by its unique action)."""
    from navkit.learned.replay import FrameReplayBuffer
    from stable_baselines3.common.buffers import DictReplayBuffer

    obs_space, act_space = _frame_spaces()
    plain = DictReplayBuffer(300, obs_space, act_space, device="cpu", n_envs=2)
    shared = FrameReplayBuffer(40, obs_space, act_space, device="cpu", n_envs=2, frame_ratio=1.0)
    _fill([plain, shared], 2, 100, seed=7, max_len=2)
    assert shared.frames_written > shared.frame_capacity + 40  # frames were overwritten
    whole = {
        plain.actions[t, e].tobytes(): (
            plain.observations["costmap"][t, e],
            plain.next_observations["costmap"][t, e],
        )
        for t in range(plain.pos)
        for e in range(2)
    }
    np.random.seed(0)  # noqa: NPY002
    s = shared.sample(256)
    for i in range(256):
        cm, ncm = whole[s.actions[i].numpy().tobytes()]
        assert np.array_equal(s.observations["costmap"][i].numpy(), cm)
        assert np.array_equal(s.next_observations["costmap"][i].numpy(), ncm)


def test_frame_buffer_flat_keeps_only_the_marked_transitions() -> None:
    """``flat``: slots whose info says ``transition: False`` are not stored; the others are
    stored one after the other."""
    from navkit.learned.replay import FrameReplayBuffer

    obs_space, act_space = _frame_spaces()
    buf = FrameReplayBuffer(10, obs_space, act_space, device="cpu", n_envs=3, flat=True)
    cm = np.zeros((3, 3, FRAME_N, FRAME_N), np.uint8)
    goal = np.zeros((3, 9), np.float32)
    act = np.arange(9, dtype=np.float32).reshape(3, 3) / 10
    infos = [{"transition": False}, {}, {"transition": True}]
    buf.add(
        {"costmap": cm, "goal": goal},
        {"costmap": cm + 1, "goal": goal},
        act,
        np.array([1.0, 2.0, 3.0]),
        np.zeros(3),
        infos,
    )
    assert buf.pos == 2 and buf.cols == 1
    assert buf.rewards[:2, 0].tolist() == [2.0, 3.0]
    assert np.allclose(buf.actions[1, 0], act[2])
    assert buf.frames_written == 4  # per stored transition: its zero frame and its one frame


# -- FrameReplayBuffer, flat, n-step returns -------------------------------------------------


class _Recorder:
    """Takes SB3's add arguments and keeps each env's transitions in order."""

    def __init__(self, n_envs: int) -> None:
        self.steps: list[list[tuple[bytes, float, bool, bool, np.ndarray]]] = [
            [] for _ in range(n_envs)
        ]

    def add(self, obs: Any, nxt: Any, act: Any, rew: Any, done: Any, infos: Any) -> None:
        for e, steps in enumerate(self.steps):
            timeout = bool(infos[e].get("TimeLimit.truncated", False))
            steps.append(
                (act[e].tobytes(), float(rew[e]), bool(done[e]), timeout, nxt["costmap"][e])
            )


def _expected_nstep(rec: _Recorder, n: int, gamma: float) -> dict[bytes, tuple]:
    """Per action (unique): return, next frames, done (terminal, not time-out), discount,
    with the window cut at the env's episode end; transitions whose window is still open at
    the end of the record are left out (they have not been stored)."""
    out: dict[bytes, tuple] = {}
    for steps in rec.steps:
        for t in range(len(steps)):
            ret = 0.0
            for k in range(n):
                if t + k >= len(steps):
                    break
                _, r, d, to, ncm = steps[t + k]
                ret += gamma**k * r
                if d or to or k == n - 1:
                    out[steps[t][0]] = (ret, ncm, float(d and not to), gamma ** (k + 1))
                    break
    return out


def test_flat_buffer_stores_each_slots_own_n_step_returns() -> None:
    """Three slots interleaved in one column: every stored transition carries the n-step
    return, next observation, done and discount of its own slot's sequence (computed by
    hand), never another slot's; the transitions still waiting are the open windows."""
    from navkit.learned.replay import FrameReplayBuffer

    obs_space, act_space = _frame_spaces()
    n, gamma = 3, 0.9
    buf = FrameReplayBuffer(
        500, obs_space, act_space, device="cpu", n_envs=3, flat=True, n_steps=n, gamma=gamma
    )
    rec = _Recorder(3)
    _fill([buf, rec], 3, 41, seed=11)
    expected = _expected_nstep(rec, n, gamma)
    waiting = sum(len(w) for w in buf._window)
    assert buf.pos == len(expected) == 3 * 41 - waiting
    assert 0 < waiting <= 3 * (n - 1)
    assert buf.discounts is not None
    ks = set()
    for i in range(buf.pos):
        ret, ncm, done, disc = expected[buf.actions[i, 0].tobytes()]
        assert buf.rewards[i, 0] == pytest.approx(ret, rel=1e-5, abs=1e-6)
        stored_done = buf.dones[i, 0] * (1 - buf.timeouts[i, 0])
        assert stored_done == done
        assert buf.discounts[i, 0] == pytest.approx(disc, rel=1e-6)
        frames = buf.frames[buf.next_ids[i, 0] % buf.frame_capacity]
        assert np.array_equal(frames, ncm)
        ks.add(round(np.log(disc) / np.log(gamma)))
    assert ks == {1, 2, 3}  # windows cut by episode ends and full ones
    np.random.seed(0)  # noqa: NPY002
    s = buf.sample(64)  # the critic's discount comes with every sample
    assert s.discounts is not None
    k = np.log(s.discounts.numpy()) / np.log(gamma)
    assert np.allclose(k, np.round(k), atol=1e-4) and k.max() <= n + 1e-4


def test_flat_buffer_one_step_is_the_plain_flat_buffer() -> None:
    """``n_steps=1`` stores exactly what the buffer stores without n-step returns, and its
    samples carry no discounts (the learner's gamma)."""
    from navkit.learned.replay import FrameReplayBuffer

    obs_space, act_space = _frame_spaces()
    a = FrameReplayBuffer(100, obs_space, act_space, device="cpu", n_envs=2, flat=True)
    b = FrameReplayBuffer(100, obs_space, act_space, device="cpu", n_envs=2, flat=True, n_steps=1)
    _fill([a, b], 2, 30, seed=3)
    assert a.pos == b.pos == 60 and b.discounts is None
    np.random.seed(1)  # noqa: NPY002
    sa = a.sample(16)
    np.random.seed(1)  # noqa: NPY002
    sb = b.sample(16)
    _same_samples(sa, sb)
    assert sb.discounts is None


def test_loaded_flat_buffer_stores_its_open_windows_as_time_outs() -> None:
    """A buffer read back from its file (a resumed run) stores the transitions still waiting
    for their return as time-outs at their last transition (bootstrapped, not terminal); the
    buffer it was written from keeps waiting."""
    import pickle

    from navkit.learned.replay import FrameReplayBuffer

    obs_space, act_space = _frame_spaces()
    buf = FrameReplayBuffer(
        200, obs_space, act_space, device="cpu", n_envs=2, flat=True, n_steps=4, gamma=0.9
    )
    _fill([buf], 2, 25, seed=5, max_len=12)
    waiting = sum(len(w) for w in buf._window)
    assert waiting > 0
    loaded = pickle.loads(pickle.dumps(buf))
    assert loaded.pos == buf.pos + waiting
    assert not any(loaded._window)
    assert loaded.timeouts[buf.pos : loaded.pos, 0].all()
    assert sum(len(w) for w in buf._window) == waiting


def test_n_step_needs_the_flat_layout() -> None:
    from navkit.learned.replay import FrameReplayBuffer

    obs_space, act_space = _frame_spaces()
    with pytest.raises(ValueError, match="flat=True"):
        FrameReplayBuffer(10, obs_space, act_space, device="cpu", n_envs=2, n_steps=3)
    with pytest.raises(ValueError, match="n_steps: must be >= 1"):
        FrameReplayBuffer(10, obs_space, act_space, device="cpu", flat=True, n_steps=0)
