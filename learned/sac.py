"""SB3 SAC with one shared costmap encoder updated by the critic loss (SAC-AE/DrQ style).

Why. stable-baselines3's SAC runs the convolutional features extractor five times per
gradient step (actor on obs and next_obs, target critic on next_obs, critic on obs twice)
and converts and divides the uint8 images each time; on this 2-core CPU that dominates the
step (profile in benchmarks/bench_pathrl.py: ``aten::div`` + ``aten::copy_`` 42 %, convs
37 %). :class:`SharedEncoderSAC` keeps everything else of SB3's SAC (collection, replay
buffer, entropy tuning, logging, save/load) and replaces only :meth:`train`:

* the actor and the critics share one encoder (SB3's ``share_features_extractor=True``);
  unlike SB3 (which trains a shared encoder with the *actor* loss only) the encoder is
  trained by the critic's TD loss and the actor sees its features with a stop-gradient, as
  in SAC-AE (Yarats et al. 2019, "Improving sample efficiency in model-free RL from images")
  and DrQ (Kostrikov et al. 2020);
* per gradient step the encoder runs twice: the online encoder on ``obs`` (with gradient,
  reused by the critic and the actor losses) and the target (Polyak-averaged) encoder on
  ``next_obs`` (no gradient), whose features serve both the next action and the target Q
  (the online encoder would be exact for the next action; the target encoder lags it by
  the Polyak average, tau = 0.005, and saves one encoder pass);
* images are converted to float once per batch, after the mirror augmentation has flipped
  the uint8 costmaps; the 1/255 scaling is folded into the extractor after its first
  (linear) convolution (policy ``normalize_images=False``).

The actor loss uses the critic heads after the critic update on the pre-update features, a
difference of one optimiser step from SB3's order.

Self-play (:class:`navkit.learned.multi_env.SelfPlayVecEnv`): an env that says which of its
slots decide at the next step (its ``deciding`` mask) gets one batched policy forward over
those slots only; the other slots' actions are zeros the env does not use. A slot is one
robot, and in PathRL only the robots whose path ended decide, so this saves the forward of
every robot that is still driving its path (the CNN forward grows with the batch on a CPU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import SAC
from stable_baselines3.common.utils import polyak_update


class SharedEncoderSAC(SAC):
    """SAC whose shared features extractor is trained by the critic (see module doc)."""

    mirror_augment: bool = False
    """Left-right mirror augmentation of PathRL batches (see :func:`mirror_batch`); only for
    the PathRL observation layout. Set on the instance after construction."""

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        mask = getattr(self.env, "deciding", None)
        warmup = self.num_timesteps < learning_starts
        if mask is None or warmup or action_noise is not None or self.use_sde:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        idx = np.flatnonzero(mask)
        assert isinstance(self._last_obs, dict) and self.action_space.shape is not None
        unscaled = np.zeros((n_envs, *self.action_space.shape), dtype=np.float32)
        if len(idx):  # one batched forward for the robots that decide
            act, _ = self.predict({k: v[idx] for k, v in self._last_obs.items()})
            unscaled[idx] = act
        scaled = self.policy.scale_action(unscaled)
        return self.policy.unscale_action(scaled), scaled

    def _setup_model(self) -> None:
        super()._setup_model()
        policy: Any = self.policy
        if not policy.share_features_extractor:
            raise ValueError("SharedEncoderSAC needs policy_kwargs share_features_extractor=True")
        enc_ids = {id(p) for p in self.actor.features_extractor.parameters()}
        actor_params = [p for p in self.actor.parameters() if id(p) not in enc_ids]
        critic_params = list(self.critic.parameters())  # includes the shared encoder
        lr = self.lr_schedule(1)
        self.actor.optimizer = policy.optimizer_class(
            actor_params, lr=lr, **policy.optimizer_kwargs
        )
        self.critic.optimizer = policy.optimizer_class(
            critic_params, lr=lr, **policy.optimizer_kwargs
        )

    def _actor_from_features(self, feats: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        actor: Any = self.actor
        latent = actor.latent_pi(feats)
        mean = actor.mu(latent)
        log_std = torch.clamp(actor.log_std(latent), -20.0, 2.0)  # SB3's LOG_STD_MIN/MAX
        return actor.action_dist.log_prob_from_params(mean, log_std)

    @staticmethod
    def _q(critic: Any, feats: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        x = torch.cat([feats, actions], dim=1)
        return torch.cat([q(x) for q in critic.q_networks], dim=1)

    def _goal_dim(self) -> int:
        """Entries per frame of the goal vector (3, or 4 with the steering observation)."""
        space: Any = self.observation_space
        return int(space["goal"].shape[0]) // 3

    @staticmethod
    def _float_obs(obs: Any) -> Any:
        if isinstance(obs, dict):
            return {k: v.float() for k, v in obs.items()}
        return obs.float()

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        if self.ent_coef_optimizer is not None:
            optimizers += [self.ent_coef_optimizer]
        self._update_learning_rate(optimizers)
        enc = self.actor.features_extractor
        enc_t = self.critic_target.features_extractor
        ent_coef_losses, ent_coefs, actor_losses, critic_losses = [], [], [], []
        for gradient_step in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            discounts = data.discounts if data.discounts is not None else self.gamma
            obs: Any = data.observations
            next_obs: Any = data.next_observations
            actions = data.actions
            if self.mirror_augment:
                # the sampled tensors are fresh copies: mirror them in place, while the
                # costmaps are still uint8 (a quarter of the bytes to move of float32)
                obs, next_obs, actions = mirror_batch(
                    obs,
                    next_obs,
                    actions,
                    actions.shape[0] // 2,
                    inplace=True,
                    goal_dim=self._goal_dim(),
                )
            obs = self._float_obs(obs)
            next_obs = self._float_obs(next_obs)

            feats = enc(obs)
            actions_pi, log_prob = self._actor_from_features(feats.detach())
            log_prob = log_prob.reshape(-1, 1)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef = torch.exp(self.log_ent_coef.detach())
                assert isinstance(self.target_entropy, float)
                ent_coef_loss = -(
                    self.log_ent_coef * (log_prob + self.target_entropy).detach()
                ).mean()
                ent_coef_losses.append(ent_coef_loss.item())
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            else:
                ent_coef = self.ent_coef_tensor
            ent_coefs.append(ent_coef.item())

            with torch.no_grad():
                feats_next = enc_t(next_obs)
                next_actions, next_log_prob = self._actor_from_features(feats_next)
                next_q = self._q(self.critic_target, feats_next, next_actions)
                next_q, _ = torch.min(next_q, dim=1, keepdim=True)
                next_q = next_q - ent_coef * next_log_prob.reshape(-1, 1)
                target_q = data.rewards + (1 - data.dones) * discounts * next_q

            current_q = self._q(self.critic, feats, actions)
            critic_loss = 0.5 * sum(
                F.mse_loss(current_q[:, i : i + 1], target_q) for i in range(current_q.shape[1])
            )
            assert isinstance(critic_loss, torch.Tensor)
            critic_losses.append(critic_loss.item())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()

            q_pi = self._q(self.critic, feats.detach(), actions_pi)
            min_q_pi, _ = torch.min(q_pi, dim=1, keepdim=True)
            actor_loss = (ent_coef * log_prob - min_q_pi).mean()
            actor_losses.append(actor_loss.item())
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()

            if gradient_step % self.target_update_interval == 0:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.batch_norm_stats, self.batch_norm_stats_target, 1.0)
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/ent_coef", np.mean(ent_coefs))
        self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        if ent_coef_losses:
            self.logger.record("train/ent_coef_loss", np.mean(ent_coef_losses))


def mirror_batch(
    obs: dict[str, torch.Tensor],
    next_obs: dict[str, torch.Tensor],
    actions: torch.Tensor,
    n_mirror: int,
    inplace: bool = False,
    goal_dim: int = 3,
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor], torch.Tensor]:
    """Mirror the first ``n_mirror`` transitions of a batch left-right (PathRL layout).

    The task is symmetric under reflection about the robot's heading: the costmap's
    columns flip (column 0 is the left edge), each relative goal ``(x, y, alpha)`` becomes
    ``(x, -y, -alpha)`` (goal entries 1, 2 of every frame; with ``goal_dim`` 4 the frame's
    steering entry 3 negates too) and the Bézier lateral offsets negate, ``a -> -a`` (for
    the ``steering_relative`` map: odd in action and steering jointly); the reward is
    unchanged (curvature, path length, progress and, up to the one-cell rasterisation
    offset, collisions are mirror-invariant). Doubles the
    effective data at no cost in gradient computation.

    The replay buffer samples rows independently and uniformly, so mirroring the first half
    of a batch is distributed as mirroring a random half; a contiguous slice costs a tenth
    of a masked gather (profile: the masked ``torch.where`` version took 12 ms of a 40 ms
    gradient step). Returns new tensors and leaves the inputs alone, unless ``inplace``
    (then the inputs are modified and returned: saves two full-batch copies per step)."""
    k = int(n_mirror)
    if goal_dim not in (3, 4):
        raise ValueError(f"mirror_batch: goal_dim must be 3 or 4, got {goal_dim}")
    sign = torch.ones(obs["goal"].shape[1], dtype=obs["goal"].dtype)
    for j in range(1, goal_dim):
        sign[j::goal_dim] = -1.0

    def flip(o: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        cm, g = (o["costmap"], o["goal"]) if inplace else (o["costmap"].clone(), o["goal"].clone())
        cm[:k] = torch.flip(cm[:k], dims=[-1])
        g[:k] = g[:k] * sign
        return {**o, "costmap": cm, "goal": g}

    a = actions if inplace else actions.clone()
    a[:k] = -a[:k]
    return flip(obs), flip(next_obs), a
