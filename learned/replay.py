"""N-step returns for SAC on Dict observations.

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

from typing import Any

import numpy as np
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import DictReplayBufferSamples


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
