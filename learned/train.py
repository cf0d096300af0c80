"""Training of PathRL: SB3 SAC (shared-encoder variant) with the curriculum, resumable.

``train(config, seed, out_dir)`` is what ``navkit train pathrl [--config FILE] [--seed S]
[--out DIR]`` calls. A config is a YAML mapping with the sections ``env``
(:class:`~navkit.learned.pathrl_env.PathRLEnvConfig`), ``sac`` (:class:`SACConfig`),
``run`` (:class:`RunConfig`) and ``curriculum`` (:class:`~navkit.learned.curriculum.
Curriculum`; omitted: the paper's two stages). Bundled configs live in
``learned/configs/`` and are named without the suffix (``default``, ``quick``,
``sensor_frames``, ``no_straight``, ``speed_0.2``, ``no_progress``). ``base: NAME`` in a
config inherits another config and overrides it section by section.

What a run writes to ``out_dir``::

    config.yaml             the resolved config (plus seed)
    tb/                     TensorBoard: SB3's train/ and rollout/ scalars plus pathrl/
                            (every reward term, success rate per family, curriculum stage,
                            env and gradient steps/s) and eval/ (held-out success)
    */model.json            beside every model: the env config the planner needs
    checkpoint/model.zip    latest model; replay_buffer.pkl; state.json (curriculum,
                            counters, wall time) -- a killed run resumes from here
    best/model.zip          the best model by held-out evaluation (with best/eval.json)
    final/model.zip         the model at the end of the run
    curriculum.json         promotions (stage, env step, wall time, rolling success)

Vectorised environments: ``n_envs`` copies in ``SubprocVecEnv`` workers (``vec: subproc``)
or in-process (``dummy``). Learner and workers share the machine's two cores; torch uses
``torch_threads`` threads in the learner and one in each worker.
"""

from __future__ import annotations

import json
import os
import time
from collections import defaultdict, deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from navkit.learned.allocator import keep_freed_memory
from navkit.learned.curriculum import Curriculum, CurriculumTracker, paper_curriculum
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig
from navkit.learned.pathrl_planner import write_metadata

from navkit.config import ConfigError, from_mapping, to_mapping
from navkit.io import load_yaml_mapping

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
REWARD_TERMS = ("r_goal", "r_safe", "r_curvature", "r_straight", "r_progress", "r_steer_change")
#: Seeds ``EVAL_SEED_BASE + k`` are used for periodic held-out evaluation in training.
EVAL_SEED_BASE = 5_000


@dataclass(frozen=True)
class SACConfig:
    """Hyper-parameters of SAC (stable-baselines3 names)."""

    learning_rate: float = 3e-4
    buffer_size: int = 60_000
    """Transitions kept; about 42 KB each with the Dict observation (obs + next_obs)."""
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 2_000
    train_freq: int = 1
    gradient_steps: int = 1
    ent_coef: str = "auto"
    features_dim: int = 128
    net_arch: tuple[int, ...] = (128, 128)
    channels: tuple[int, int, int] = (8, 16, 32)
    """Output channels of the extractor's three convolutions."""
    shared_encoder: bool = True
    """Use :class:`navkit.learned.sac.SharedEncoderSAC` (else SB3's SAC, separate CNNs)."""
    mirror_augment: bool = False
    """Left-right mirror augmentation of sampled batches (shared encoder only)."""


@dataclass(frozen=True)
class RunConfig:
    """Length, parallelism, logging, evaluation and checkpointing of a run."""

    total_env_steps: int = 300_000
    """Environment steps (options), summed over the vectorised envs."""
    max_wall_time: float = 0.0
    """Stop after this many seconds [s] of training in this process (0: no limit)."""
    n_envs: int = 2
    vec: Literal["subproc", "dummy"] = "subproc"
    torch_threads: int = 1
    """Learner threads. 1 by default: with other jobs on the 2 cores, 2 OpenMP threads
    oversubscribe and a gradient step got 4.6x slower (benchmarks/bench_pathrl.py)."""
    reward_scale: float = 0.01
    """The learner sees ``reward_scale * r`` (SAC's Q targets stay O(1)); logs show r."""
    checkpoint_every: float = 300.0
    """Seconds [s] between checkpoints (model, replay buffer, state)."""
    save_replay_buffer: bool = True
    """Include the replay buffer in checkpoints (needed for an exact resume)."""
    eval_every: int = 20_000
    """Env steps between held-out evaluations (0: never)."""
    eval_episodes: int = 20
    """Episodes per family per evaluation."""
    eval_families: tuple[str, ...] = ("static16",)
    log_every: int = 1_000
    """Env steps between pathrl/ scalar dumps."""
    progress_bar: bool = True


@dataclass(frozen=True)
class TrainConfig:
    env: PathRLEnvConfig = field(default_factory=PathRLEnvConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    run: RunConfig = field(default_factory=RunConfig)
    curriculum: Curriculum = field(default_factory=paper_curriculum)


def load_config(config: str | Path | dict[str, Any] | TrainConfig | None) -> TrainConfig:
    """A :class:`TrainConfig` from a bundled name, a YAML path, a mapping or itself."""
    if isinstance(config, TrainConfig):
        return config
    if config is None:
        config = "default"
    where = "config"
    if isinstance(config, str | Path):
        p = Path(config)
        if not p.exists() and (CONFIG_DIR / f"{config}.yaml").exists():
            p = CONFIG_DIR / f"{config}.yaml"
        if not p.exists():
            names = sorted(q.stem for q in CONFIG_DIR.glob("*.yaml"))
            raise ConfigError(
                f"config: no file {str(config)!r} and no bundled config of that "
                f"name; bundled: {names}"
            )
        data = load_yaml_mapping(p, "training config")
        where = f"training config {str(p)!r}"
    else:
        data = dict(config)
    if not isinstance(data, dict):
        raise ConfigError(f"config: expected a mapping, got {type(data).__name__}")
    if "base" in data:
        # ``base: NAME`` inherits a bundled/other config; sections merge key by key.
        data = dict(data)
        base = to_mapping(load_config(data.pop("base")))
        for k, v in data.items():
            base[k] = {**base[k], **v} if isinstance(v, dict) and k != "curriculum" else v
        data = base
    return from_mapping(TrainConfig, data, where)


def _make_env(cfg: PathRLEnvConfig, seed: int) -> Any:
    def thunk() -> PathRLEnv:
        import torch

        torch.set_num_threads(1)
        env = PathRLEnv(cfg)
        env.reset(seed=seed)
        return env

    return thunk


def evaluate_policy_env(
    model: Any, cfg: PathRLEnvConfig, families: tuple[str, ...], seeds: list[int]
) -> dict[str, dict[str, float]]:
    """Deterministic episodes in a fresh :class:`PathRLEnv` per family on the given
    scenario ``seeds``; per family: success rate, collision rate, mean options, reward."""
    out: dict[str, dict[str, float]] = {}
    env = PathRLEnv(replace(cfg, families=families, weights=()))
    for fam in families:
        succ, coll, opts, rews = [], [], [], []
        for s in seeds:
            obs, _ = env.reset(seed=s, options={"family": fam, "scenario_seed": s})
            done, n, tot = False, 0, 0.0
            info: dict[str, Any] = {}
            while not done:
                a, _ = model.predict(obs, deterministic=True)
                obs, r, te, tr, info = env.step(a)
                done = te or tr
                n += 1
                tot += r
            succ.append(info["outcome"] == "success")
            coll.append(str(info["outcome"]).startswith("collision"))
            opts.append(n)
            rews.append(tot)
        out[fam] = {
            "success": float(np.mean(succ)),
            "collision": float(np.mean(coll)),
            "options": float(np.mean(opts)),
            "return": float(np.mean(rews)),
        }
    return out


class _Monitor:
    """Episode bookkeeping, curriculum, TensorBoard scalars, checkpoints (an SB3 callback)."""

    def __init__(
        self, cfg: TrainConfig, out: Path, tracker: CurriculumTracker, state: dict[str, Any]
    ) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        monitor = self

        class _CB(BaseCallback):
            def _on_training_start(self) -> None:
                monitor.on_start(self)

            def _on_step(self) -> bool:
                return monitor.on_step(self)

            def _on_training_end(self) -> None:
                monitor.on_end(self)

        self.callback = _CB()
        self.cfg, self.out, self.tracker, self.state = cfg, out, tracker, state
        n = cfg.run.n_envs
        self.ep_terms: list[dict[str, float]] = [defaultdict(float) for _ in range(n)]
        self.recent: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=100))
        self.fam_success: dict[str, deque[float]] = defaultdict(lambda: deque(maxlen=100))
        self.t_start = time.time()
        self.wall_before = float(state.get("wall_time", 0.0))
        self.last_ckpt = time.time()
        self.last_log_steps = 0
        self.last_eval_steps = int(state.get("last_eval_steps", 0))
        self.best = float(state.get("best_eval", -1.0))
        self.rate_t, self.rate_steps, self.rate_updates = time.time(), 0, 0
        self.bar: Any = None

    # helpers -------------------------------------------------------------------------
    def wall_time(self) -> float:
        return self.wall_before + time.time() - self.t_start

    def on_start(self, cb: Any) -> None:
        self.rate_steps = cb.model.num_timesteps
        self.rate_updates = cb.model._n_updates
        if self.cfg.run.progress_bar:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.cfg.run.total_env_steps,
                initial=cb.model.num_timesteps,
                unit="opt",
                dynamic_ncols=True,
                mininterval=2.0,
            )

    def on_step(self, cb: Any) -> bool:
        model = cb.model
        steps = int(model.num_timesteps)
        infos = cb.locals.get("infos", [])
        dones = cb.locals.get("dones", np.zeros(len(infos), bool))
        for i, info in enumerate(infos):
            for k in REWARD_TERMS:
                self.ep_terms[i][k] += float(info.get(k, 0.0))
            self.ep_terms[i]["control_steps"] += info.get("control_steps", 0)
            self.ep_terms[i]["options"] += 1
            self.ep_terms[i]["interrupted"] += float(info.get("interrupted", False))
            if dones[i]:
                fam = info.get("family", "?")
                ok = bool(info.get("is_success", False))
                self.fam_success[fam].append(float(ok))
                self.recent["success"].append(float(ok))
                self.recent["collision"].append(
                    float(str(info.get("outcome", "")).startswith("collision"))
                )
                for k, v in self.ep_terms[i].items():
                    self.recent[k].append(v)
                self.ep_terms[i] = defaultdict(float)
                stage_before = self.tracker.stage_index
                if self.tracker.record(ok, steps) or self.tracker.stage_index != stage_before:
                    self._enter_stage(model, steps)
        if self.tracker.maybe_promote(steps):
            self._enter_stage(model, steps)
        if self.bar is not None:
            self.bar.update(steps - self.bar.n)
            if steps % 200 < len(infos):
                self.bar.set_postfix(
                    stage=self.tracker.stage.name, succ=f"{self.tracker.success_rate:.2f}"
                )
        if steps - self.last_log_steps >= self.cfg.run.log_every:
            self._log(model, steps)
        run = self.cfg.run
        if run.eval_every and steps - self.last_eval_steps >= run.eval_every:
            self._evaluate(model, steps)
        if time.time() - self.last_ckpt >= run.checkpoint_every:
            self.checkpoint(model)
        if run.max_wall_time and time.time() - self.t_start >= run.max_wall_time:
            return False
        return True

    def _enter_stage(self, model: Any, steps: int) -> None:
        st = self.tracker.stage
        model.get_env().env_method("set_stage", list(st.families), list(st.weights))
        rec = dict(self.tracker.history[-1]) if self.tracker.history else {}
        rec["wall_time"] = self.wall_time()
        self.state.setdefault("promotions", []).append(rec)
        (self.out / "curriculum.json").write_text(json.dumps(self.state["promotions"], indent=1))
        print(
            f"\n[curriculum] -> stage {st.name} at {steps} env steps, {self.wall_time():.0f} s",
            flush=True,
        )

    def _log(self, model: Any, steps: int) -> None:
        lg = model.logger
        for k, v in self.recent.items():
            if v:
                lg.record(f"pathrl/ep_{k}", float(np.mean(v)))
        for fam, v in self.fam_success.items():
            if v:
                lg.record(f"pathrl/success_{fam}", float(np.mean(v)))
        lg.record("pathrl/stage", self.tracker.stage_index)
        lg.record("pathrl/stage_success_rolling", self.tracker.success_rate)
        now = time.time()
        dt = max(now - self.rate_t, 1e-9)
        lg.record("pathrl/env_steps_per_s", (steps - self.rate_steps) / dt)
        lg.record("pathrl/grad_steps_per_s", (model._n_updates - self.rate_updates) / dt)
        lg.record("pathrl/wall_time", self.wall_time())
        self.rate_t, self.rate_steps, self.rate_updates = now, steps, model._n_updates
        lg.dump(steps)
        self.last_log_steps = steps
        if self.bar is None:
            succ = np.mean(self.recent["success"]) if self.recent["success"] else 0.0
            print(
                f"[{self.wall_time():7.0f} s] env steps {steps} updates {model._n_updates} "
                f"stage {self.tracker.stage.name} rolling succ {self.tracker.success_rate:.2f} "
                f"(last 100 eps {succ:.2f}) episodes {len(self.recent['success'])}",
                flush=True,
            )

    def _evaluate(self, model: Any, steps: int) -> None:
        run = self.cfg.run
        seeds = [EVAL_SEED_BASE + k for k in range(run.eval_episodes)]
        res = evaluate_policy_env(model, self.cfg.env, run.eval_families, seeds)
        for fam, r in res.items():
            for k, v in r.items():
                model.logger.record(f"eval/{fam}_{k}", v)
        score = float(np.mean([r["success"] for r in res.values()]))
        model.logger.record("eval/success_mean", score)
        self.last_eval_steps = steps
        self.state["last_eval_steps"] = steps
        hist = self.state.setdefault("evals", [])
        hist.append(
            {
                "env_steps": steps,
                "wall_time": self.wall_time(),
                "stage": self.tracker.stage.name,
                "results": res,
            }
        )
        (self.out / "evals.json").write_text(json.dumps(hist, indent=1))
        print(
            f"\n[eval] {steps} env steps, {self.wall_time():.0f} s: "
            + ", ".join(
                f"{f} succ {r['success']:.2f} coll {r['collision']:.2f}" for f, r in res.items()
            ),
            flush=True,
        )
        if score >= self.best:
            self.best = score
            self.state["best_eval"] = score
            d = self.out / "best"
            d.mkdir(exist_ok=True)
            model.save(d / "model.zip")
            write_metadata(d / "model.zip", self.cfg.env)
            (d / "eval.json").write_text(json.dumps(hist[-1], indent=1))

    def checkpoint(self, model: Any) -> None:
        d = self.out / "checkpoint"
        d.mkdir(exist_ok=True)
        tmp = d / "tmp"
        tmp.mkdir(exist_ok=True)
        model.save(tmp / "model.zip")
        write_metadata(tmp / "model.zip", self.cfg.env)
        names = ["model.zip", "model.json", "state.json"]
        if self.cfg.run.save_replay_buffer:
            model.save_replay_buffer(tmp / "replay_buffer.pkl")
            names.insert(1, "replay_buffer.pkl")
        self.state.update(
            tracker=self.tracker.state_dict(),
            wall_time=self.wall_time(),
            num_timesteps=int(model.num_timesteps),
            n_updates=int(model._n_updates),
        )
        (tmp / "state.json").write_text(json.dumps(self.state, indent=1))
        for name in names:
            os.replace(tmp / name, d / name)  # state.json last: it marks a complete set
        self.last_ckpt = time.time()

    def on_end(self, cb: Any) -> None:
        if self.bar is not None:
            self.bar.close()


def _init_source(src_run: Path) -> tuple[Path, Path | None, dict[str, Any], dict[str, Any]]:
    """``(model, replay buffer or None, env mapping, state)`` of a fine-tuning source: a run
    folder (its checkpoint, complete) or a model ``.zip`` with its sidecar JSON (a shipped
    checkpoint or a snapshot: weights, critic and optimiser state, no replay buffer; the run
    starts a fresh curriculum with the policy's actions from the first step)."""
    from navkit.learned.pathrl_planner import metadata_path, resolve_checkpoint

    if src_run.suffix == ".zip" or (not src_run.exists() and "/" not in str(src_run)):
        model = resolve_checkpoint(str(src_run))
        meta_p = metadata_path(model)
        if not (model.exists() and meta_p.exists()):
            raise ConfigError(
                f"init_from: {src_run} names no model with its metadata ({model} and {meta_p.name})"
            )
        from stable_baselines3.common.save_util import load_from_zip_file

        data, _, _ = load_from_zip_file(model, device="cpu", load_data=True)
        steps = int((data or {}).get("num_timesteps", 0))
        state = {"num_timesteps": steps, "last_eval_steps": steps, "wall_time": 0.0}
        return model, None, dict(json.loads(meta_p.read_text()).get("env", {})), state
    src = src_run / "checkpoint"
    if not ((src / "state.json").exists() and (src / "model.zip").exists()):
        raise ConfigError(
            f"init_from: {src_run} has no complete checkpoint (checkpoint/model.zip and "
            "checkpoint/state.json)"
        )
    src_cfg = (
        load_yaml_mapping(src_run / "config.yaml", "run config")
        if (src_run / "config.yaml").exists()
        else {}
    )
    rb = src / "replay_buffer.pkl"
    state = json.loads((src / "state.json").read_text())
    return src / "model.zip", rb if rb.exists() else None, dict(src_cfg.get("env", {})), state


def _copy_init_checkpoint(src_run: Path, cfg: TrainConfig, ckpt: Path, out: Path) -> None:
    """Copy ``src_run``'s checkpoint (or model) into ``ckpt`` for a fine-tuning run (see
    :func:`train`)."""
    import shutil

    model, replay, env_map, state = _init_source(src_run)
    src_env = from_mapping(PathRLEnvConfig, env_map, "init_from env")
    for key in (
        "action_map",
        "h_max",
        "s_max",
        "h1_rel",
        "k_jump",
        "observe_steering",
        "frames",
        "speed",
    ):
        a, b = getattr(src_env, key), getattr(cfg.env, key)
        if a != b:
            raise ConfigError(
                f"init_from: {src_run} was trained with env.{key} = {a!r}, this config has "
                f"{b!r}; a fine-tuning run must keep the policy's action and observation"
            )
    ckpt.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model, ckpt / "model.zip")
    if replay is not None:
        shutil.copyfile(replay, ckpt / "replay_buffer.pkl")
    state.pop("best_eval", None)  # this run keeps its own best model
    write_metadata(ckpt / "model.zip", cfg.env)
    (ckpt / "state.json").write_text(json.dumps(state, indent=1))
    record = {
        "source": str(src_run),
        "replay_buffer": replay is not None,
        "num_timesteps": state.get("num_timesteps"),
        "wall_time": state.get("wall_time"),
        "stage_index": state.get("tracker", {}).get("stage_index"),
    }
    (out / "init_from.json").write_text(json.dumps(record, indent=1))


def train(
    config: str | Path | dict[str, Any] | TrainConfig | None = None,
    seed: int = 0,
    out_dir: str | Path = "runs/pathrl",
    resume: bool = True,
    init_from: str | Path | None = None,
) -> Path:
    """Train PathRL; returns the path of the final model. Resumes from
    ``out_dir/checkpoint`` when it holds a complete checkpoint and ``resume`` is True.

    ``init_from`` (a run folder) starts a fine-tuning run: when ``out_dir`` has no checkpoint
    yet, the other run's checkpoint (model, replay buffer, curriculum state, counters and
    wall time) is copied in and training continues from it under this config, which must
    keep the other run's action map, frames and speed. ``out_dir/init_from.json`` records
    where it started."""
    import torch
    from navkit.learned.networks import policy_kwargs
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    cfg = load_config(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.run.torch_threads)
    (out / "config.yaml").write_text(
        yaml.safe_dump({**to_mapping(cfg), "seed": seed}, sort_keys=False)
    )
    tracker = CurriculumTracker(cfg.curriculum)
    ckpt = out / "checkpoint"
    state: dict[str, Any] = {"seed": seed}
    resuming = resume and (ckpt / "state.json").exists()
    if init_from is not None and not resuming:
        _copy_init_checkpoint(Path(init_from), cfg, ckpt, out)
        resuming = True
    if resuming:
        state = json.loads((ckpt / "state.json").read_text())
        if "tracker" in state:  # absent when a model-only fine-tune starts its curriculum
            tracker.load_state_dict(state["tracker"])
    stage = tracker.stage
    env_cfg = replace(cfg.env, families=stage.families, weights=stage.weights)
    n = cfg.run.n_envs
    base_seed = seed * 1000 + (int(state.get("num_timesteps", 0)) % 997)
    thunks = [_make_env(env_cfg, base_seed + i) for i in range(n)]
    venv = SubprocVecEnv(thunks) if cfg.run.vec == "subproc" and n > 1 else DummyVecEnv(thunks)
    torch.set_num_threads(cfg.run.torch_threads)  # DummyVecEnv thunks ran in this process
    keep_freed_memory()  # the learner's per-step buffers stay warm (navkit.learned.allocator)

    scaled = _ScaleReward(venv, cfg.run.reward_scale)
    s = cfg.sac
    cls = SharedEncoderSAC if s.shared_encoder else SAC
    if resuming:
        model = cls.load(ckpt / "model.zip", env=scaled, device="cpu")
        if (ckpt / "replay_buffer.pkl").exists():
            model.load_replay_buffer(ckpt / "replay_buffer.pkl")
        elif model.replay_buffer is not None and model.replay_buffer.size() == 0:
            # A model-only fine-tune: fill learning_starts transitions before updating (SB3
            # acts at random until then, as at the start of any run).
            model.learning_starts = int(model.num_timesteps) + s.learning_starts
        print(
            f"resumed from {ckpt} at {model.num_timesteps} env steps, stage {stage.name}",
            flush=True,
        )
    else:
        model = cls(
            "MultiInputPolicy",
            scaled,
            learning_rate=s.learning_rate,
            buffer_size=s.buffer_size,
            batch_size=s.batch_size,
            gamma=s.gamma,
            tau=s.tau,
            learning_starts=s.learning_starts,
            train_freq=s.train_freq,
            gradient_steps=s.gradient_steps,
            ent_coef=s.ent_coef,
            policy_kwargs=policy_kwargs(s.features_dim, s.net_arch, s.shared_encoder, s.channels),
            seed=seed,
            device="cpu",
            verbose=0,
        )
    if isinstance(model, SharedEncoderSAC):
        model.mirror_augment = s.mirror_augment
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
    mon = _Monitor(cfg, out, tracker, state)
    remaining = cfg.run.total_env_steps - int(model.num_timesteps)
    try:
        if remaining > 0:
            model.learn(
                remaining,
                callback=mon.callback,
                reset_num_timesteps=not resuming,
                log_interval=10_000_000,
            )
        mon.checkpoint(model)
        final = out / "final"
        final.mkdir(exist_ok=True)
        model.save(final / "model.zip")
        write_metadata(final / "model.zip", cfg.env)
        (final / "state.json").write_text(json.dumps(mon.state, indent=1))
    finally:
        venv.close()
    return out / "final" / "model.zip"


class _ScaleReward:
    """VecEnv wrapper: multiplies rewards by ``scale`` (infos keep the paper's terms)."""

    def __new__(cls, venv: Any, scale: float) -> Any:
        from stable_baselines3.common.vec_env import VecEnvWrapper

        class Scaled(VecEnvWrapper):
            def reset(self) -> Any:
                return self.venv.reset()

            def step_wait(self) -> Any:
                obs, rew, done, info = self.venv.step_wait()
                return obs, rew * scale, done, info

        return Scaled(venv)
