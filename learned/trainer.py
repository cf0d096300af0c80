"""One trainer for every learned planner: ``navkit train {pathrl,sac,ppo,psd}``.

The algorithms and their environments:

=========  ==============================================  ===========================
algorithm  environment                                     learner (stable-baselines3)
=========  ==============================================  ===========================
pathrl     ``navkit/PathRL-v0`` (one step = one path)       SAC, shared encoder
sac        ``navkit/Velocity-v0``                           SAC, shared encoder
ppo        ``navkit/Velocity-v0``                           PPO
psd        ``navkit/Velocity-v0`` with the pedestrian map   PPO
=========  ==============================================  ===========================

**Config** (YAML; bundled ones in ``learned/configs/<algorithm>/<name>.yaml``, named by
``<name>``): frozen dataclasses that refuse unknown keys. Sections::

    run:      seed, budget (total_env_steps, max_wall_time [s]), checkpoint_every and
              eval_every [env steps], eval_episodes, eval_families, log_every, curriculum
              (a list of stages, navkit.learned.curriculum.Stage), n_envs, vec,
              torch_threads, update_threads, save_replay_buffer, progress_bar, peers
    env:      the environment's config (PathRLEnvConfig or VelocityEnvConfig)
    network:  the extractor and heads (features_dim, net_arch, channels)
    sac:      pathrl and sac only (SACConfig)
    ppo:      ppo and psd only (PPOConfig)
    base:     NAME of a bundled config of the same algorithm whose sections this one
              overrides key by key
    chain:    runs that come before this one (below)
    variant_of: NAME of a bundled config whose whole plan (its chain and its own run) this
              one repeats with its sections applied over every run: "NAME with one change"
              (an ablation, another speed); such a config has no chain, carry or base
    carry:    how this run starts from the last run of the chain: ``weights`` (its final
              policy's weights, entropy coefficient included; fresh optimiser, replay
              buffer and counters) or ``checkpoint`` (its checkpoint: replay buffer,
              optimiser and counters; the curriculum goes on in its stage when the stage
              names are the same, else this run's curriculum starts)

Env steps are environment steps summed over the vectorised envs (PathRL: paths).

**Chains.** A model made by several runs in a row is one config: ``chain`` lists the runs
before this one, each either ``{config: NAME}`` (a bundled config of this or another
algorithm, itself replayed with its own chain) or ``{name: N, carry: ..., run: {...},
env: {...}, ...}`` (this config with those sections changed). One command replays the
whole chain: each run writes ``<out>/<name>/`` and the config's own run writes ``<out>``;
a run whose ``final/`` exists is not run again, so a killed chain resumes where it stopped.
``--init-from SPEC`` skips the chain: the run starts from SPEC's weights (a shipped model
name such as ``ppo/default``, a model folder, its ``model.zip`` or a run folder), checked
against this config first (compatible algorithm, the environment fields the policy's
inputs and outputs depend on, every tensor's shape but PSD's added input channels).

**What a run writes** in its folder::

    config.yaml       the resolved config of this run
    tb/               TensorBoard: every reward term (reward/), success per family, collision
                      and time-out rates and episode length (episode/), curriculum stage and
                      rolling success (curriculum/), env steps per second (time/), the
                      learner's own (train/) and the validation evaluations (eval/)
    events.jsonl      promotions, evaluations, stops (one JSON object a line)
    checkpoint/       model.zip + metadata.json, replay_buffer.pkl (off-policy, with
                      run.save_replay_buffer) and state.json (counters, wall time,
                      curriculum, evaluation bookkeeping), state.json written last: a
                      killed run started again with the same command resumes from it
    best/             the model with the best mean validation success (model folder)
    final/            the model at the end (model folder: what a planner loads)

Periodic evaluation runs deterministic episodes on the seed plan's ``validation`` seeds
(:func:`navkit.seeds.split_seeds`), never on test seeds.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from navkit.learned.curriculum import Curriculum, CurriculumTracker, Stage
from navkit.learned.env_base import SceneConfig
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig
from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig

from navkit.config import ConfigError, from_mapping, require, to_mapping
from navkit.io import load_yaml_mapping
from navkit.seeds import split_seeds

ALGOS = ("pathrl", "sac", "ppo", "psd")
CONFIG_DIR = Path(__file__).resolve().parent / "configs"
CHECKPOINT = "checkpoint"
FINAL = "final"
STATE_FILE = "state.json"
REPLAY_FILE = "replay_buffer.pkl"
INIT_SOURCES = {"pathrl": ("pathrl",), "sac": ("sac",), "ppo": ("ppo",), "psd": ("ppo", "psd")}
"""The algorithms whose weights each algorithm can start from (PPO -> PSD adds inputs)."""
POLICY_ENV_KEYS: dict[str, tuple[str, ...]] = {
    "pathrl": (
        "action_map",
        "h_max",
        "s_max",
        "h1_rel",
        "k_jump",
        "observe_steering",
        "frames",
        "speed",
        "goal_scale",
    ),
    "velocity": ("max_steer", "goal_scale", "include_velocity"),
}
"""Environment fields a policy's observation and action depend on: a run that starts from
another model's weights must share them. Velocity ``max_speed`` may differ: the speed action
and observation are fractions of it."""


# -- config ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunConfig:
    """Seed, budget, periods, evaluation, curriculum and parallelism of one run."""

    seed: int = 0
    """Seeds the learner and the environments' scene sampling (``--seed`` overrides it)."""
    total_env_steps: int = 100_000
    """Env steps of this run (summed over the envs; PathRL: paths)."""
    max_wall_time: float = 0.0
    """Stop (and save as finished) after this much wall time [s] of this run, resumed
    segments included (0: no limit)."""
    checkpoint_every: int = 50_000
    """Env steps between resumable checkpoints (0: only at the end)."""
    save_replay_buffer: bool = True
    """Off-policy: include the replay buffer in checkpoints (an exact resume needs it)."""
    eval_every: int = 20_000
    """Env steps between evaluations on validation seeds (0: never)."""
    eval_episodes: int = 20
    """Episodes per family and evaluation."""
    eval_families: tuple[str, ...] = ("static16",)
    log_every: int = 1_000
    """Env steps between TensorBoard writes."""
    curriculum: tuple[Stage, ...] = ()
    """Curriculum stages (empty: one stage of ``env.families`` and ``env.weights``)."""
    n_envs: int = 2
    vec: Literal["subproc", "dummy"] = "subproc"
    """``subproc``: one process per env; ``dummy``: in this process."""
    torch_threads: int = 1
    """Learner threads while collecting (1: the env workers need the other cores)."""
    update_threads: int = 0
    """PPO/PSD: torch threads of the policy update (0: ``torch_threads``); the workers idle
    while PPO updates."""
    progress_bar: bool = True
    peers: Literal["self_play", "straight"] = "self_play"
    """The other robots of a multi-robot scene (``agents8``): ``self_play`` drives every
    robot by the policy being trained and feeds every robot's transitions to the learner
    (:class:`navkit.learned.multi_env.SelfPlayVecEnv`, the ``n_envs`` scenes in this
    process; SAC's n-step returns made per robot, PPO and PSD with the rollout mask of
    :mod:`navkit.learned.ppo_selfplay`); ``straight``: robot 0 is the learner's, the others
    follow straight lines to their goals. Only used when a stage samples such a family."""

    def __post_init__(self) -> None:
        require(self.seed >= 0, "seed", "must be >= 0")
        require(
            self.peers in ("self_play", "straight"),
            "peers",
            f"unknown {self.peers!r}; known: ['self_play', 'straight']",
        )
        require(self.total_env_steps >= 1, "total_env_steps", "must be >= 1")
        require(self.max_wall_time >= 0, "max_wall_time", "must be >= 0")
        for name in ("checkpoint_every", "eval_every"):
            require(getattr(self, name) >= 0, name, "must be >= 0")
        require(self.eval_episodes >= 1, "eval_episodes", "must be >= 1")
        require(self.log_every >= 1, "log_every", "must be >= 1")
        require(self.n_envs >= 1, "n_envs", "must be >= 1")
        require(self.torch_threads >= 1, "torch_threads", "must be >= 1")
        require(self.update_threads >= 0, "update_threads", "must be >= 0")


@dataclass(frozen=True)
class NetworkConfig:
    """The lean extractor (:class:`navkit.learned.networks.PathRLExtractor`) and heads."""

    features_dim: int = 128
    net_arch: tuple[int, ...] = (128, 128)
    channels: tuple[int, int, int] = (8, 16, 32)
    """Output channels of the extractor's three convolutions."""


@dataclass(frozen=True)
class SACConfig:
    """SAC hyper-parameters (stable-baselines3 names)."""

    learning_rate: float = 3e-4
    buffer_size: int = 60_000
    """Transitions kept: about 9 KB each with one-step returns or in self-play (PathRL's
    3 x 84 x 84 frames, each stored once: :class:`navkit.learned.replay.FrameReplayBuffer`),
    42 KB with ``n_steps > 1`` without self-play (full stacks of obs and next_obs)."""
    batch_size: int = 256
    gamma: float = 0.99
    tau: float = 0.005
    learning_starts: int = 2_000
    """Random-action transitions collected before the first update."""
    train_freq: int = 1
    """Steps per env between updates."""
    gradient_steps: int = 1
    ent_coef: str = "auto"
    n_steps: int = 1
    """Rewards summed per critic target (n-step returns, :mod:`navkit.learned.replay`)."""
    shared_encoder: bool = True
    """:class:`navkit.learned.sac.SharedEncoderSAC` (else SB3's SAC, separate CNNs)."""
    mirror_augment: bool = False
    """Left-right mirror augmentation of sampled batches (PathRL's layout only)."""

    def __post_init__(self) -> None:
        require(self.n_steps >= 1, "n_steps", "must be >= 1")
        require(self.batch_size >= 1 and self.buffer_size >= 1, "batch_size", "must be >= 1")


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters (stable-baselines3 names)."""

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
class TrainConfig:
    """One run's resolved configuration."""

    algo: str
    run: RunConfig
    env: PathRLEnvConfig | VelocityEnvConfig
    network: NetworkConfig
    sac: SACConfig | None = None
    ppo: PPOConfig | None = None

    @property
    def curriculum(self) -> Curriculum:
        stages = self.run.curriculum or (
            Stage("env", self.env.families, self.env.weights, promote_success=1.1),
        )
        return Curriculum(tuple(stages))

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = {"algo": self.algo}
        for name in ("run", "env", "network", "sac", "ppo"):
            v = getattr(self, name)
            if v is not None:
                out[name] = to_mapping(v)
        return out


@dataclass(frozen=True)
class Link:
    """One run of a chain: its folder name (relative to ``--out``; '' for the config's own
    run), how it starts from the run before (``None``: from scratch) and its config."""

    name: str
    carry: Literal["weights", "checkpoint"] | None
    config: TrainConfig


def algo_section(algo: str) -> str:
    return "sac" if algo in ("pathrl", "sac") else "ppo"


def env_config_class(algo: str) -> type[PathRLEnvConfig] | type[VelocityEnvConfig]:
    return PathRLEnvConfig if algo == "pathrl" else VelocityEnvConfig


def _sections(algo: str) -> tuple[str, ...]:
    return ("run", "env", "network", algo_section(algo))


def build_config(algo: str, data: Mapping[str, Any], where: str) -> TrainConfig:
    """A :class:`TrainConfig` of ``algo`` from resolved sections (no ``base``/``chain``)."""
    known = _sections(algo)
    unknown = sorted(set(data) - set(known) - {"algo"})
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {unknown} (sections of a {algo} config: "
            f"{sorted([*known, 'base', 'chain', 'carry', 'variant_of'])})"
        )
    if data.get("algo", algo) != algo:
        raise ConfigError(f"{where}: algo is {data['algo']!r}, but {algo!r} is trained")
    for name in known:
        if not isinstance(data.get(name, {}), Mapping):
            raise ConfigError(f"{where}: section {name!r} must be a mapping")
    run = from_mapping(RunConfig, data.get("run", {}), f"{where}: run")
    env = from_mapping(env_config_class(algo), data.get("env", {}), f"{where}: env")
    network = from_mapping(NetworkConfig, data.get("network", {}), f"{where}: network")
    sac = ppo = None
    if algo_section(algo) == "sac":
        sac = from_mapping(SACConfig, data.get("sac", {}), f"{where}: sac")
        if sac.mirror_augment and algo != "pathrl":
            raise ConfigError(f"{where}: sac.mirror_augment: only PathRL's layout is mirrored")
    else:
        ppo = from_mapping(PPOConfig, data.get("ppo", {}), f"{where}: ppo")
    if isinstance(env, VelocityEnvConfig) and env.pedestrian_map != (algo == "psd"):
        raise ConfigError(
            f"{where}: env.pedestrian_map: the pedestrian map is PSD's input "
            f"(must be {algo == 'psd'} for {algo})"
        )
    # every family a run samples or evaluates must suit the environment (self-play drives
    # the scenes of several robots: any family)
    self_play = run.peers == "self_play"
    for key, fams, weights in [
        ("run.eval_families", run.eval_families, ()),
        *((f"run.curriculum.{st.name}", st.families, st.weights) for st in run.curriculum),
    ]:
        try:
            if self_play and key != "run.eval_families":
                SceneConfig(families=tuple(fams), weights=tuple(weights))
            else:
                dataclasses.replace(env, families=tuple(fams), weights=tuple(weights))
        except ConfigError as e:
            hint = ""
            if key != "run.eval_families" and "several robots" in str(e):
                hint = " (run.peers: self_play trains on every robot of such a scene)"
            raise ConfigError(f"{where}: {key}: {e}{hint}") from None
    cfg = TrainConfig(algo, run, env, network, sac, ppo)
    return cfg


def config_path(spec: str | Path, algo: str) -> Path:
    """The YAML file of ``spec``: a path, or a bundled name (``quick``, ``default``,
    ``ppo/default``)."""
    p = Path(spec)
    if p.is_file():
        return p
    name = str(spec)
    bundled = CONFIG_DIR / (f"{name}.yaml" if "/" in name else f"{algo}/{name}.yaml")
    if bundled.is_file():
        return bundled
    if p.exists():
        return p  # a directory: refused by the YAML reader, naming it
    names = sorted(q.stem for q in (CONFIG_DIR / algo).glob("*.yaml"))
    raise ConfigError(
        f"config {str(spec)!r}: no such file and no bundled {algo} config of that name; "
        f"bundled: {names}"
    )


def _merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """Sections merged key by key (a section's nested mappings too; lists replaced)."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _merge(out[k], v)
        else:
            out[k] = v
    return out


def _raw(spec: str | Path, algo: str, seen: tuple[Path, ...] = ()) -> tuple[dict[str, Any], str]:
    """The mapping of a config file with its ``base`` applied, and where it came from."""
    p = config_path(spec, algo)
    if p.resolve() in seen:
        raise ConfigError(f"config {str(p)!r}: 'base' refers back to itself")
    where = f"training config {str(p)!r}"
    data = load_yaml_mapping(p, "training config")
    if "base" in data:
        base = data.pop("base")
        if not isinstance(base, str):
            raise ConfigError(f"{where}: base must be a config name, got {base!r}")
        if "variant_of" in data:
            raise ConfigError(f"{where}: base and variant_of: use one of them")
        parent, _ = _raw(base, algo, (*seen, p.resolve()))
        if "variant_of" in parent:
            raise ConfigError(
                f"{where}: base {base!r} is a variant_of config (its runs are its parent's): "
                f"write variant_of: {parent['variant_of']!r} with both configs' changes"
            )
        data = _merge({k: v for k, v in parent.items() if k not in ("chain", "carry")}, data)
    return data, where


def load_plan(
    spec: str | Path | None,
    algo: str,
    changes: Mapping[str, Any] | None = None,
    _seen: tuple[str, ...] = (),
) -> list[Link]:
    """The runs ``navkit train ALGO --config SPEC`` makes, in order (see the module doc).

    ``changes``: sections applied over every run of the plan, after its own (a
    ``variant_of`` config's sections)."""
    if algo not in ALGOS:
        raise ConfigError(f"algo: must be one of {list(ALGOS)}, got {algo!r}")
    data, where = _raw(spec if spec is not None else "default", algo)
    if "variant_of" in data:
        parent = data.pop("variant_of")
        if not isinstance(parent, str):
            raise ConfigError(f"{where}: variant_of must be a config name, got {parent!r}")
        seen = (*_seen, str(config_path(spec if spec is not None else "default", algo).resolve()))
        try:
            parent_path = config_path(parent, algo)
        except ConfigError as e:
            raise ConfigError(f"{where}: variant_of: {e}") from None
        if str(parent_path.resolve()) in seen:
            raise ConfigError(f"{where}: variant_of {parent!r} refers back to itself")
        own_keys = sorted({"chain", "carry"} & set(data))
        if own_keys:
            raise ConfigError(
                f"{where}: a variant_of config changes every run of {parent!r} and has no "
                f"runs of its own; remove {own_keys}"
            )
        extra = sorted(set(data) - set(_sections(algo)))
        if extra:
            known = sorted([*_sections(algo), "variant_of"])
            raise ConfigError(f"{where}: unknown key(s) {extra}; known: {known}")
        try:
            return load_plan(parent, algo, _merge(data, changes or {}), seen)
        except ConfigError as e:
            raise ConfigError(f"{where}: {e}") from None
    chain = data.pop("chain", [])
    carry = data.pop("carry", None)
    if not isinstance(chain, list):
        raise ConfigError(f"{where}: chain must be a list of runs")
    more = dict(changes or {})
    own = build_config(algo, _merge(data, more), where)
    links: list[Link] = []
    for i, item in enumerate(chain):
        at = f"{where}: chain[{i}]"
        if not isinstance(item, Mapping):
            raise ConfigError(f"{at}: must be a mapping")
        if "config" in item:
            extra = sorted(set(item) - {"config"})
            if extra:
                raise ConfigError(f"{at}: a {{config: NAME}} run takes no other key, got {extra}")
            if links:
                raise ConfigError(f"{at}: a {{config: NAME}} run starts a chain (it comes first)")
            ref = str(item["config"])
            ref_algo = ref.split("/")[0] if "/" in ref else algo
            sub = load_plan(ref, ref_algo, more or None)
            short = ref.replace("/", "-")
            links += [
                dataclasses.replace(lk, name=f"{short}/{lk.name}" if lk.name else short)
                for lk in sub
            ]
            continue
        allowed = {"name", "carry", *_sections(algo)}
        extra = sorted(set(item) - allowed)
        if extra:
            raise ConfigError(f"{at}: unknown key(s) {extra}; known: {sorted(allowed)}")
        if not isinstance(item.get("name"), str) or not item["name"]:
            raise ConfigError(f"{at}: needs a name (its folder under --out)")
        sections = {k: v for k, v in item.items() if k not in ("name", "carry")}
        cfg = build_config(algo, _merge(_merge(data, sections), more), at)
        links.append(Link(item["name"], _carry(item.get("carry"), at, first=not links), cfg))
    links.append(Link("", _carry(carry, where, first=not links), own))
    names = [lk.name for lk in links]
    if len(set(names)) != len(names):
        raise ConfigError(f"{where}: the chain's run names repeat: {names}")
    for prev, lk in itertools.pairwise(links):
        if prev.config.algo not in INIT_SOURCES[lk.config.algo]:
            raise ConfigError(f"{where}: cannot start {lk.config.algo} from {prev.config.algo}")
        same = prev.config.algo == lk.config.algo and prev.config.network == lk.config.network
        if lk.carry == "checkpoint" and not same:
            raise ConfigError(
                f"{where}: carry checkpoint: run {lk.name or 'final'!r} must keep the algorithm "
                "and network of the run before it (carry weights can change them)"
            )
    return links


def _carry(value: Any, where: str, first: bool) -> Literal["weights", "checkpoint"] | None:
    if first:
        if value is not None:
            raise ConfigError(f"{where}: carry: the first run of a chain starts from scratch")
        return None
    if value is None:
        return "weights"
    if value not in ("weights", "checkpoint"):
        raise ConfigError(f"{where}: carry must be 'weights' or 'checkpoint', got {value!r}")
    return value


# -- environments and models -------------------------------------------------------------------


def make_env(cfg: TrainConfig, env_config: Any | None = None) -> PathRLEnv | VelocityEnv:
    """An environment of ``cfg``'s algorithm (``env_config`` replaces ``cfg.env``)."""
    ec = cfg.env if env_config is None else env_config
    return PathRLEnv(ec) if cfg.algo == "pathrl" else VelocityEnv(ec)


def _env_thunk(cfg: TrainConfig, env_config: Any, seed: int) -> Any:
    def thunk() -> Any:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        import torch

        torch.set_num_threads(1)
        env = make_env(cfg, env_config)
        env.reset(seed=seed)
        return env

    return thunk


def stage_families(cfg: TrainConfig) -> tuple[str, ...]:
    """Every family a run of ``cfg`` samples (its curriculum's stages, else ``env.families``)."""
    stages = cfg.run.curriculum
    fams = [f for s in stages for f in s.families] if stages else list(cfg.env.families)
    return tuple(dict.fromkeys(fams))


def self_play_slots(cfg: TrainConfig) -> int:
    """Robots per scene a self-play run drives (0: no self-play: ``run.peers`` is
    ``straight`` or no family of the run has several robots)."""
    from navkit.learned.multi_env import robot_count

    most = max(robot_count(f) for f in stage_families(cfg))
    if cfg.run.peers != "self_play" or most <= 1:
        return 0
    return most


def make_vec_env(cfg: TrainConfig, tracker: CurriculumTracker, start_steps: int) -> Any:
    """``run.n_envs`` environments on the tracker's stage; env ``i`` is seeded with
    ``seed * 100_003 + 1_009 * i + start_steps`` (a resumed run draws other scenes). With
    self-play (:func:`self_play_slots`) the ``n_envs`` multi-robot scenes of a
    :class:`navkit.learned.multi_env.SelfPlayVecEnv`, seeded the same way."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    st = tracker.stage
    r = cfg.run
    slots = self_play_slots(cfg)
    if slots:
        from navkit.learned.multi_env import MultiRobotEnv, SelfPlayVecEnv

        scenes = []
        for i in range(r.n_envs):
            env = MultiRobotEnv(
                "path" if cfg.algo == "pathrl" else "velocity", cfg.env, st.families, st.weights
            )
            env.reset(seed=r.seed * 100_003 + 1_009 * i + start_steps)
            scenes.append(env)
        return SelfPlayVecEnv(scenes, slots)
    ec = dataclasses.replace(cfg.env, families=st.families, weights=st.weights)
    fns = [_env_thunk(cfg, ec, r.seed * 100_003 + 1_009 * i + start_steps) for i in range(r.n_envs)]
    if r.vec == "subproc" and r.n_envs > 1:
        return SubprocVecEnv(fns, start_method="fork")
    return DummyVecEnv(fns)


def model_class(cfg: TrainConfig) -> Any:
    if cfg.ppo is not None:
        from stable_baselines3 import PPO

        return PPO
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import SAC

    assert cfg.sac is not None
    return SharedEncoderSAC if cfg.sac.shared_encoder else SAC


def build_model(cfg: TrainConfig, env: Any) -> Any:
    """A fresh model of ``cfg`` on ``env``."""
    from navkit.learned.networks import policy_kwargs

    n = cfg.network
    extra: dict[str, Any] = {}
    if cfg.ppo is not None:
        kw = policy_kwargs(n.features_dim, n.net_arch, True, n.channels)
        kw["net_arch"] = {"pi": list(n.net_arch), "vf": list(n.net_arch)}
        kw["log_std_init"] = cfg.ppo.log_std_init
        extra = _rollout_buffer(cfg)
    else:
        assert cfg.sac is not None
        kw = policy_kwargs(n.features_dim, n.net_arch, cfg.sac.shared_encoder, n.channels)
        flat = self_play_slots(cfg) > 0
        if cfg.sac.n_steps == 1 or flat:
            from navkit.learned.replay import FrameReplayBuffer

            extra = {
                "replay_buffer_class": FrameReplayBuffer,
                "replay_buffer_kwargs": {"flat": flat},
            }
            if cfg.sac.n_steps > 1:
                more = {"n_steps": cfg.sac.n_steps, "gamma": cfg.sac.gamma}
                extra["replay_buffer_kwargs"] |= more
        else:
            from navkit.learned.replay import DictNStepReplayBuffer

            extra = {  # noqa: RUF100
                "replay_buffer_class": DictNStepReplayBuffer,
                "replay_buffer_kwargs": {"n_steps": cfg.sac.n_steps, "gamma": cfg.sac.gamma},
            }
    model = model_class(cfg)(
        "MultiInputPolicy",
        env,
        **sb3_kwargs(cfg),
        **extra,
        policy_kwargs=kw,
        seed=cfg.run.seed,
        device="cpu",
        verbose=0,
    )
    use_self_play_rollouts(model, cfg)
    return model


def _rollout_buffer(cfg: TrainConfig) -> dict[str, Any]:
    """PPO/PSD: the rollout buffer class of ``cfg`` (self-play: the masked one of
    :mod:`navkit.learned.ppo_selfplay`; else SB3's), for building and for loading a
    checkpoint (which may come from a run with the other kind)."""
    from stable_baselines3.common.buffers import DictRolloutBuffer

    if not self_play_slots(cfg):
        return {"rollout_buffer_class": DictRolloutBuffer}
    from navkit.learned.ppo_selfplay import MaskedDictRolloutBuffer

    return {"rollout_buffer_class": MaskedDictRolloutBuffer}


def use_self_play_rollouts(model: Any, cfg: TrainConfig) -> None:
    """PPO/PSD with self-play: collect masked rollouts (no-op otherwise)."""
    if cfg.ppo is None or not self_play_slots(cfg):
        return
    from navkit.learned.ppo_selfplay import use_masked_rollouts

    use_masked_rollouts(model)


def sb3_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """The algorithm section as stable-baselines3 keyword arguments (the section's fields
    carry SB3's names; the ones SB3 does not take are applied by :func:`build_model`)."""
    if cfg.ppo is not None:
        kw = dataclasses.asdict(cfg.ppo)
        kw.pop("log_std_init")
        kw["target_kl"] = cfg.ppo.target_kl or None
        return kw
    assert cfg.sac is not None
    kw = dataclasses.asdict(cfg.sac)
    for own in ("n_steps", "shared_encoder", "mirror_augment"):
        kw.pop(own)
    return kw


def _load_overrides(cfg: TrainConfig) -> dict[str, Any]:
    """Hyper-parameters of ``cfg`` that a loaded checkpoint takes over (a continued run may
    change them); the replay buffer and the entropy coefficient stay the checkpoint's."""
    kw = sb3_kwargs(cfg)
    for kept in ("buffer_size", "ent_coef") if cfg.sac is not None else ():
        kw.pop(kept)
    if cfg.ppo is not None:
        kw.update(_rollout_buffer(cfg))
    return kw


def use_update_threads(model: Any, cfg: TrainConfig) -> None:
    """PPO/PSD: run the policy update with ``run.update_threads`` torch threads and restore
    ``run.torch_threads`` for collection (no-op otherwise)."""
    import torch

    r = cfg.run
    if cfg.ppo is None or r.update_threads in (0, r.torch_threads):
        return
    update = model.train

    def train_with_threads() -> None:
        torch.set_num_threads(r.update_threads)
        try:
            update()
        finally:
            torch.set_num_threads(r.torch_threads)

    model.train = train_with_threads
    # the wrapper closes over the model (its env and workers): keep it out of model.save
    excluded = model._excluded_save_params

    def excluded_save_params() -> list[str]:
        return [*excluded(), "train", "_excluded_save_params"]

    model._excluded_save_params = excluded_save_params


# -- starting from other weights ---------------------------------------------------------------


def init_source(spec: str | Path, cfg: TrainConfig) -> Path:
    """The model folder ``--init-from SPEC`` names, checked against ``cfg`` before anything
    is written: a run folder (its ``final/``, else its ``checkpoint/``), a model folder, its
    ``model.zip``, or a shipped model name."""
    from navkit.learned import model_store

    p = Path(spec)
    folder: Path | None = None
    for cand in (p / FINAL, p / CHECKPOINT, p):
        if (cand / model_store.METADATA_FILE).is_file():
            folder = cand
            break
    if folder is None:
        weights = model_store.resolve_checkpoint(str(spec), cfg.algo)
        model_store.check_weights_file(weights, cfg.algo, str(spec))
        folder = weights.parent
    meta = model_store.read_metadata(folder, cfg.algo)
    allowed = INIT_SOURCES[cfg.algo]
    if meta.algorithm not in allowed:
        raise model_store.CheckpointMismatchError(
            f"init_from: {folder} holds a {meta.algorithm!r} policy; {cfg.algo} can start "
            f"from {' or '.join(allowed)}"
        )
    src_env = from_mapping(env_config_class(meta.algorithm), meta.env, f"{folder} env")
    for key in POLICY_ENV_KEYS["pathrl" if cfg.algo == "pathrl" else "velocity"]:
        a, b = getattr(src_env, key), getattr(cfg.env, key)
        if a != b:
            raise model_store.CheckpointMismatchError(
                f"init_from: {folder} was trained with env.{key} = {a!r}, this config has {b!r}"
            )
    return folder


def load_weights(model: Any, folder: Path) -> dict[str, Any]:
    """Copy the policy of the model folder ``folder`` into ``model`` (a fresh model): every
    tensor of the same shape, and PSD's extra input channels of the first convolution with
    zero weights (so a PPO policy computes the same actions and values in PSD until
    training changes them); SAC's entropy coefficient with it. Returns the record of the
    source."""
    import torch
    from navkit.learned import model_store
    from stable_baselines3.common.save_util import load_from_zip_file

    meta = model_store.read_metadata(folder, "init_from")
    _, params, variables = load_from_zip_file(folder / model_store.WEIGHTS_FILE, device="cpu")
    assert params is not None
    src: dict[str, torch.Tensor] = dict(params["policy"])
    new: dict[str, torch.Tensor] = {}
    for key, t in model.policy.state_dict().items():
        if key not in src:
            raise model_store.CheckpointMismatchError(
                f"init_from: {folder} lacks the policy tensor {key!r}"
            )
        s = src[key]
        if s.shape == t.shape:
            new[key] = s.clone()
        elif key.endswith("conv1.weight") and s.shape[0] == t.shape[0] and s.shape[1] < t.shape[1]:
            w = torch.zeros_like(t)
            w[:, : s.shape[1]] = s
            new[key] = w
        else:
            raise model_store.CheckpointMismatchError(
                f"init_from: policy tensor {key!r} is {tuple(s.shape)} in {folder} but "
                f"{tuple(t.shape)} here (network config differs)"
            )
    model.policy.load_state_dict(new)
    src_log = (variables or {}).get("log_ent_coef")
    own_log = getattr(model, "log_ent_coef", None)
    if src_log is not None and own_log is not None:
        with torch.no_grad():
            own_log.copy_(src_log.reshape(own_log.shape))
    return {
        "source": str(folder),
        "source_algorithm": meta.algorithm,
        "source_env_steps": meta.env_steps,
        "source_wall_time_s": meta.wall_time_s,
    }


# -- evaluation --------------------------------------------------------------------------------


def evaluate(
    model: Any, cfg: TrainConfig, families: tuple[str, ...], episodes: int
) -> dict[str, dict[str, float]]:
    """Deterministic episodes on the first ``episodes`` validation seeds of each family, in
    this process; per family: success, collision and time-out rates, mean return (the
    unscaled sum of the reward terms) and mean episode length [decisions]."""
    env = make_env(cfg, dataclasses.replace(cfg.env, families=families, weights=()))
    out: dict[str, dict[str, float]] = {}
    for fam in families:
        succ = coll = tout = 0
        ret = length = 0.0
        for s in split_seeds("validation", episodes, fam):
            obs, _ = env.reset(seed=s, options={"family": fam, "scene_seed": s})
            done = False
            info: dict[str, Any] = {}
            while not done:
                act, _ = model.predict(obs, deterministic=True)
                obs, _r, te, tr, info = env.step(act)
                ret += sum(float(info[k]) for k in env.reward_terms)
                length += 1
                done = te or tr
            outcome = str(info["outcome"])
            succ += outcome == "success"
            coll += outcome.startswith("collision")
            tout += outcome == "timeout"
        out[fam] = {
            "success": succ / episodes,
            "collision": coll / episodes,
            "timeout": tout / episodes,
            "return": ret / episodes,
            "length": length / episodes,
        }
    return out


# -- one run -----------------------------------------------------------------------------------


@dataclass
class RunState:
    """What a checkpoint's ``state.json`` holds besides the model and replay buffer."""

    start_env_steps: int = 0
    """The model's env-step counter when this run started (a continued checkpoint's)."""
    target_env_steps: int = 0
    wall_time_s: float = 0.0
    """Wall time of this run so far [s] (all its segments)."""
    curriculum: dict[str, Any] = field(default_factory=dict)
    best_eval: float = -1.0
    init_from: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def read(cls, path: Path) -> RunState:
        data = json.loads(path.read_text())
        return cls(**{f.name: data[f.name] for f in dataclasses.fields(cls) if f.name in data})


class Trainer:
    """One run: the environments, the model, the callback, checkpoints, the final model."""

    def __init__(self, cfg: TrainConfig, out: Path, command: str, chain: list[dict[str, Any]]):
        self.cfg, self.out, self.command, self.chain = cfg, out, command, chain
        self.tracker = CurriculumTracker(cfg.curriculum)
        self.state = RunState()
        self.t0 = time.time()
        self.wall_before = 0.0

    # bookkeeping ------------------------------------------------------------------------
    def wall_time(self) -> float:
        return self.wall_before + time.time() - self.t0

    def event(self, ev: dict[str, Any], steps: int) -> None:
        rec = {"env_steps": steps, "wall_time_s": round(self.wall_time(), 1), **ev}
        rec["stage"] = self.tracker.stage.name
        line = json.dumps(rec)
        with (self.out / "events.jsonl").open("a") as f:
            f.write(line + "\n")
        from tqdm import tqdm

        tqdm.write(line)  # beside the progress bar, or alone with --no-progress

    def save(self, folder: Path, model: Any, training: dict[str, Any] | None = None) -> Path:
        from navkit.learned import model_store

        steps = int(model.num_timesteps) - self.state.start_env_steps
        before_steps = sum(int(c["env_steps"]) for c in self.chain)
        before_wall = sum(float(c["wall_time_s"]) for c in self.chain)
        record = {
            "run_env_steps": steps,
            "run_wall_time_s": round(self.wall_time(), 1),
            "gradient_steps": int(getattr(model, "_n_updates", 0)),
            "curriculum": self.tracker.state_dict(),
            "chain": self.chain,
            **({"init_from": self.state.init_from} if self.state.init_from else {}),
            **(training or {}),
        }
        return model_store.save_model(
            folder,
            model,
            algorithm=self.cfg.algo,
            env=to_mapping(self.cfg.env),
            command=self.command,
            config=self.cfg.to_mapping(),
            seed=self.cfg.run.seed,
            env_steps=before_steps + steps,
            wall_time_s=round(before_wall + self.wall_time(), 1),
            training=record,
        )

    def checkpoint(self, model: Any) -> None:
        """Write ``checkpoint/``: files into a fresh folder first, then moved in, state last."""
        ck = self.out / CHECKPOINT
        tmp = self.out / f"{CHECKPOINT}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        self.save(tmp, model)
        names = ["model.zip", "metadata.json"]
        if self.cfg.sac is not None and self.cfg.run.save_replay_buffer:
            model.save_replay_buffer(tmp / REPLAY_FILE)
            names.append(REPLAY_FILE)
        self.state.wall_time_s = self.wall_time()
        self.state.curriculum = self.tracker.state_dict()
        state = {**dataclasses.asdict(self.state), "num_timesteps": int(model.num_timesteps)}
        (tmp / STATE_FILE).write_text(json.dumps(state, indent=1))
        ck.mkdir(exist_ok=True)
        for name in [*names, STATE_FILE]:
            os.replace(tmp / name, ck / name)
        shutil.rmtree(tmp, ignore_errors=True)

    # the run ----------------------------------------------------------------------------
    def run(
        self,
        resume: bool,
        carry: str | None,
        source: Path | None,
        progress: bool,
    ) -> Path:
        """Train to the budget; returns the final model folder."""
        import torch
        from navkit.learned.allocator import keep_freed_memory
        from stable_baselines3.common.logger import configure

        cfg, out = self.cfg, self.out
        out.mkdir(parents=True, exist_ok=True)
        torch.set_num_threads(cfg.run.torch_threads)
        ck = out / CHECKPOINT
        resuming = resume and (ck / STATE_FILE).is_file()
        if not resuming and carry == "checkpoint":
            assert source is not None
            self._continue_from(source)
            resuming = True
        elif not resuming:
            shutil.rmtree(ck, ignore_errors=True)
            (out / "events.jsonl").unlink(missing_ok=True)
        (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_mapping(), sort_keys=False))
        loaded: dict[str, Any] = {}
        if resuming:
            self.state = RunState.read(ck / STATE_FILE)
            loaded = json.loads((ck / STATE_FILE).read_text())
            if self.state.curriculum:
                self.tracker.load_state_dict(self.state.curriculum)
            self.wall_before = self.state.wall_time_s
        start = int(loaded.get("num_timesteps", 0))
        venv = make_vec_env(cfg, self.tracker, start)
        torch.set_num_threads(cfg.run.torch_threads)  # dummy-vec thunks ran in this process
        keep_freed_memory()  # after the env workers start: only the learner needs it
        previous_handler = _terminate_workers_on_sigterm(venv)
        try:
            if resuming:
                model = model_class(cfg).load(
                    ck / "model.zip", env=venv, device="cpu", **_load_overrides(cfg)
                )
                if (ck / REPLAY_FILE).is_file():
                    model.load_replay_buffer(ck / REPLAY_FILE)
                use_self_play_rollouts(model, cfg)
                print(f"resumed from {ck} at {model.num_timesteps} env steps", flush=True)
            else:
                model = build_model(cfg, venv)
                if source is not None:
                    self.state.init_from = load_weights(model, source)
                self.state.start_env_steps = 0
            if cfg.sac is not None and cfg.sac.mirror_augment:
                model.mirror_augment = True
            use_update_threads(model, cfg)
            model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
            # the budget is the config's (a resume with a larger --steps trains on)
            self.state.target_env_steps = self.state.start_env_steps + cfg.run.total_env_steps
            remaining = self.state.target_env_steps - int(model.num_timesteps)
            if remaining > 0:
                model.learn(
                    remaining,
                    callback=_make_callback(self, progress and cfg.run.progress_bar),
                    reset_num_timesteps=not resuming,
                    log_interval=10**9,
                )
            self.checkpoint(model)
            return self.save(out / FINAL, model)
        finally:
            venv.close()
            if previous_handler is not None:
                import signal

                signal.signal(signal.SIGTERM, previous_handler)

    def _continue_from(self, source_run: Path) -> None:
        """Start this run from the previous run's checkpoint (carry: checkpoint)."""
        src = source_run / CHECKPOINT
        if not (src / STATE_FILE).is_file():
            raise ConfigError(f"carry checkpoint: {source_run} has no complete checkpoint")
        ck = self.out / CHECKPOINT
        shutil.rmtree(ck, ignore_errors=True)
        shutil.copytree(src, ck)
        prev = json.loads((src / STATE_FILE).read_text())
        steps = int(prev["num_timesteps"])
        prev_cfg = load_yaml_mapping(source_run / "config.yaml", "run config")
        prev_stages = [st["name"] for st in prev_cfg.get("run", {}).get("curriculum", [])]
        if prev_stages and prev_stages == [st.name for st in self.cfg.run.curriculum]:
            curriculum = prev["curriculum"]  # the same stages: the run goes on in its stage
        else:
            curriculum = {**self.tracker.state_dict(), "steps_at_stage_start": steps}
        state = RunState(
            start_env_steps=steps,
            target_env_steps=steps + self.cfg.run.total_env_steps,
            curriculum=curriculum,
        )
        (ck / STATE_FILE).write_text(
            json.dumps({**dataclasses.asdict(state), "num_timesteps": steps}, indent=1)
        )
        (self.out / "events.jsonl").unlink(missing_ok=True)


def _terminate_workers_on_sigterm(env: Any) -> Any:
    """On SIGTERM, stop the SubprocVecEnv workers and exit (status 143): unwinding with an
    exception can hang in ``SubprocVecEnv.close`` while the main process waits on a
    worker's pipe; the last checkpoint is what a resume uses."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(*_: Any) -> None:
        for p in getattr(env, "processes", []):
            p.terminate()
        os._exit(143)

    return signal.signal(signal.SIGTERM, handler)


def _next_multiple(n: int, start: int, every: int) -> int:
    if every <= 0:
        return 2**62
    return start + ((n - start) // every + 1) * every


def _make_callback(trainer: Trainer, progress: bool) -> Any:
    """The one training callback: episode bookkeeping, curriculum, TensorBoard scalars,
    progress bar, evaluation, checkpoints and the wall-time budget."""
    from stable_baselines3.common.callbacks import BaseCallback

    cfg, tracker, st = trainer.cfg, trainer.tracker, trainer.state
    run = cfg.run
    terms = PathRLEnv.reward_terms if cfg.algo == "pathrl" else VelocityEnv.reward_terms
    self_play = self_play_slots(cfg) > 0

    class TrainCallback(BaseCallback):
        def _on_training_start(self) -> None:
            n = self.training_env.num_envs
            self.sums = [dict.fromkeys(terms, 0.0) for _ in range(n)]
            self.lengths = [0] * n
            self.t_start, self.steps_start = time.perf_counter(), self.num_timesteps
            s0 = st.start_env_steps
            self.next_eval = _next_multiple(self.num_timesteps, s0, run.eval_every)
            self.next_ckpt = _next_multiple(self.num_timesteps, s0, run.checkpoint_every)
            self.next_log = self.num_timesteps + run.log_every
            self.apply_stage()
            self.bar: Any = None
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=st.target_env_steps,
                    initial=self.num_timesteps,
                    unit="step",
                    dynamic_ncols=True,
                    mininterval=2.0,
                )

        def apply_stage(self) -> None:
            s = tracker.stage
            self.training_env.env_method("set_stage", list(s.families), list(s.weights))

        def promoted(self) -> None:
            self.apply_stage()
            trainer.event({"promotion": tracker.history[-1]}, self.num_timesteps)

        def _on_step(self) -> bool:
            infos = self.locals["infos"]
            if self_play:  # env steps are the robots' transitions, not the slots
                made = sum(bool(info.get("transition", True)) for info in infos)
                self.model.num_timesteps += made - len(infos)
                self.num_timesteps = self.model.num_timesteps
            for i, info in enumerate(infos):
                if not info.get("transition", True):
                    continue
                s = self.sums[i]
                for k in terms:
                    s[k] += float(info.get(k, 0.0))
                self.lengths[i] += 1
                if "is_success" not in info:
                    continue
                ok = bool(info["is_success"])
                outcome = str(info["outcome"])
                lg = self.logger
                for k in terms:
                    lg.record_mean(f"reward/{k}", s[k])
                    s[k] = 0.0
                lg.record_mean(f"episode/success_{info['family']}", float(ok))
                lg.record_mean("episode/success", float(ok))
                lg.record_mean("episode/collision", float(outcome.startswith("collision")))
                lg.record_mean("episode/timeout", float(outcome == "timeout"))
                lg.record_mean("episode/length", float(self.lengths[i]))
                self.lengths[i] = 0
                if tracker.record(ok, self.num_timesteps):
                    self.promoted()
            if tracker.maybe_promote(self.num_timesteps):
                self.promoted()
            steps = self.num_timesteps
            if self.bar is not None:
                self.bar.n = min(steps, st.target_env_steps)
                self.bar.set_postfix(
                    stage=tracker.stage.name, succ=f"{tracker.success_rate:.2f}", refresh=False
                )
                self.bar.update(0)
            if steps >= self.next_log:
                self.next_log = steps + run.log_every
                el = max(time.perf_counter() - self.t_start, 1e-9)
                self.logger.record("curriculum/stage", tracker.stage_index)
                self.logger.record("curriculum/rolling_success", tracker.success_rate)
                self.logger.record("time/env_steps_per_s", (steps - self.steps_start) / el)
                self.logger.record("time/wall_time_s", trainer.wall_time())
                self.logger.dump(steps)
            if steps >= self.next_eval:
                self.next_eval += run.eval_every
                self.evaluate()
            if steps >= self.next_ckpt:
                self.next_ckpt += run.checkpoint_every
                trainer.checkpoint(self.model)
            if run.max_wall_time and trainer.wall_time() >= run.max_wall_time:
                trainer.event({"stop": "max_wall_time"}, steps)
                return False
            return True

        def evaluate(self) -> None:
            t0 = time.perf_counter()
            res = evaluate(self.model, cfg, run.eval_families, run.eval_episodes)
            for fam, r in res.items():
                for k, v in r.items():
                    self.logger.record(f"eval/{fam}_{k}", v)
            score = float(np.mean([r["success"] for r in res.values()]))
            self.logger.record("eval/success_mean", score)
            trainer.event(
                {"eval": res, "eval_wall_s": round(time.perf_counter() - t0, 1)},
                self.num_timesteps,
            )
            if score >= st.best_eval:
                st.best_eval = score
                trainer.save(trainer.out / "best", self.model, {"eval": res})

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return TrainCallback()


# -- the command -------------------------------------------------------------------------------


def resolved_plan(
    algo: str,
    config: str | Path | None,
    seed: int | None,
    steps: int | None,
    init_from: str | Path | None,
) -> list[Any]:
    """The runs :func:`train` makes (:func:`load_plan`), with ``seed`` and ``steps``
    overriding ``run.seed`` and ``run.total_env_steps`` of every run; ``steps`` on a chain
    without ``init_from`` is a :class:`ConfigError` (each run of a chain has its own budget)."""
    links = load_plan(config, algo)
    if seed is None and steps is None:
        return links
    if steps is not None and len(links) > 1 and init_from is None:
        raise ConfigError(
            f"--steps: config {config!r} is a chain of {len(links)} runs, each with its "
            "own budget; --steps sets the budget of a single run"
        )
    return [
        dataclasses.replace(
            lk,
            config=dataclasses.replace(
                lk.config,
                run=dataclasses.replace(
                    lk.config.run,
                    seed=lk.config.run.seed if seed is None else seed,
                    total_env_steps=lk.config.run.total_env_steps if steps is None else steps,
                ),
            ),
        )
        for lk in links
    ]


def train(
    algo: str,
    config: str | Path | None = None,
    out_dir: str | Path | None = None,
    *,
    seed: int | None = None,
    steps: int | None = None,
    init_from: str | Path | None = None,
    resume: bool = True,
    progress: bool = True,
    command: str = "",
) -> Path:
    """``navkit train ALGO``: every run of the config's chain (skipped with ``init_from``),
    then its own; returns the final model folder (``<out>/final``). ``seed`` and ``steps``
    override ``run.seed`` and ``run.total_env_steps`` of every run of the chain (``steps``:
    only for a config without a chain)."""
    links = resolved_plan(algo, config, seed, steps, init_from)
    out = Path(out_dir or f"runs/{algo}")
    source: Path | None = None
    carry: str | None = None
    if init_from is not None:
        links = [dataclasses.replace(links[-1], carry="weights")]
        source = init_source(init_from, links[-1].config)
        carry = "weights"
    if not command:
        command = f"navkit train {algo}" + (f" --config {config}" if config else "")
    chain: list[dict[str, Any]] = []
    final = out / FINAL
    for k, lk in enumerate(links):
        run_out = out / lk.name if lk.name else out
        if k > 0 or init_from is None:
            carry = lk.carry
        if k > 0:
            prev = out / links[k - 1].name if links[k - 1].name else out
            source = prev if carry == "checkpoint" else init_source(prev / FINAL, lk.config)
        done = run_out / FINAL / "metadata.json"
        if resume and lk.name and done.is_file():
            final = run_out / FINAL
        else:
            trainer = Trainer(lk.config, run_out, command, chain)
            final = trainer.run(resume, carry, source, progress)
        done_run = json.loads((final / "metadata.json").read_text())["training"]
        record = {
            "run": lk.name or "final",
            "carry": carry,
            "env_steps": done_run["run_env_steps"],
            "wall_time_s": done_run["run_wall_time_s"],
        }
        chain = [*chain, record]
    return final


__all__ = [
    "ALGOS",
    "Link",
    "NetworkConfig",
    "PPOConfig",
    "RunConfig",
    "SACConfig",
    "TrainConfig",
    "build_config",
    "evaluate",
    "load_plan",
    "train",
]
