"""PPO self-play: rollouts of every robot of a multi-robot scene, with a mask for the slots
that made no transition.

:class:`navkit.learned.multi_env.SelfPlayVecEnv` gives every robot of a scene an env slot;
PPO's rollout then holds ``n_steps`` x (scenes x slots) slot-steps. A slot-step makes a
robot transition when its robot decided at that step (``info["transition"]``); the others
(a robot that has ended while its scene goes on, the unused slots of a scene with fewer
robots than slots) carry blank observations and must not be learned from. Each step runs
one batched policy forward over the slots whose robot decides (``SelfPlayVecEnv.deciding``),
the other slots get zero actions, values and log-probabilities, so a one-robot scene in the
slots of a multi-robot run draws the same actions (the same random numbers) as the
single-robot PPO. :class:`MaskedDictRolloutBuffer` keeps the mask:

* **Advantages** (GAE) run over each slot's transitions only. A masked step leaves the
  recursion untouched (its advantage and return are 0 and the value and advantage carried
  back skip it), so a transition's successor is the slot's next transition, and ``done``
  at a robot's last transition cuts the recursion as in SB3's :class:`RolloutBuffer`.
  Bootstraps: at the rollout end the value of the slot's current observation (a robot
  still running; a slot whose last transition was ``done`` is cut there), and at a
  time-out SB3's ``reward += gamma * V(terminal observation)`` (the transition's
  ``TimeLimit.truncated``). With every step a transition this is SB3's recursion, the same
  float32 operations in the same order (bitwise equal).
* **Minibatches** (:meth:`MaskedDictRolloutBuffer.get`) are drawn from the transitions
  only, so masked steps enter neither the PPO loss nor the per-minibatch advantage
  normalisation: one permutation of the transitions per epoch (with every step a
  transition: SB3's permutation, the same draw from numpy's global RNG).

:func:`use_masked_rollouts` sets a stable-baselines3 ``PPO`` model up for this: rollouts
collected by :func:`collect_masked_rollouts` (SB3's ``collect_rollouts`` with the mask) and
``train/explained_variance`` over transitions. The model stays a plain ``PPO`` (saved and
loaded as one, the collector kept out of ``model.save``), so every loader of PPO models
reads a self-play model unchanged.

PPO's transitions must each come from the action taken at their own step, which holds for
the velocity action (every live robot decides every control step). A path action lasts
several steps and its transition arrives at the step it ends: refused (one
:class:`navkit.config.ConfigError`); PathRL's self-play is SAC's.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.type_aliases import DictRolloutBufferSamples
from stable_baselines3.common.utils import explained_variance, obs_as_tensor

from navkit.config import ConfigError


class MaskedDictRolloutBuffer(DictRolloutBuffer):
    """SB3's ``DictRolloutBuffer`` with ``masks`` ``(n_steps, n_envs)``: True where the
    slot-step is a robot transition (see the module docstring). ``add(..., mask=...)`` sets
    a step's mask (default: every slot a transition, so SB3's own collector gives SB3's
    results)."""

    masks: np.ndarray

    def reset(self) -> None:
        super().reset()
        self.masks = np.ones((self.buffer_size, self.n_envs), dtype=bool)

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        value: th.Tensor,
        log_prob: th.Tensor,
        mask: np.ndarray | None = None,
    ) -> None:
        pos = self.pos
        super().add(obs, action, reward, episode_start, value, log_prob)
        self.masks[pos] = True if mask is None else np.asarray(mask, dtype=bool)

    @property
    def transitions(self) -> int:
        """Slot-steps of the rollout that are robot transitions."""
        return int(self.masks[: self.buffer_size if self.full else self.pos].sum())

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        """GAE(lambda) over each slot's transitions; masked steps get advantage and return 0
        and are skipped by the recursion. ``last_values``: the value of each slot's current
        observation; ``dones``: the last step's dones."""
        last = last_values.clone().cpu().numpy().flatten()
        next_values = last
        last_gae_lam = np.zeros(self.n_envs, dtype=np.float32)
        for step in reversed(range(self.buffer_size)):
            # the transition's own done (SB3 stores it as the next step's episode start)
            if step == self.buffer_size - 1:
                next_non_terminal = 1.0 - dones.astype(np.float32)
            else:
                next_non_terminal = 1.0 - self.episode_starts[step + 1]
            delta = (
                self.rewards[step]
                + self.gamma * next_values * next_non_terminal
                - self.values[step]
            )
            gae = delta + self.gamma * self.gae_lambda * next_non_terminal * last_gae_lam
            m = self.masks[step]
            self.advantages[step] = np.where(m, gae, np.float32(0.0))
            last_gae_lam = np.where(m, gae, last_gae_lam)
            next_values = np.where(m, self.values[step], next_values)
        self.returns = np.where(self.masks, self.advantages + self.values, np.float32(0.0))

    def valid_indices(self) -> np.ndarray:
        """Flat indices (SB3's env-major order of :meth:`get`) of the transitions."""
        return np.flatnonzero(self.masks.swapaxes(0, 1).reshape(-1))

    def get(  # type: ignore[override]
        self, batch_size: int | None = None
    ) -> Generator[DictRolloutBufferSamples, None, None]:
        """Minibatches of ``batch_size`` transitions (masked steps never), in one random
        order of the transitions."""
        assert self.full, ""
        valid = self.valid_indices()
        # numpy's global RNG, as SB3's get() (seeded by the model's set_random_seed)
        indices = valid[np.random.permutation(len(valid))]  # noqa: NPY002
        if not self.generator_ready:
            for key, obs in self.observations.items():
                self.observations[key] = self.swap_and_flatten(obs)
            for name in ("actions", "values", "log_probs", "advantages", "returns"):
                self.__dict__[name] = self.swap_and_flatten(self.__dict__[name])
            self.generator_ready = True
        if batch_size is None:
            batch_size = len(valid)
        start = 0
        while start < len(valid):
            yield self._get_samples(indices[start : start + batch_size])
            start += batch_size


def _live(env: Any) -> np.ndarray | None:
    """The slots whose robot decides at the next step (``SelfPlayVecEnv.deciding``), or
    None for an env without the flag (every slot decides)."""
    deciding = getattr(env, "deciding", None)
    return None if deciding is None else np.array(deciding, dtype=bool)


def _forward(model: Any, obs: dict[str, np.ndarray], live: np.ndarray | None) -> Any:
    """Actions, values and log-probabilities of every slot from one batched forward over
    the ``live`` slots (every slot: SB3's forward); the other slots get zeros (masked)."""
    if live is None or live.all():
        with th.no_grad():
            actions, values, log_probs = model.policy(obs_as_tensor(obs, model.device))
        return actions.cpu().numpy(), values, log_probs
    n = len(live)
    idx = np.flatnonzero(live)
    actions = np.zeros((n, *model.action_space.shape), dtype=np.float32)
    values = th.zeros((n, 1))
    log_probs = th.zeros(n)
    if len(idx):
        sub = {k: v[idx] for k, v in obs.items()}
        with th.no_grad():
            a, v, lp = model.policy(obs_as_tensor(sub, model.device))
        rows = th.as_tensor(idx)
        actions[idx] = a.cpu().numpy()
        values[rows] = v
        log_probs[rows] = lp
    return actions, values, log_probs


def _last_values(model: Any, obs: dict[str, np.ndarray], live: np.ndarray | None) -> th.Tensor:
    """Values of the slots' current observations for the rollout-end bootstrap (the live
    slots, in one forward; the others 0: their last transition was ``done``)."""
    if live is None or live.all():
        with th.no_grad():
            return model.policy.predict_values(obs_as_tensor(obs, model.device))
    values = th.zeros((len(live), 1))
    idx = np.flatnonzero(live)
    if len(idx):
        with th.no_grad():
            sub = obs_as_tensor({k: v[idx] for k, v in obs.items()}, model.device)
            values[th.as_tensor(idx)] = model.policy.predict_values(sub)
    return values


def collect_masked_rollouts(
    model: Any,
    env: Any,
    callback: Any,
    rollout_buffer: MaskedDictRolloutBuffer,
    n_rollout_steps: int,
) -> bool:
    """SB3's ``OnPolicyAlgorithm.collect_rollouts`` (stable-baselines3 2.x, Box actions, no
    gSDE) with each step's ``info["transition"]`` stored as the buffer's mask (absent:
    True) and the policy run over the slots whose robot decides (``env.deciding``; every
    slot when the env has no such flag, or all decide: SB3's forward). A transition of a
    slot that did not decide at its step (a path action) is refused."""
    assert model._last_obs is not None, "No previous observation was provided"
    model.policy.set_training_mode(False)
    n_steps = 0
    rollout_buffer.reset()
    callback.on_rollout_start()
    new_obs: Any = None
    dones: np.ndarray = np.zeros(env.num_envs, dtype=bool)
    while n_steps < n_rollout_steps:
        live = _live(env)
        actions, values, log_probs = _forward(model, model._last_obs, live)
        clipped_actions = actions
        if isinstance(model.action_space, spaces.Box):
            if model.policy.squash_output:
                clipped_actions = model.policy.unscale_action(clipped_actions)
            else:
                clipped_actions = np.clip(actions, model.action_space.low, model.action_space.high)
        new_obs, rewards, dones, infos = env.step(clipped_actions)
        mask = np.array([bool(info.get("transition", True)) for info in infos])
        if live is not None and (mask & ~live).any():
            k = int(np.flatnonzero(mask & ~live)[0])
            raise ConfigError(
                f"PPO self-play: slot {k} made a transition at a step it did not decide "
                "(a path action lasting several steps); PPO's rollouts need every robot to "
                "decide at every step (the velocity action)"
            )
        model.num_timesteps += env.num_envs
        callback.update_locals(locals())
        if not callback.on_step():
            return False
        model._update_info_buffer(infos, dones)
        n_steps += 1
        # a time-out: bootstrap with the value of the terminal observation (SB3 #633)
        for idx, done in enumerate(dones):
            if (
                done
                and infos[idx].get("terminal_observation") is not None
                and infos[idx].get("TimeLimit.truncated", False)
            ):
                terminal_obs = model.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                with th.no_grad():
                    terminal_value = model.policy.predict_values(terminal_obs)[0]
                rewards[idx] += model.gamma * terminal_value
        rollout_buffer.add(
            model._last_obs,
            actions,
            rewards,
            model._last_episode_starts,
            values,
            log_probs,
            mask=mask,
        )
        model._last_obs = new_obs
        model._last_episode_starts = dones
    values = _last_values(model, new_obs, _live(env))
    rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
    callback.update_locals(locals())
    callback.on_rollout_end()
    return True


def use_masked_rollouts(model: Any) -> None:
    """Set the stable-baselines3 ``PPO`` ``model`` (built or loaded with
    ``rollout_buffer_class=MaskedDictRolloutBuffer``) up for self-play rollouts: its
    collector stores the transition mask and ``train/explained_variance`` covers
    transitions only. Refuses an environment of path actions (one ``ConfigError``)."""
    buf = model.rollout_buffer
    if not isinstance(buf, MaskedDictRolloutBuffer):
        raise ConfigError(
            f"PPO self-play: the rollout buffer is {type(buf).__name__}, not "
            "MaskedDictRolloutBuffer (build or load the model with rollout_buffer_class="
            "MaskedDictRolloutBuffer)"
        )
    kinds = {getattr(e, "action_kind", "velocity") for e in getattr(model.env, "envs", [])}
    if kinds - {"velocity"}:
        raise ConfigError(
            f"PPO self-play: scenes of the {sorted(kinds - {'velocity'})} action; PPO's "
            "rollouts need every robot to decide at every step (the velocity action)"
        )

    def collect_rollouts(
        env: Any, callback: Any, rollout_buffer: Any, n_rollout_steps: int
    ) -> bool:
        return collect_masked_rollouts(model, env, callback, rollout_buffer, n_rollout_steps)

    update = model.train

    def train() -> None:
        update()
        b = model.rollout_buffer
        valid = b.valid_indices()
        flat = (
            (lambda a: a.flatten()) if b.generator_ready else (lambda a: a.swapaxes(0, 1).flatten())
        )
        ev = explained_variance(flat(b.values)[valid], flat(b.returns)[valid])
        model.logger.record("train/explained_variance", ev)

    model.collect_rollouts = collect_rollouts
    model.train = train
    excluded = model._excluded_save_params

    def excluded_save_params() -> list[str]:
        return [*excluded(), "collect_rollouts", "train", "_excluded_save_params"]

    model._excluded_save_params = excluded_save_params


__all__ = ["MaskedDictRolloutBuffer", "collect_masked_rollouts", "use_masked_rollouts"]
