"""Replay buffers for SAC on Dict observations: n-step returns, and frames stored once.

:class:`FrameReplayBuffer` (PathRL's buffer) keeps each costmap frame once, shared by the
transitions whose stacks contain it (see its docstring). :class:`DictNStepReplayBuffer`:

Why this file. stable-baselines3 2.9 ships n-step returns only for flat (Box) observations
(:class:`stable_baselines3.common.buffers.NStepReplayBuffer`); for a Dict observation space
its off-policy base asserts ``"N-step returns are not supported for Dict observation spaces
yet"``. The velocity baselines observe a Dict (costmap frames + goals), so
:class:`DictNStepReplayBuffer` applies SB3's own n-step sampling rule to SB3's
:class:`~stable_baselines3.common.buffers.DictReplayBuffer` storage, no extra memory:

For a sampled transition t of env e, with ``k`` the first index in ``0..n-1`` at which the
episode ends (``done``, terminal or time-out; ``n - 1`` if none),

    R = sum_{i=0..k} gamma^i r_{t+i},   next_obs = s'_{t+k},   discount = gamma^(k+1),
    done = terminal at t+k and not a time-out,

so the critic's target is ``R + (1 - done) * discount * Q'(s'_{t+k}, a')``
(:class:`navkit.learned.sac.SharedEncoderSAC` reads ``discounts``). The slot just written
(``pos - 1``) is treated as a time-out while sampling so that no window runs into the oldest
data the ring buffer is about to overwrite (SB3's rule).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples


@dataclasses.dataclass(frozen=True)
class _Step:
    """One slot's transition waiting for its n-step return (:class:`FrameReplayBuffer`)."""

    obs_ids: np.ndarray
    next_ids: np.ndarray
    obs: dict[str, np.ndarray]
    next_obs: dict[str, np.ndarray]
    action: np.ndarray
    reward: float
    done: bool
    timeout: bool


class DictNStepReplayBuffer(DictReplayBuffer):
    """:class:`DictReplayBuffer` whose samples carry n-step returns (see module doc).

    :param n_steps: rewards summed per sample (1 gives the one-step buffer's samples).
    :param gamma: discount per env step.
    """

    def __init__(self, *args: Any, n_steps: int = 3, gamma: float = 0.99, **kwargs: Any):
        super().__init__(*args, **kwargs)
        if n_steps < 1:
            raise ValueError(f"n_steps: must be >= 1, got {n_steps}")
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma: must be in (0, 1], got {gamma}")
        if self.optimize_memory_usage:
            raise NotImplementedError("DictNStepReplayBuffer: optimize_memory_usage=True")
        self.n_steps = int(n_steps)
        self.gamma = float(gamma)

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: Any = None
    ) -> DictReplayBufferSamples:
        n = self.n_steps
        # numpy's global RNG, as SB3's buffers (seeded by SB3's set_random_seed)
        env_inds = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        last = self.pos - 1
        saved = self.timeouts[last].copy()
        self.timeouts[last] = np.logical_or(saved, np.logical_not(self.dones[last]))
        try:
            idx = (batch_inds[:, None] + np.arange(n)[None, :]) % self.buffer_size
            col = env_inds[:, None]
            rewards = self._normalize_reward(self.rewards[idx, col], env)
            ended = np.logical_or(self.dones[idx, col], self.timeouts[idx, col])
            k = np.where(ended.any(axis=1), ended.argmax(axis=1), n - 1)
            mask = np.arange(n)[None, :] <= k[:, None]
            powers = self.gamma ** np.arange(n, dtype=np.float32)
            returns = (rewards * powers[None, :] * mask).sum(axis=1, keepdims=True)
            discounts = (self.gamma ** (k + 1)).astype(np.float32)[:, None]
            end = (batch_inds + k) % self.buffer_size
            done = self.dones[end, env_inds] * (1.0 - self.timeouts[end, env_inds])
        finally:
            self.timeouts[last] = saved
        obs = self._normalize_obs(
            {key: o[batch_inds, env_inds] for key, o in self.observations.items()}, env
        )
        nxt = self._normalize_obs(
            {key: o[end, env_inds] for key, o in self.next_observations.items()}, env
        )
        assert isinstance(obs, dict) and isinstance(nxt, dict)
        return DictReplayBufferSamples(
            observations={key: self.to_torch(v) for key, v in obs.items()},
            actions=self.to_torch(self.actions[batch_inds, env_inds]),
            next_observations={key: self.to_torch(v) for key, v in nxt.items()},
            dones=self.to_torch(done.reshape(-1, 1).astype(np.float32)),
            rewards=self.to_torch(returns.astype(np.float32)),
            discounts=self.to_torch(discounts),
        )


class FrameReplayBuffer(DictReplayBuffer):
    """A :class:`DictReplayBuffer` that stores each costmap frame once (PathRL's memory).

    Why this class. SB3's Dict buffer keeps every transition's full observation and next
    observation: with PathRL's ``(3, 84, 84)`` uint8 frame stacks that is 2 x 21 KB per
    transition, although consecutive stacks share two of their three frames and a
    transition's next observation is the following transition's observation. Here every
    distinct frame (one channel of ``costmap``) is written once into a ring of frames, and a
    transition keeps the frame ids of its two stacks (plus its goal vectors, action, reward,
    done): about one frame per transition, 9 KB instead of 42 KB with the frame ring's
    margin (``benchmarks/bench_replay.py``).

    Frames are matched, not assumed: a stack's channel reuses an id when it equals the
    channel before it in the same stack (the first frame of an episode fills the history),
    a channel of the slot's previous next observation (for ``obs``) or a channel of this
    transition's ``obs`` (for ``next_obs``); otherwise it is written as a new frame. The
    samples are therefore exactly those of a :class:`DictReplayBuffer` holding the full
    stacks, drawn with the same random numbers (SB3's global numpy RNG), as long as no
    transition has lost a frame: the frame ring holds ``frame_ratio`` frames per transition
    slot, and when short episodes (a new first frame each) need more, the oldest frames are
    overwritten and the transitions that used them are no longer sampled (a sampled index of
    such a transition is drawn again).

    :param frame_ratio: frames kept per transition slot (>= 1; episodes of ``L`` decisions
        need ``(L + 1) / L``).
    :param flat: one storage column for all env slots, the transitions one after the other,
        and only those of slots whose ``info`` does not say ``"transition": False``
        (self-play: the robots that did not decide at a step), with the action of
        ``info["decision_action"]`` when given (the action the decision was made with).
        Without it one column per env slot, as SB3's buffers.
    :param n_steps: with ``flat``, n-step returns (the rule of :class:`DictNStepReplayBuffer`)
        made when they are stored: a slot's transitions wait in a window of ``n_steps``; when
        it is full its oldest leaves as ``(s_t, a_t, R, s'_{t+n-1}, done, gamma^n)`` with
        ``R = sum_i gamma^i r_{t+i}``, and when the slot's episode ends (done, terminal or
        time-out) every waiting transition leaves with the window up to that end
        (``gamma^(k+1)``, the end's done and time-out). A flat buffer interleaves several
        slots' transitions, so the n-step window of :class:`DictNStepReplayBuffer` (the
        next ``n`` rows of a column) would mix robots; stored returns cost one float per
        transition (``discounts``). Windows still waiting when a buffer is loaded from a
        file (a resumed run starts new episodes) are stored as time-outs at their last
        transition. ``1``: one-step transitions, as without it.
    :param gamma: discount per decision (with ``n_steps`` > 1).
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space[Any],
        device: Any = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        frame_ratio: float = 1.25,
        flat: bool = False,
        n_steps: int = 1,
        gamma: float = 0.99,
    ) -> None:
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs)
        if optimize_memory_usage:
            raise NotImplementedError("FrameReplayBuffer: optimize_memory_usage=True")
        if frame_ratio < 1.0:
            raise ValueError(f"frame_ratio: must be >= 1, got {frame_ratio}")
        if n_steps < 1:
            raise ValueError(f"n_steps: must be >= 1, got {n_steps}")
        if n_steps > 1 and not flat:
            raise ValueError(
                "n_steps > 1 needs flat=True (one column per env: DictNStepReplayBuffer)"
            )
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma: must be in (0, 1], got {gamma}")
        self.n_steps = int(n_steps)
        self.gamma = float(gamma)
        assert isinstance(self.obs_shape, dict)
        self.optimize_memory_usage = False
        self.handle_timeout_termination = handle_timeout_termination
        self.flat = flat
        self.cols = 1 if flat else n_envs
        # transitions in all: rows of one transition per column (SB3's rule for n_envs)
        self.buffer_size = max(buffer_size // self.cols, 1)
        buffer_size = self.buffer_size
        cm_shape = self.obs_shape["costmap"]
        self.channels = int(cm_shape[0])
        self.frame_capacity = math.ceil(frame_ratio * buffer_size * self.cols)
        cm_dtype = observation_space.spaces["costmap"].dtype
        self.frames = np.zeros((self.frame_capacity, *cm_shape[1:]), dtype=cm_dtype)
        self.frames_written = 0
        """Frames written so far; frame id ``k`` lives in slot ``k % frame_capacity``."""
        n, c = buffer_size, self.cols
        self.obs_ids = np.zeros((n, c, self.channels), dtype=np.int64)
        self.next_ids = np.zeros((n, c, self.channels), dtype=np.int64)
        self.observations = {
            k: np.zeros((n, c, *shape), dtype=observation_space.spaces[k].dtype)
            for k, shape in self.obs_shape.items()
            if k != "costmap"
        }
        self.next_observations = {k: np.zeros_like(v) for k, v in self.observations.items()}
        self.actions = np.zeros(
            (n, c, self.action_dim), dtype=self._maybe_cast_dtype(action_space.dtype)
        )
        self.rewards = np.zeros((n, c), dtype=np.float32)
        self.dones = np.zeros((n, c), dtype=np.float32)
        self.timeouts = np.zeros((n, c), dtype=np.float32)
        self.discounts = np.zeros((n, c), dtype=np.float32) if self.n_steps > 1 else None
        self._last_next: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n_envs
        self._window: list[list[_Step]] = [[] for _ in range(n_envs)]
        """Per slot, its transitions waiting for their n-step return (``n_steps`` > 1)."""

    # -- memory --------------------------------------------------------------------------
    def nbytes(self) -> int:
        """Bytes of the stored arrays (what a filled buffer holds)."""
        arrays = [self.frames, self.obs_ids, self.next_ids, self.actions, self.rewards]
        arrays += [self.dones, self.timeouts, *self.observations.values()]
        arrays += [] if self.discounts is None else [self.discounts]
        arrays += list(self.next_observations.values())
        return int(sum(a.nbytes for a in arrays))

    # -- frames --------------------------------------------------------------------------
    def _live(self, fid: int) -> bool:
        return int(fid) >= self.frames_written - self.frame_capacity

    def _put(self, frame: np.ndarray) -> int:
        fid = self.frames_written
        self.frames[fid % self.frame_capacity] = frame
        self.frames_written += 1
        return fid

    def _store(self, stack: np.ndarray, hint: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """Frame ids of ``stack`` (channels), reusing equal frames of ``hint`` (ids, stack)."""
        ids = np.empty(self.channels, dtype=np.int64)
        for j in range(self.channels):
            f = stack[j]
            if j > 0 and np.array_equal(f, stack[j - 1]):
                ids[j] = ids[j - 1]
                continue
            found = -1
            if hint is not None:
                for hid, hf in zip(hint[0], hint[1], strict=True):
                    if self._live(hid) and np.array_equal(f, hf):
                        found = int(hid)
                        break
            ids[j] = found if found >= 0 else self._put(f)
        return ids

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        action = np.asarray(action).reshape((self.n_envs, self.action_dim))
        reward, done = np.asarray(reward).reshape(-1), np.asarray(done).reshape(-1)
        for e in range(self.n_envs):
            if self.flat and not infos[e].get("transition", True):
                continue
            cm, ncm = obs["costmap"][e], next_obs["costmap"][e]
            oid = self._store(cm, self._last_next[e])
            nid = self._store(ncm, (oid, cm))
            self._last_next[e] = (nid, np.array(ncm))
            act = infos[e].get("decision_action") if self.flat else None
            timeout = bool(self.handle_timeout_termination) and bool(
                infos[e].get("TimeLimit.truncated", False)
            )
            step = _Step(
                oid,
                nid,
                {k: np.array(obs[k][e]) for k in self.observations},
                {k: np.array(next_obs[k][e]) for k in self.observations},
                np.array(action[e] if act is None else act),
                float(reward[e]),
                bool(done[e]),
                timeout,
            )
            if self.n_steps == 1:
                self._write(0 if self.flat else e, step, step, step.reward, 1)
                if self.flat:
                    self._advance_pos()
                continue
            window = self._window[e]
            window.append(step)
            if step.done or timeout:
                while window:
                    self._leave(window)
            elif len(window) == self.n_steps:
                self._leave(window)
        if not self.flat:
            self._advance_pos()

    def _leave(self, window: list[_Step]) -> None:
        """Store the oldest transition of a slot's n-step ``window`` (flat layout)."""
        ret = sum(self.gamma**i * s.reward for i, s in enumerate(window))
        self._write(0, window[0], window[-1], ret, len(window))
        window.pop(0)
        self._advance_pos()

    def _write(self, col: int, first: _Step, last: _Step, ret: float, k: int) -> None:
        """Row ``pos`` of column ``col``: ``first``'s observation and action, ``last``'s next
        observation, done and time-out, return ``ret`` over ``k`` decisions."""
        self.obs_ids[self.pos, col] = first.obs_ids
        self.next_ids[self.pos, col] = last.next_ids
        for key in self.observations:
            self.observations[key][self.pos, col] = first.obs[key]
            self.next_observations[key][self.pos, col] = last.next_obs[key]
        self.actions[self.pos, col] = first.action
        self.rewards[self.pos, col] = ret
        self.dones[self.pos, col] = last.done
        self.timeouts[self.pos, col] = last.timeout
        if self.discounts is not None:
            self.discounts[self.pos, col] = self.gamma**k

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A loaded buffer (a resumed run) stores its waiting windows as time-outs: the
        run's environments start new episodes, which must not join them."""
        self.__dict__.update(state)
        self.__dict__.setdefault("n_steps", 1)
        self.__dict__.setdefault("discounts", None)
        windows = self.__dict__.setdefault("_window", [[] for _ in range(self.n_envs)])
        for window in windows:
            if window:
                window[-1] = dataclasses.replace(window[-1], timeout=True)
            while window:
                self._leave(window)

    def _advance_pos(self) -> None:
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    # -- sampling ------------------------------------------------------------------------
    def _valid(self, batch_inds: np.ndarray, env_inds: np.ndarray) -> np.ndarray:
        oldest = self.frames_written - self.frame_capacity
        return (self.obs_ids[batch_inds, env_inds].min(axis=1) >= oldest) & (
            self.next_ids[batch_inds, env_inds].min(axis=1) >= oldest
        )

    def _get_samples(  # type: ignore[override]
        self, batch_inds: np.ndarray, env: Any = None
    ) -> DictReplayBufferSamples:
        # the random numbers of DictReplayBuffer._get_samples (SB3's global numpy RNG)
        env_inds = np.random.randint(0, high=self.cols, size=(len(batch_inds),))  # noqa: NPY002
        upper = self.buffer_size if self.full else self.pos
        bad = ~self._valid(batch_inds, env_inds)
        for _ in range(100):
            if not bad.any():
                break
            k = int(bad.sum())
            batch_inds[bad] = np.random.randint(0, upper, size=k)  # noqa: NPY002
            env_inds[bad] = np.random.randint(0, self.cols, size=k)  # noqa: NPY002
            bad = ~self._valid(batch_inds, env_inds)
        else:
            raise RuntimeError("FrameReplayBuffer: no transition with all its frames kept")
        cap = self.frame_capacity
        obs = {k: v[batch_inds, env_inds] for k, v in self.observations.items()}
        nxt = {k: v[batch_inds, env_inds] for k, v in self.next_observations.items()}
        obs["costmap"] = self.frames[self.obs_ids[batch_inds, env_inds] % cap]
        nxt["costmap"] = self.frames[self.next_ids[batch_inds, env_inds] % cap]
        obs_n = self._normalize_obs(obs, env)
        nxt_n = self._normalize_obs(nxt, env)
        assert isinstance(obs_n, dict) and isinstance(nxt_n, dict)
        dones = self.dones[batch_inds, env_inds] * (1 - self.timeouts[batch_inds, env_inds])
        rewards = self.rewards[batch_inds, env_inds].reshape(-1, 1)
        extra = {}
        if self.discounts is not None:
            extra["discounts"] = self.to_torch(self.discounts[batch_inds, env_inds][:, None])
        return DictReplayBufferSamples(
            observations={k: self.to_torch(v) for k, v in obs_n.items()},
            actions=self.to_torch(self.actions[batch_inds, env_inds]),
            next_observations={k: self.to_torch(v) for k, v in nxt_n.items()},
            dones=self.to_torch(dones.reshape(-1, 1)),
            rewards=self.to_torch(self._normalize_reward(rewards, env)),
            **extra,
        )
