"""Training of the velocity-output baselines PPO, SAC and PSD (``navkit train ppo|sac|psd``).

:func:`train` runs stable-baselines3 on :class:`navkit.learned.velocity_env.VelocityEnv`:

* PPO (Chen et al. 2020's algorithm) and PSD (PPO on the env with the pedestrian map,
  :mod:`navkit.learned.psd`) use SB3's ``PPO`` with ``MultiInputPolicy`` and PathRL's lean
  extractor (:class:`navkit.learned.networks.PathRLExtractor`, shared by actor and critic);
* SAC uses PathRL's :class:`navkit.learned.sac.SharedEncoderSAC` (SB3's SAC with one
  critic-trained encoder, the fast variant on this CPU) with the same extractor.

Features, as ``navkit train pathrl``: ``n_envs`` environments in a ``SubprocVecEnv`` (both
cores), a tqdm progress bar, TensorBoard logs under ``<out>/tb`` (episode success, each reward
term, curriculum stage, held-out evaluation), the curriculum of
:mod:`navkit.learned.curriculum` applied to the workers' scene sampling, periodic evaluation
on held-out seeds (``0..``; training scenes use seeds >= 10,000) with deterministic actions,
and checkpoints under ``<out>/checkpoint`` (model, SAC replay buffer, curriculum state, step
count and elapsed wall time) from which a killed run resumes when started again with the
same ``out_dir``. The final model is ``<out>/model.zip`` plus ``<out>/env_config.json`` (the
env config and the observation/action layout the planners check), i.e. what
``learned/checkpoints/<algo>/`` ships.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from navkit.learned.allocator import keep_freed_memory
from navkit.learned.curriculum import Curriculum, CurriculumTracker, Stage
from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig
from navkit.learned.velocity_planners import save_checkpoint_folder

from navkit.config import ConfigError, from_mapping, require, to_mapping
from navkit.io import load_yaml_mapping

ALGOS = ("ppo", "sac", "psd")
CONFIG_DIR = Path(__file__).resolve().parent / "configs"


@dataclass(frozen=True)
class PPOParams:
    """SB3 PPO hyper-parameters (PPO and PSD)."""

    n_steps: int = 256
    """Rollout length per environment."""
    batch_size: int = 512
    n_epochs: int = 4
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -0.5
    target_kl: float = 0.0
    """0: no early stopping on KL."""


@dataclass(frozen=True)
class SACParams:
    """SB3 SAC hyper-parameters."""

    buffer_size: int = 50_000
    """Transitions in the replay buffer (about 42 KB each for 3x84x84 Dict observations)."""
    batch_size: int = 256
    learning_starts: int = 2_000
    train_freq: int = 1
    """Collect this many steps (per env) between updates."""
    gradient_steps: int = 1
    learning_rate: float = 3e-4
    gamma: float = 0.99
    tau: float = 0.005
    ent_coef: str = "auto"
    n_steps: int = 1
    """Rewards summed per critic target (n-step returns, :mod:`navkit.learned.replay`);
    1: SB3's one-step target."""
    shared_encoder: bool = True
    """Use :class:`navkit.learned.sac.SharedEncoderSAC` (else SB3's SAC)."""


@dataclass(frozen=True)
class NetworkParams:
    features_dim: int = 128
    net_arch: tuple[int, ...] = (128, 128)
    channels: tuple[int, int, int] = (8, 16, 32)
    """Output channels of the extractor's convolutions: PathRL's (``learned/configs/
    default.yaml``), as the paper uses one extractor for all methods. The shipped PPO
    checkpoint was trained with (16, 32, 32); its zip keeps its own layout."""


def _default_curriculum() -> Curriculum:
    return Curriculum(
        (
            Stage("static4", ("static4",), promote_success=0.9, window=100, min_episodes=100),
            Stage("static16", ("static16",)),
        )
    )


@dataclass(frozen=True)
class VelocityTrainConfig:
    """A training run's configuration (YAML: ``learned/configs/velocity_*.yaml``)."""

    algo: str = "ppo"
    total_steps: int = 200_000
    """Environment steps (control steps summed over the environments)."""
    n_envs: int = 4
    vec_env: str = "subproc"
    """``subproc`` (one process per env, both cores) or ``dummy`` (in-process)."""
    torch_threads: int = 1
    update_threads: int = 0
    """PPO/PSD: torch threads during the policy update (0: ``torch_threads``). The
    subprocess envs sit idle while PPO updates, so the update can use both cores while
    collection keeps one learner thread beside the env workers."""
    env: VelocityEnvConfig = field(default_factory=VelocityEnvConfig)
    curriculum: Curriculum = field(default_factory=_default_curriculum)
    network: NetworkParams = field(default_factory=NetworkParams)
    ppo: PPOParams = field(default_factory=PPOParams)
    sac: SACParams = field(default_factory=SACParams)
    eval_every: int = 50_000
    """Env steps between held-out evaluations (0: none)."""
    eval_episodes: int = 20
    """Held-out episodes per family at each evaluation."""
    eval_families: tuple[str, ...] = ("static4", "static16")
    checkpoint_every: int = 50_000
    """Env steps between resumable checkpoints (0: only at the end)."""
    max_wall_s: float = 0.0
    """Stop (and save as if finished) once the run's wall time reaches this [s] (0: no
    limit); counts the earlier segments of a resumed run."""

    def __post_init__(self) -> None:
        require(self.algo in ALGOS, "algo", f"must be one of {list(ALGOS)}, got {self.algo!r}")
        require(self.total_steps > 0, "total_steps", "must be positive")
        require(self.n_envs >= 1, "n_envs", "must be >= 1")
        require(self.vec_env in ("subproc", "dummy"), "vec_env", "must be subproc or dummy")
        require(self.torch_threads >= 1, "torch_threads", "must be >= 1")
        require(self.update_threads >= 0, "update_threads", "must be >= 0")
        require(self.sac.n_steps >= 1, "sac.n_steps", "must be >= 1")
        require(
            self.eval_every >= 0 and self.checkpoint_every >= 0,
            "eval_every",
            "intervals must be >= 0",
        )
        require(self.eval_episodes >= 1, "eval_episodes", "must be >= 1")
        require(
            self.algo != "psd" or self.env.pedestrian_map,
            "env.pedestrian_map",
            "must be true for psd",
        )
        require(
            self.algo == "psd" or not self.env.pedestrian_map,
            "env.pedestrian_map",
            f"the pedestrian map is PSD's input; {self.algo} does not use it",
        )

    @classmethod
    def from_mapping(cls, data: Any, where: str = "config") -> VelocityTrainConfig:
        return from_mapping(cls, data, where)


def load_config(path: str | Path | None, algo: str) -> VelocityTrainConfig:
    """Config from a YAML file, or a name in ``learned/configs`` (``quick`` ->
    ``velocity_<algo>_quick.yaml``), or the default ``velocity_<algo>.yaml``."""
    if algo not in ALGOS:
        raise ConfigError(f"algo: must be one of {list(ALGOS)}, got {algo!r}")
    if path is None:
        p = CONFIG_DIR / f"velocity_{algo}.yaml"
    else:
        p = Path(path)
        if not p.exists():
            cands = [CONFIG_DIR / f"velocity_{algo}_{path}.yaml", CONFIG_DIR / f"{path}.yaml"]
            found = [c for c in cands if c.exists()]
            if not found:
                names = " nor ".join(c.name for c in cands)
                raise ConfigError(f"config: no file {path!r} (nor {names} in {CONFIG_DIR})")
            p = found[0]
    data = load_yaml_mapping(p, "training config")
    data.setdefault("algo", algo)
    cfg = VelocityTrainConfig.from_mapping(data, f"training config {str(p)!r}")
    if cfg.algo != algo:
        raise ConfigError(f"config {p}: algo is {cfg.algo!r} but training {algo!r} was asked")
    return cfg


# --------------------------------------------------------------------------------------
# Environments
# --------------------------------------------------------------------------------------


def _make_env(env_cfg: dict[str, Any], rank: int, seed: int) -> Any:
    def thunk() -> Any:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        from stable_baselines3.common.monitor import Monitor

        env = VelocityEnv(VelocityEnvConfig.from_mapping(env_cfg))
        env.reset(seed=seed + 1000 * rank)
        return Monitor(env, info_keywords=("is_success",))

    return thunk


def make_vec_env(cfg: VelocityTrainConfig, seed: int) -> Any:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    env_cfg = cfg.env.to_mapping()
    fns = [_make_env(env_cfg, r, seed) for r in range(cfg.n_envs)]
    if cfg.vec_env == "subproc" and cfg.n_envs > 1:
        return SubprocVecEnv(fns, start_method="fork")
    return DummyVecEnv(fns)


# --------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------


def _policy_kwargs(cfg: VelocityTrainConfig, share: bool) -> dict[str, Any]:
    from navkit.learned.networks import policy_kwargs

    kw = policy_kwargs(
        features_dim=cfg.network.features_dim,
        net_arch=cfg.network.net_arch,
        channels=cfg.network.channels,
        share_features_extractor=share,
    )
    return kw


def use_update_threads(model: Any, cfg: VelocityTrainConfig) -> None:
    """Run ``model.train`` (PPO's update phase) with ``cfg.update_threads`` torch threads and
    restore ``cfg.torch_threads`` for collection; no-op for SAC or ``update_threads`` 0."""
    import torch

    if cfg.algo not in ("ppo", "psd") or cfg.update_threads in (0, cfg.torch_threads):
        return
    update = model.train

    def train_with_threads() -> None:
        torch.set_num_threads(cfg.update_threads)
        try:
            update()
        finally:
            torch.set_num_threads(cfg.torch_threads)

    model.train = train_with_threads
    # the wrapper is an instance attribute that closes over the model (and so its env and
    # worker processes): keep it, and this override, out of what ``model.save`` pickles
    excluded = model._excluded_save_params

    def excluded_save_params() -> list[str]:
        return [*excluded(), "train", "_excluded_save_params"]

    model._excluded_save_params = excluded_save_params


def build_model(cfg: VelocityTrainConfig, env: Any, seed: int, tb_dir: str | None) -> Any:
    if cfg.algo in ("ppo", "psd"):
        from stable_baselines3 import PPO

        p = cfg.ppo
        kw = _policy_kwargs(cfg, share=True)
        kw["net_arch"] = {"pi": list(cfg.network.net_arch), "vf": list(cfg.network.net_arch)}
        kw["log_std_init"] = p.log_std_init
        return PPO(
            "MultiInputPolicy",
            env,
            n_steps=p.n_steps,
            batch_size=p.batch_size,
            n_epochs=p.n_epochs,
            learning_rate=p.learning_rate,
            gamma=p.gamma,
            gae_lambda=p.gae_lambda,
            clip_range=p.clip_range,
            ent_coef=p.ent_coef,
            vf_coef=p.vf_coef,
            max_grad_norm=p.max_grad_norm,
            target_kl=p.target_kl or None,
            policy_kwargs=kw,
            tensorboard_log=tb_dir,
            seed=seed,
            device="cpu",
            verbose=0,
        )
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import SAC

    s = cfg.sac
    cls = SharedEncoderSAC if s.shared_encoder else SAC
    nstep: dict[str, Any] = {}
    if s.n_steps > 1:
        from navkit.learned.replay import DictNStepReplayBuffer

        nstep = {
            "replay_buffer_class": DictNStepReplayBuffer,
            "replay_buffer_kwargs": {"n_steps": s.n_steps, "gamma": s.gamma},
        }
    return cls(
        "MultiInputPolicy",
        env,
        buffer_size=s.buffer_size,
        batch_size=s.batch_size,
        learning_starts=s.learning_starts,
        train_freq=s.train_freq,
        gradient_steps=s.gradient_steps,
        learning_rate=s.learning_rate,
        gamma=s.gamma,
        tau=s.tau,
        ent_coef=s.ent_coef,
        policy_kwargs=_policy_kwargs(cfg, share=s.shared_encoder),
        **nstep,
        tensorboard_log=tb_dir,
        seed=seed,
        device="cpu",
        verbose=0,
    )


INIT_FROM_KEEP = ("max_steer", "goal_scale", "include_velocity")
"""Env fields an ``init_from`` source must share with the new run (the steering scaling and
the goal/actuator observation); the costmap may only gain PSD's pedestrian channels.
``max_speed`` may differ: the speed action and the speed observation are both fractions of
it, so a 0.6 m/s policy started at 0.2 m/s drives the same fractions of the new top speed
(how the 0.2 m/s speed-robustness models start from the shipped baselines)."""


def check_init_source(cfg: VelocityTrainConfig, source: Path) -> dict[str, Any]:
    """Refuse an ``init_from`` source that ``cfg`` cannot start from (before anything is
    written): not a checkpoint folder, another algorithm, other action scaling or goal
    observation. Returns the source's ``env_config.json`` record."""
    if not ((source / "model.zip").exists() and (source / "env_config.json").exists()):
        raise ConfigError(
            f"init_from: {source} is not a checkpoint folder (needs model.zip and env_config.json)"
        )
    rec: dict[str, Any] = json.loads((source / "env_config.json").read_text())
    src_algo = rec.get("algo")
    allowed = {"ppo": ("ppo",), "psd": ("ppo", "psd"), "sac": ("sac",)}[cfg.algo]
    if src_algo not in allowed:
        raise ConfigError(
            f"init_from: {source} holds a {src_algo!r} policy; {cfg.algo} can start from "
            f"{' or '.join(allowed)}"
        )
    src_env = VelocityEnvConfig.from_mapping(rec["env"])
    for key in INIT_FROM_KEEP:
        a, b = getattr(src_env, key), getattr(cfg.env, key)
        if a != b:
            raise ConfigError(
                f"init_from: {source} was trained with env.{key} = {a!r}, this config has {b!r}"
            )
    return rec


def init_from_checkpoint(model: Any, cfg: VelocityTrainConfig, source: Path) -> dict[str, Any]:
    """Load the policy weights of the checkpoint folder ``source`` (``model.zip`` and
    ``env_config.json``, e.g. ``learned/checkpoints/ppo``) into ``model``, a freshly built
    model of ``cfg``; returns the record written to ``init_from.json``. A SAC policy's
    weights are its actor, critics and target critics; its learned entropy coefficient comes
    with them (a fresh ``auto`` coefficient starts at 1, hundreds of times the trained one,
    and would first undo the policy).

    From a PPO source into PSD, the first convolution's weights for the three extra
    pedestrian-map channels are zero, so the new policy computes exactly the source's
    actions and values until training changes them (tested). Every other tensor must have
    the same shape (same network config). Counters and the optimizer start fresh; the
    source's steps and wall time are recorded so the model card can state the total."""
    import torch
    from stable_baselines3.common.save_util import load_from_zip_file

    rec = check_init_source(cfg, source)
    src_algo = rec.get("algo")
    model_file = source / "model.zip"
    _, params, variables = load_from_zip_file(model_file, device="cpu")
    assert params is not None
    src_state: dict[str, torch.Tensor] = dict(params["policy"])
    target = model.policy.state_dict()
    new_state: dict[str, torch.Tensor] = {}
    for key, t in target.items():
        if key not in src_state:
            raise ConfigError(f"init_from: {source} lacks the policy tensor {key!r}")
        s = src_state[key]
        if s.shape == t.shape:
            new_state[key] = s.clone()
        elif (
            key.endswith("conv1.weight") and s.shape[0] == t.shape[0] and s.shape[2:] == t.shape[2:]
        ):
            if s.shape[1] > t.shape[1]:
                raise ConfigError(
                    f"init_from: {source}'s costmap has {s.shape[1]} channels, this config "
                    f"{t.shape[1]}; channels can be added (PPO -> PSD), not removed"
                )
            w = torch.zeros_like(t)
            w[:, : s.shape[1]] = s
            new_state[key] = w
        else:
            raise ConfigError(
                f"init_from: policy tensor {key!r} is {tuple(s.shape)} in {source} but "
                f"{tuple(t.shape)} here (network config differs)"
            )
    model.policy.load_state_dict(new_state)
    if cfg.algo == "sac":
        src_log = (variables or {}).get("log_ent_coef")
        own_log = getattr(model, "log_ent_coef", None)
        if src_log is not None and own_log is not None:
            with torch.no_grad():
                own_log.copy_(src_log.reshape(own_log.shape))
    return {
        "source": str(source),
        "source_algo": src_algo,
        "source_env_steps": rec.get("env_steps"),
        "source_wall_s": rec.get("wall_s"),
        "source_gradient_steps": rec.get("gradient_steps"),
    }


def _algo_class(cfg: VelocityTrainConfig) -> Any:
    if cfg.algo in ("ppo", "psd"):
        from stable_baselines3 import PPO

        return PPO
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import SAC

    return SharedEncoderSAC if cfg.sac.shared_encoder else SAC


# --------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------


def evaluate_model(
    model: Any,
    env_cfg: VelocityEnvConfig,
    families: tuple[str, ...],
    episodes: int,
    seed0: int = 0,
) -> dict[str, dict[str, float]]:
    """Deterministic episodes on held-out seeds ``seed0 ..`` per family, in this process
    (the env's own time limit). Returns per family: success, collision, timeout rates and
    mean reward (raw, unscaled sum of terms)."""
    env = VelocityEnv(dataclasses.replace(env_cfg, families=families, weights=()))
    out: dict[str, dict[str, float]] = {}
    for fam in families:
        succ = coll = tout = 0
        ret = 0.0
        for k in range(episodes):
            obs, _ = env.reset(options={"family": fam, "seed": seed0 + k})
            done = False
            while not done:
                act, _ = model.predict(obs, deterministic=True)
                obs, r, te, tr, info = env.step(act)
                ret += r / env_cfg.reward_scale
                done = te or tr
            succ += bool(info["is_success"])
            coll += info["outcome"].startswith("collision")
            tout += info["outcome"] == "timeout"
        out[fam] = {
            "success": succ / episodes,
            "collision": coll / episodes,
            "timeout": tout / episodes,
            "return": ret / episodes,
        }
    return out


# --------------------------------------------------------------------------------------
# Callback: curriculum, logging, progress bar, evaluation, checkpoints
# --------------------------------------------------------------------------------------

REWARD_TERMS = ("r_arrival", "r_collision", "r_progress", "r_steer", "r_steer_change", "r_time")


def _make_callback(
    cfg: VelocityTrainConfig,
    out: Path,
    tracker: CurriculumTracker,
    wall0: float,
    total: int,
    progress: bool,
) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class VelocityTrainCallback(BaseCallback):
        """Curriculum, per-term logging, tqdm, held-out evaluation and checkpoints."""

        def __init__(self) -> None:
            super().__init__()
            self.tracker = tracker
            self._sums: list[dict[str, float]] = []
            self._recent: list[bool] = []
            self._bar: Any = None
            self._next_eval = 0
            self._next_ckpt = 0
            self._t_start = 0.0
            self._steps_start = 0

        def _on_training_start(self) -> None:
            n = self.training_env.num_envs
            self._sums = [dict.fromkeys(REWARD_TERMS, 0.0) for _ in range(n)]
            self._t_start = time.perf_counter()
            self._steps_start = self.num_timesteps
            self._next_eval = _next_multiple(self.num_timesteps, cfg.eval_every)
            self._next_ckpt = _next_multiple(self.num_timesteps, cfg.checkpoint_every)
            self._apply_stage()
            if progress:
                from tqdm import tqdm

                self._bar = tqdm(
                    total=total,
                    initial=self.num_timesteps,
                    unit="step",
                    dynamic_ncols=True,
                    mininterval=2.0,
                )

        def _apply_stage(self) -> None:
            st = self.tracker.stage
            self.training_env.env_method("set_stage", list(st.families), list(st.weights))

        def _on_step(self) -> bool:
            infos = self.locals["infos"]
            for i, info in enumerate(infos):
                s = self._sums[i]
                for k in REWARD_TERMS:
                    s[k] += float(info.get(k, 0.0))
                if "is_success" in info:
                    ok = bool(info["is_success"])
                    self._recent.append(ok)
                    for k in REWARD_TERMS:
                        self.logger.record_mean(f"reward/{k}", s[k])
                        s[k] = 0.0
                    self.logger.record_mean(f"episode/success_{info['family']}", float(ok))
                    self.logger.record_mean(
                        "episode/collision", float(info["outcome"].startswith("collision"))
                    )
                    self.logger.record_mean("episode/timeout", float(info["outcome"] == "timeout"))
                    if self.tracker.record(ok, self.num_timesteps):
                        self._apply_stage()
                        self._log_event({"promotion": self.tracker.history[-1]})
            if self.tracker.maybe_promote(self.num_timesteps):
                self._apply_stage()
                self._log_event({"promotion": self.tracker.history[-1]})
            self.logger.record("curriculum/stage", self.tracker.stage_index)
            self.logger.record("curriculum/rolling_success", self.tracker.success_rate)
            el = time.perf_counter() - self._t_start
            if el > 0:
                self.logger.record(
                    "time/env_steps_per_s", (self.num_timesteps - self._steps_start) / el
                )
            if self._bar is not None:
                self._bar.n = min(self.num_timesteps, total)
                self._bar.set_postfix(
                    stage=self.tracker.stage.name,
                    succ=f"{self.tracker.success_rate:.2f}",
                    refresh=False,
                )
                self._bar.update(0)
            if cfg.eval_every and self.num_timesteps >= self._next_eval:
                self._next_eval += cfg.eval_every
                self._evaluate()
            if cfg.checkpoint_every and self.num_timesteps >= self._next_ckpt:
                self._next_ckpt += cfg.checkpoint_every
                save_checkpoint(self.model, cfg, out, self.tracker, wall0)
            if cfg.max_wall_s and _elapsed(out) + time.time() - wall0 >= cfg.max_wall_s:
                self._log_event({"stop": "max_wall_s"})
                return False
            return True

        def _evaluate(self) -> None:
            t0 = time.perf_counter()
            res = evaluate_model(self.model, cfg.env, cfg.eval_families, cfg.eval_episodes)
            for fam, r in res.items():
                for k, v in r.items():
                    self.logger.record(f"eval/{fam}_{k}", v)
            self._log_event({"eval": res, "eval_wall_s": time.perf_counter() - t0})

        def _log_event(self, ev: dict[str, Any]) -> None:
            ev = {
                "env_steps": self.num_timesteps,
                "wall_s": round(_elapsed(out) + time.time() - wall0, 1),
                "stage": self.tracker.stage.name,
                **ev,
            }
            with (out / "events.jsonl").open("a") as f:
                f.write(json.dumps(ev) + "\n")
            if self._bar is not None:
                self._bar.write(json.dumps(ev))

        def _on_training_end(self) -> None:
            if self._bar is not None:
                self._bar.close()

    return VelocityTrainCallback()


def _next_multiple(n: int, every: int) -> int:
    if every <= 0:
        return 2**62
    return (n // every + 1) * every


# --------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------


def save_checkpoint(
    model: Any, cfg: VelocityTrainConfig, out: Path, tracker: CurriculumTracker, wall0: float
) -> None:
    """Write ``<out>/checkpoint/`` atomically enough: files first, ``state.json`` last."""
    ck = out / "checkpoint"
    ck.mkdir(parents=True, exist_ok=True)
    model.save(ck / "model_tmp.zip")
    os.replace(ck / "model_tmp.zip", ck / "model.zip")
    if hasattr(model, "save_replay_buffer"):
        model.save_replay_buffer(ck / "replay_tmp.pkl")
        os.replace(ck / "replay_tmp.pkl", ck / "replay.pkl")
    state = {
        "num_timesteps": int(model.num_timesteps),
        "elapsed_s": _elapsed(out) + (time.time() - wall0),
        "curriculum": tracker.state_dict(),
    }
    (ck / "state_tmp.json").write_text(json.dumps(state))
    os.replace(ck / "state_tmp.json", ck / "state.json")


def _elapsed(out: Path) -> float:
    """Wall time [s] of the earlier segments of a resumed run."""
    p = out / "checkpoint" / "resumed_from_s.txt"
    return float(p.read_text()) if p.exists() else 0.0


# --------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------


def _terminate_workers_on_sigterm(env: Any) -> Any:
    """On SIGTERM, stop the SubprocVecEnv workers and exit (status 143). Unwinding with an
    exception instead can hang in ``SubprocVecEnv.close`` when the signal arrives while the
    main process waits on a worker's pipe; the last checkpoint is what a resume uses."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(*_: Any) -> None:
        for p in getattr(env, "processes", []):
            p.terminate()
        os._exit(143)

    return signal.signal(signal.SIGTERM, handler)


def train(
    algo: str,
    config: VelocityTrainConfig | str | Path | None = None,
    seed: int = 0,
    out_dir: str | Path = "runs/velocity",
    progress: bool = True,
    resume: bool = True,
    init_from: str | Path | None = None,
) -> Path:
    """Train ``algo`` (ppo | sac | psd) and return the output folder.

    ``config`` is a :class:`VelocityTrainConfig`, a YAML path or a config name (``quick``,
    ``speed_0.2``; see :func:`load_config`). With ``resume`` and a checkpoint in ``out_dir``,
    training continues from it (steps, curriculum stage, replay buffer). ``init_from`` (a
    PPO/PSD checkpoint folder) starts a new run from that policy's weights
    (:func:`init_from_checkpoint`; ignored when ``out_dir`` already holds a checkpoint);
    ``out_dir/init_from.json`` records the source and its training budget."""
    import torch

    cfg = config if isinstance(config, VelocityTrainConfig) else load_config(config, algo)
    if cfg.algo != algo:
        raise ConfigError(f"config algo {cfg.algo!r} does not match {algo!r}")
    if init_from is not None:
        check_init_source(cfg, Path(init_from))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    (out / "config.yaml").write_text(yaml.safe_dump(to_mapping(cfg), sort_keys=False))
    wall0 = time.time()
    tracker = CurriculumTracker(cfg.curriculum)
    env = make_vec_env(cfg, seed)
    keep_freed_memory()  # after the env workers start: only the learner needs it
    previous_handler = _terminate_workers_on_sigterm(env)
    ck = out / "checkpoint"
    tb = str(out / "tb")
    try:
        if resume and (ck / "state.json").exists() and (ck / "model.zip").exists():
            state = json.loads((ck / "state.json").read_text())
            model = _algo_class(cfg).load(
                ck / "model.zip", env=env, device="cpu", tensorboard_log=tb
            )
            if (ck / "replay.pkl").exists() and hasattr(model, "load_replay_buffer"):
                model.load_replay_buffer(ck / "replay.pkl")
            tracker.load_state_dict(state["curriculum"])
            (ck / "resumed_from_s.txt").write_text(str(state["elapsed_s"]))
            reset = False
            print(f"resuming from {ck} at {model.num_timesteps} steps, stage {tracker.stage.name}")
        else:
            model = build_model(cfg, env, seed, tb)
            if init_from is not None:
                rec = init_from_checkpoint(model, cfg, Path(init_from))
                (out / "init_from.json").write_text(json.dumps(rec, indent=1))
            (ck / "resumed_from_s.txt").unlink(missing_ok=True)
            reset = True
        use_update_threads(model, cfg)
        remaining = cfg.total_steps - int(model.num_timesteps)
        cb = _make_callback(cfg, out, tracker, wall0, cfg.total_steps, progress)
        t0 = time.perf_counter()
        steps0 = int(model.num_timesteps)
        if remaining > 0:
            model.learn(remaining, callback=cb, reset_num_timesteps=reset, tb_log_name=algo)
        seg = time.perf_counter() - t0
        save_checkpoint(model, cfg, out, tracker, wall0)
        wall = _elapsed(out) + (time.time() - wall0)
        n_updates = int(getattr(model, "_n_updates", 0))
        if cfg.algo in ("ppo", "psd"):
            # SB3 PPO counts epochs in _n_updates; each epoch has rollout / batch minibatches.
            grad_steps = n_updates * max(1, cfg.ppo.n_steps * cfg.n_envs // cfg.ppo.batch_size)
        else:
            grad_steps = n_updates
        save_checkpoint_folder(
            model,
            cfg.algo,
            cfg.env,
            out,
            **{
                "seed": seed,
                "model_class": type(model).__name__,
                "env_steps": int(model.num_timesteps),
                "wall_s": round(wall, 1),
                "segment_env_steps_per_s": round(
                    (model.num_timesteps - steps0) / max(seg, 1e-9), 1
                ),
                "gradient_steps": grad_steps,
                "sb3_n_updates": n_updates,
                "curriculum": tracker.state_dict(),
                **(
                    {"init_from": json.loads((out / "init_from.json").read_text())}
                    if (out / "init_from.json").exists()
                    else {}
                ),
            },
        )
    finally:
        env.close()
        if previous_handler is not None:
            import signal

            signal.signal(signal.SIGTERM, previous_handler)
    return out


def add_velocity_train_args(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``navkit train ppo|sac|psd`` (the algo is the positional the lead's
    subcommand passes as ``args.algo``)."""
    parser.add_argument(
        "--config",
        default=None,
        help="YAML file or config name (quick, speed_0.2); default "
        "learned/configs/velocity_<algo>.yaml",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default=None, help="output folder (default runs/<algo>)")
    parser.add_argument("--steps", type=int, default=None, help="override total_steps")
    parser.add_argument("--no-progress", action="store_true", help="no tqdm bar")
    parser.add_argument(
        "--no-resume", action="store_true", help="start from scratch even if OUT has a checkpoint"
    )
    parser.add_argument(
        "--init-from",
        default=None,
        metavar="CHECKPOINT_DIR",
        help="ppo/psd: start from a PPO/PSD checkpoint folder's policy weights",
    )


def run_velocity_train(args: argparse.Namespace) -> int:
    """Run ``navkit train <algo>`` from parsed :func:`add_velocity_train_args` arguments."""
    algo = str(args.algo)
    cfg = load_config(args.config, algo)
    if getattr(args, "steps", None) is not None:
        cfg = dataclasses.replace(cfg, total_steps=int(args.steps))
    out = args.out or f"runs/{algo}"
    path = train(
        algo,
        cfg,
        seed=args.seed,
        out_dir=out,
        progress=not args.no_progress,
        resume=not args.no_resume,
        init_from=getattr(args, "init_from", None),
    )
    rec = json.loads((path / "env_config.json").read_text())
    print(
        f"trained {algo}: {rec['env_steps']} env steps in {rec['wall_s']} s -> {path / 'model.zip'}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m navkit.learned.velocity_train")
    p.add_argument("algo", choices=ALGOS)
    add_velocity_train_args(p)
    return run_velocity_train(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())


__all__ = [
    "ALGOS",
    "PPOParams",
    "SACParams",
    "VelocityTrainConfig",
    "add_velocity_train_args",
    "evaluate_model",
    "load_config",
    "run_velocity_train",
    "train",
]
