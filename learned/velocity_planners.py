"""Planners ``ppo``, ``sac`` and ``psd``: the shipped velocity-output policies.

Direct-command planners (``kind = "command"``, they skip the follower): every control step
they push the new observation into a three-frame history (the same
:class:`navkit.learned.velocity_env.FrameHistory` the training environment uses), run the
policy deterministically and map its action to (v, front-wheel angle) with
:func:`navkit.learned.velocity_env.action_to_command`.

Checkpoints are model folders of :mod:`navkit.learned.model_store` (``model.zip`` and
``metadata.json``: the algorithm, the env config, the observation and action layout), named
by the ``checkpoint`` option: empty for the shipped ``<algo>/default``, a shipped name
(``max-speed-0.2`` or ``ppo/max-speed-0.2``) or a path. A checkpoint of another algorithm, or
whose observation or action spaces do not match the layout its env config (with the running
sensor) implies, raises :class:`~navkit.learned.model_store.CheckpointMismatchError` naming
both.

Batched planning (:meth:`navkit.planning.Planner.plan_batch`): copies of one loaded planner
with ``deterministic`` actions share a :meth:`~VelocityPolicyPlanner.batch_key`, and the host
runs one policy forward for all the robots that act at the same step. The forward runs under
:func:`navkit.learned.networks.batch_invariant_forward`, so each robot's action is
bit-identical to its own batch-1 forward; sampled actions (``deterministic=False``) draw
from torch's global generator in robot order and are never batched.

``torch_threads`` (default 1) sets torch's process-wide intra-op thread count when the
policy is loaded: on this 2-core machine a batch-1 forward pass with 2 threads was 100 times
slower than with 1 when the cores were busy (OpenMP spin-waiting); 0 leaves torch as it is.
"""

from __future__ import annotations

import dataclasses
import functools
import uuid
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from navkit.learned.model_store import (
    CheckpointMismatchError,
    ModelMetadata,
    check_layout,
    checkpoint_hash,
    load_checkpoint,
    load_model,
    save_model,
)
from navkit.learned.velocity_env import (
    FrameHistory,
    VelocityEnvConfig,
    action_to_command,
    observation_space,
)

from navkit.config import NavkitError
from navkit.planning import (
    CommandPlan,
    Observation,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.sensing import SensorConfig


@dataclass(frozen=True)
class VelocityPlannerConfig:
    checkpoint: str = ""
    """A shipped model (``max-speed-0.2`` or ``<algo>/max-speed-0.2``; '' = ``<algo>/default``)
    or the path of a model folder or of a ``.zip`` in one (:mod:`navkit.learned.model_store`)."""
    deterministic: bool = True
    """Use the policy's mean action (evaluation); False samples."""
    torch_threads: int = 1
    """torch intra-op threads set at load (0: leave torch's setting)."""
    speed_from_robot: bool = False
    """Scale the speed action and the observed speed to the scenario robot's ``max_speed``
    [m/s] instead of the checkpoint's training ``max_speed``: the paper's speed-robustness
    test, a policy trained at 0.2 m/s driven under a 0.4-0.8 m/s limit
    (``static16@max_speed=0.8``). Off, a 0.2 m/s policy never commands more than 0.2 m/s."""


@dataclass
class LoadedPolicy:
    model: Any
    env_config: VelocityEnvConfig
    metadata: ModelMetadata
    weights: Path

    @property
    def path(self) -> Path:
        """The model folder."""
        return self.weights.parent


def save_checkpoint_folder(
    model: Any, algo: str, env_config: VelocityEnvConfig, folder: str | Path, **extra: Any
) -> Path:
    """Write ``model.zip`` and ``metadata.json`` to ``folder`` (a loadable model folder) with
    :func:`navkit.learned.model_store.save_model`; ``extra`` are further metadata fields
    (``command``, ``seed``, ``env_steps``, ``wall_time_s``), the rest goes to its ``training``
    record."""
    fields = ("command", "seed", "env_steps", "wall_time_s")
    return save_model(
        folder,
        model,
        algorithm=algo,
        env=env_config.to_mapping(),
        command=str(extra.pop("command", "")),
        config=None,
        seed=extra.pop("seed", None),
        env_steps=extra.pop("env_steps", None),
        wall_time_s=extra.pop("wall_time_s", None),
        training={k: v for k, v in extra.items() if k not in fields},
    )


def load_policy(
    algo: str,
    checkpoint: str | Path | None,
    sensor: SensorConfig | None = None,
    torch_threads: int = 1,
) -> LoadedPolicy:
    """Load and check a velocity checkpoint of ``algo`` (see module docstring)."""
    ck = load_checkpoint(str(checkpoint or ""), algo)
    env_cfg = VelocityEnvConfig.from_mapping(ck.metadata.env)
    sensor = sensor or SensorConfig()
    space = observation_space(env_cfg, sensor)
    check_layout(ck, space, _ACTION_SPACE)
    import torch

    if torch_threads > 0:
        torch.set_num_threads(torch_threads)
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    model = load_model(ck, custom)
    return LoadedPolicy(model, env_cfg, ck.metadata, ck.weights)


_ACTION_SPACE = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
"""The velocity action (v, delta) in [-1, 1]^2."""


class VelocityPolicyPlanner(Planner):
    """Base of the PPO / SAC / PSD planners (see module docstring)."""

    kind: ClassVar[Any] = "command"
    needs_costmap: ClassVar[bool] = True
    algo: ClassVar[str] = ""
    Config: ClassVar[type] = VelocityPlannerConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        cfg: VelocityPlannerConfig = self.config
        self.policy = load_policy(
            self.algo, cfg.checkpoint or None, torch_threads=cfg.torch_threads
        )
        self._env_config = self.policy.env_config
        """The env config actions and observations are scaled with (``_reset`` sets it)."""
        self._hist: FrameHistory | None = None
        self._first = True
        self._n = SensorConfig().costmap_size
        self._policy_token = uuid.uuid4().hex
        """Names this loaded policy; copies of the planner keep it (see :meth:`batch_key`)."""

    @classmethod
    def seed_options(cls, options: Mapping[str, str]) -> list[dict[str, str]]:
        from navkit.learned import model_store

        return model_store.seed_options(cls.algo, options)

    @functools.cached_property
    def checkpoint_hash(self) -> str:
        """Hash of the weights and their metadata (provenance of evaluation records)."""
        return checkpoint_hash(self.policy.weights)

    def _reset(self, ctx: PlannerContext) -> None:
        ec = self.policy.env_config
        if self.config.speed_from_robot:
            ec = dataclasses.replace(ec, max_speed=ctx.robot.max_speed)
        self._env_config = ec
        self._hist = FrameHistory(ec, SensorConfig(), ctx.robot)
        self._first = True

    def batch_key(self) -> Hashable | None:
        """Copies of one loaded policy (the planners never change its weights) with
        deterministic actions plan together; sampled actions are not batched."""
        if not self.config.deterministic:
            return None
        return ("velocity", self.algo, self._policy_token)

    def _policy_input(self, obs: Observation) -> dict[str, np.ndarray]:
        """Push ``obs`` into the frame history; the policy's observation."""
        hist = self._hist
        if hist is None:
            raise NavkitError(f"{self.algo}: plan() called before reset()")
        cm = obs.costmap
        if cm is None or cm.shape != (self._n, self._n):
            raise CheckpointMismatchError(
                f"{self.algo}: the policy expects a ({self._n}, {self._n}) costmap, got "
                f"{None if cm is None else cm.shape}"
            )
        x = hist.reset(obs) if self._first else hist.push(obs)
        self._first = False
        return x

    def _result(self, act: np.ndarray) -> PlanResult:
        ec = self._env_config
        v, d = action_to_command(act, ec.max_speed, ec.max_steer)
        return PlanResult(PlanStatus.OK, CommandPlan(v, d), {"action": np.asarray(act)})

    def _plan(self, obs: Observation) -> PlanResult:
        x = self._policy_input(obs)
        act, _ = self.policy.model.predict(x, deterministic=self.config.deterministic)
        return self._result(act)

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        """Every planner's frame history and action scaling, one policy forward (this
        planner's policy, under :func:`navkit.learned.networks.batch_invariant_forward`)."""
        from navkit.learned.networks import batch_invariant_forward

        peers = [p for p in planners if isinstance(p, VelocityPolicyPlanner)]
        if len(peers) != len(planners):
            raise TypeError(f"{self.algo}: plan_batch got a planner of another class")
        if len(peers) == 1:
            return [peers[0]._plan(observations[0])]
        xs = [p._policy_input(o) for p, o in zip(peers, observations, strict=True)]
        batch = {k: np.stack([x[k] for x in xs]) for k in xs[0]}
        with batch_invariant_forward(len(xs)):
            acts, _ = self.policy.model.predict(batch, deterministic=True)
        return [p._result(np.array(a)) for p, a in zip(peers, acts, strict=True)]


class PPOPlanner(VelocityPolicyPlanner):
    """PPO velocity policy (Chen et al. 2020 style), shipped in learned/checkpoints/ppo."""

    algo = "ppo"


class SACPlanner(VelocityPolicyPlanner):
    """SAC velocity policy, shipped in learned/checkpoints/sac."""

    algo = "sac"


class PSDPlanner(VelocityPolicyPlanner):
    """PSD velocity policy with the pedestrian map, shipped in learned/checkpoints/psd."""

    algo = "psd"


PLANNERS: dict[str, type[VelocityPolicyPlanner]] = {
    "ppo": PPOPlanner,
    "sac": SACPlanner,
    "psd": PSDPlanner,
}
