"""Planners ``ppo``, ``sac`` and ``psd``: the shipped velocity-output policies.

Direct-command planners (``kind = "command"``, they skip the follower): every control step
they push the new observation into a three-frame history (the same
:class:`navkit.learned.velocity_env.FrameHistory` the training environment uses), run the
policy deterministically and map its action to (v, front-wheel angle) with
:func:`navkit.learned.velocity_env.action_to_command`.

Checkpoints are folders holding ``model.zip`` (stable-baselines3) and ``env_config.json``
(written by :func:`navkit.learned.velocity_train.train`: the env config, the observation and
action layout, the algorithm). The default is the shipped one,
``learned/checkpoints/<algo>/`` (package data). A checkpoint of another algorithm, or whose
observation or action spaces do not match the layout its ``env_config.json`` (or the running
sensor) implies, raises :class:`CheckpointMismatchError` naming both.

``torch_threads`` (default 1) sets torch's process-wide intra-op thread count when the
policy is loaded: on this 2-core machine a batch-1 forward pass with 2 threads was 100 times
slower than with 1 when the cores were busy (OpenMP spin-waiting); 0 leaves torch as it is.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from navkit.learned.checkpoint_files import (
    PATHRL_MARKER,
    CheckpointError,
    CheckpointMismatchError,
    check_sb3_zip,
    checkpoint_kind,
    read_json_object,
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

CHECKPOINT_ROOT = Path(__file__).resolve().parent / "checkpoints"


class MissingCheckpointError(CheckpointError):
    """No checkpoint where one was expected."""


@dataclass(frozen=True)
class VelocityPlannerConfig:
    checkpoint: str = ""
    """Checkpoint folder (model.zip + env_config.json), or the name of a shipped one
    (``speed02`` -> ``learned/checkpoints/<algo>_speed02/``); empty: the shipped one."""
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
    record: dict[str, Any]
    path: Path


def checkpoint_record(algo: str, env_config: VelocityEnvConfig, **extra: Any) -> dict[str, Any]:
    """The ``env_config.json`` content that :func:`load_policy` checks."""
    return {"algo": algo, "layout": env_config.layout(), "env": env_config.to_mapping(), **extra}


def save_checkpoint_folder(
    model: Any, algo: str, env_config: VelocityEnvConfig, folder: str | Path, **extra: Any
) -> Path:
    """Write ``model.zip`` and ``env_config.json`` to ``folder`` (a loadable checkpoint)."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "model.zip")
    rec = checkpoint_record(algo, env_config, **extra)
    (out / "env_config.json").write_text(json.dumps(rec, indent=1))
    return out


def load_policy(
    algo: str,
    checkpoint: str | Path | None,
    sensor: SensorConfig | None = None,
    torch_threads: int = 1,
) -> LoadedPolicy:
    """Load and check a velocity checkpoint of ``algo`` (see module docstring)."""
    path = Path(checkpoint) if checkpoint else CHECKPOINT_ROOT / algo
    named = CHECKPOINT_ROOT / f"{algo}_{checkpoint}"
    if checkpoint and "/" not in str(checkpoint) and not path.exists() and named.is_dir():
        path = named  # a shipped named checkpoint, e.g. ppo:checkpoint=speed02
    if checkpoint_kind(path) == PATHRL_MARKER:
        raise CheckpointMismatchError(
            f"{algo}: checkpoint {str(path)!r} is a PathRL checkpoint (a .zip with its .json "
            f"beside it), not a {algo} one; use --planner pathrl:checkpoint={path}"
        )
    model_file = path / "model.zip" if path.is_dir() or not path.suffix else path
    folder = model_file.parent
    rec_file = folder / "env_config.json"
    if not model_file.exists() or not rec_file.exists():
        raise MissingCheckpointError(
            f"{algo}: no checkpoint at {folder} (needs model.zip and env_config.json); train "
            f"one with `navkit train {algo}` and pass --planner {algo}:checkpoint=<out dir>"
        )
    rec = read_json_object(rec_file, algo)
    check_sb3_zip(model_file, algo)
    ck_algo = rec.get("algo")
    if ck_algo != algo:
        raise CheckpointMismatchError(
            f"{algo}: checkpoint {folder} was trained as {ck_algo!r}, not {algo!r}"
        )
    if not isinstance(rec.get("env"), dict):
        raise CheckpointError(f"{algo}: {rec_file} has no 'env' mapping (the training env config)")
    env_cfg = VelocityEnvConfig.from_mapping(rec["env"])
    sensor = sensor or SensorConfig()
    expected = env_cfg.layout(sensor)
    stored = rec.get("layout")
    if stored != expected:
        raise CheckpointMismatchError(
            f"{algo}: checkpoint {folder} layout {stored} does not match the layout its env "
            f"config gives with this sensor: {expected}"
        )
    import torch
    from stable_baselines3 import PPO, SAC

    if torch_threads > 0:
        torch.set_num_threads(torch_threads)
    cls: Any = PPO if algo in ("ppo", "psd") else SAC
    if rec.get("model_class") == "SharedEncoderSAC":
        from navkit.learned.sac import SharedEncoderSAC

        cls = SharedEncoderSAC
    custom = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    try:
        model = cls.load(model_file, device="cpu", custom_objects=custom)
    except Exception as e:
        raise CheckpointMismatchError(
            f"{algo}: cannot load {model_file} as {cls.__name__}: {e}"
        ) from None
    # Drop the replay/rollout buffer SB3 allocates on load (untouched pages until a per-robot
    # deepcopy of the planner copies them: GBs in an 8-robot scene). Acting needs none.
    for buf in ("replay_buffer", "rollout_buffer"):
        if hasattr(model, buf):
            setattr(model, buf, None)
    want = observation_space(env_cfg, sensor)
    got = model.observation_space
    shapes_got = {k: tuple(s.shape) for k, s in getattr(got, "spaces", {}).items()}
    shapes_want = {k: tuple(s.shape) for k, s in want.spaces.items()}
    if shapes_got != shapes_want:
        raise CheckpointMismatchError(
            f"{algo}: checkpoint {folder} observation layout {shapes_got} does not match the "
            f"configured layout {shapes_want}"
        )
    if tuple(model.action_space.shape) != (2,):
        raise CheckpointMismatchError(
            f"{algo}: checkpoint {folder} action shape {tuple(model.action_space.shape)} does "
            f"not match the velocity action (2,) = (v, delta)"
        )
    return LoadedPolicy(model, env_cfg, rec, folder)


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

    @functools.cached_property
    def checkpoint_hash(self) -> str:
        """Hash of ``model.zip`` and ``env_config.json`` (provenance of evaluation records)."""
        from navkit.digest import files_digest

        folder = self.policy.path
        return files_digest([folder / "model.zip", folder / "env_config.json"])

    def _reset(self, ctx: PlannerContext) -> None:
        ec = self.policy.env_config
        if self.config.speed_from_robot:
            ec = dataclasses.replace(ec, max_speed=ctx.robot.max_speed)
        self._env_config = ec
        self._hist = FrameHistory(ec, SensorConfig(), ctx.robot)
        self._first = True

    def _plan(self, obs: Observation) -> PlanResult:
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
        act, _ = self.policy.model.predict(x, deterministic=self.config.deterministic)
        ec = self._env_config
        v, d = action_to_command(act, ec.max_speed, ec.max_steer)
        return PlanResult(PlanStatus.OK, CommandPlan(v, d), {"action": np.asarray(act)})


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


# --------------------------------------------------------------------------------------
# Held-out evaluation for model cards
# --------------------------------------------------------------------------------------


def evaluate_checkpoint(
    algo: str,
    checkpoint: str | Path | None,
    families: list[str],
    episodes: int,
    seed0: int = 0,
) -> dict[str, dict[str, float]]:
    """Run the planner through :func:`navkit.sim.run_episode` on seeds ``seed0 ..
    seed0 + episodes - 1`` of each family (held out: training uses seeds >= 10,000).

    Per family: ``SUCC`` (success rate), ``COLL``, ``TIMEOUT`` rates, and over successful
    episodes (as the paper and :mod:`navkit.metrics`) ``CUR`` [1/m], ``LEN`` [m], ``TIME`` [s],
    ``DTHETA`` [rad]; ``CUR_all`` and ``DTHETA_all`` average over all episodes (the
    convention of PathRL's model card, :mod:`navkit.learned.model_card`)."""
    from navkit import heldout

    planner = PLANNERS[algo](checkpoint=str(checkpoint or ""))
    return heldout.evaluate(planner, families, episodes, seed0, planner_id=algo)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m navkit.learned.velocity_planners",
        description="held-out evaluation of a velocity checkpoint",
    )
    p.add_argument("algo", choices=sorted(PLANNERS))
    p.add_argument("--checkpoint", default="")
    p.add_argument("--families", default="static4,static16,static24,dyn4x4,ped6")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="first scenario seed (default 0, the held-out test; 5000+ is validation)",
    )
    p.add_argument("--out", default=None, help="write the table as JSON here")
    a = p.parse_args(argv)
    res = evaluate_checkpoint(
        a.algo, a.checkpoint or None, a.families.split(","), a.episodes, a.first_seed
    )
    print(
        f"{'family':10s} {'n':>4s} {'SUCC':>6s} {'COLL':>6s} {'T/O':>6s} {'CUR':>6s} "
        f"{'LEN':>6s} {'TIME':>6s} {'dTheta':>7s}"
    )
    for fam, r in res.items():
        print(
            f"{fam:10s} {int(r['episodes']):4d} {r['SUCC']:6.3f} {r['COLL']:6.3f} "
            f"{r['TIMEOUT']:6.3f} {r['CUR']:6.3f} {r['LEN']:6.2f} {r['TIME']:6.2f} "
            f"{r['DTHETA']:7.4f}"
        )
    if a.out:
        Path(a.out).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
