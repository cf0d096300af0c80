"""Benchmark PathRL training throughput: SAC gradient steps/s, policy latency, env steps/s.

Usage::

    .venv/bin/python benchmarks/bench_pathrl.py [--threads 2] [--batch 256] [--steps 200]
        [--variants fp32,shared,bf16,channels_last] [--env] [--malloc keep|default|ab]

Gradient steps are timed by calling ``SAC.train(gradient_steps=1, batch_size)`` repeatedly on
a replay buffer pre-filled with random observations of the PathRL layout; the script prints
the median and p95 of per-step wall time and steps/s = 1 / median. ``--env`` also times the
real environment (one option per step) and policy inference (one decision, batch 1).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from typing import Any

import gymnasium as gym
import numpy as np
import torch


def shipped_env_config() -> Any:
    """The environment config the shipped default checkpoint was trained with (its sidecar)."""
    from navkit.learned.pathrl_env import PathRLEnvConfig
    from navkit.learned.pathrl_planner import DEFAULT_CHECKPOINT, metadata_path

    from navkit.config import from_mapping

    env = json.loads(metadata_path(DEFAULT_CHECKPOINT).read_text())["env"]
    return from_mapping(PathRLEnvConfig, env, "shipped env")


class _RandomEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """The shipped checkpoint's spaces (navkit/PathRL-v0 with the shipped env config: a goal
    vector of 12 with the steering observation), random observations (times the learner)."""

    def __init__(self) -> None:
        from navkit.learned.pathrl_env import observation_space

        cfg = shipped_env_config()
        self.observation_space = observation_space(None, cfg)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        return self.observation_space.sample()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        return self._obs(), {}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        return self._obs(), 0.0, False, False, {}


def _stats(ts: list[float]) -> tuple[float, float]:
    a = np.asarray(ts)
    return float(np.median(a)), float(np.percentile(a, 95))


def fill_replay(model: Any, env: _RandomEnv, n: int = 2000, seed: int | None = None) -> None:
    """Add ``n`` random PathRL-layout transitions to ``model``'s replay buffer."""
    obs = env.reset(seed=seed)[0]
    buf: Any = model.replay_buffer
    for _ in range(n):
        nxt = env._obs()
        buf.add(
            {k: v[None] for k, v in obs.items()},
            {k: v[None] for k, v in nxt.items()},
            np.zeros((1, 3), np.float32),
            np.zeros(1),
            np.zeros(1),
            [{}],
        )
        obs = nxt


def bench_grad(variant: str, batch: int, steps: int, malloc: str = "keep") -> None:
    """Time ``steps`` gradient steps of ``variant``. ``malloc``: ``keep`` (glibc thresholds as
    training sets them, navkit.learned.allocator), ``default`` (glibc's initial 128 KiB), or
    ``ab`` (alternate blocks of 25 steps between the two in this process, both reported)."""
    from navkit.learned import allocator
    from navkit.learned.networks import count_parameters, policy_kwargs
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import SAC

    env = _RandomEnv()
    cls = SharedEncoderSAC if variant.startswith("shared_encoder") else SAC
    channels = (
        (4, 8, 16) if "tiny" in variant else (8, 16, 32) if "small" in variant else (16, 32, 32)
    )
    pk = policy_kwargs(share_features_extractor=variant.startswith("shared"), channels=channels)
    if variant == "sb3_default_norm":
        pk["normalize_images"] = True
    model = cls(
        "MultiInputPolicy",
        env,
        buffer_size=5000,
        batch_size=batch,
        learning_starts=0,
        policy_kwargs=pk,
        device="cpu",
        verbose=0,
    )
    if "mirror" in variant:
        model.mirror_augment = True  # type: ignore[attr-defined]
    if variant.endswith("channels_last"):
        model.policy.to(memory_format=torch.channels_last)  # type: ignore[call-overload]
    fill_replay(model, env)
    from stable_baselines3.common.logger import configure

    model.set_logger(configure(None, []))
    ctx = (
        torch.autocast("cpu", dtype=torch.bfloat16)
        if variant.endswith("bf16")
        else contextlib.nullcontext()
    )
    thresholds = {  # glibc (mmap, trim) thresholds [bytes] of each mode
        "keep": (allocator.MMAP_THRESHOLD_BYTES, allocator.TRIM_THRESHOLD_BYTES),
        "default": (allocator.GLIBC_DEFAULT_BYTES, allocator.GLIBC_DEFAULT_BYTES),
    }
    modes = ["keep", "default"] if malloc == "ab" else [malloc]
    times: dict[str, list[float]] = {m: [] for m in modes}
    block = 25 if malloc == "ab" else steps + 10
    with ctx:
        i = 0
        while sum(len(t) for t in times.values()) < steps * len(modes):
            mode = modes[(i // block) % len(modes)]
            if i % block == 0:
                allocator.set_malloc_thresholds(*thresholds[mode])
            t0 = time.perf_counter()
            model.train(gradient_steps=1, batch_size=batch)
            if i % block >= 3 and i >= 10 and len(times[mode]) < steps:
                times[mode].append(time.perf_counter() - t0)
            i += 1
    for mode, ts in times.items():
        med, p95 = _stats(ts)
        print(
            f"{variant:14s} malloc={mode} params actor={count_parameters(model.actor)} "
            f"critic={count_parameters(model.critic)} total={count_parameters(model.policy)} | "
            f"grad step median {med * 1e3:.1f} ms p95 {p95 * 1e3:.1f} ms -> {1 / med:.1f} steps/s"
        )


def bench_env(n: int) -> None:
    import dataclasses

    from navkit.learned.networks import policy_kwargs
    from navkit.learned.pathrl_env import PathRLEnv
    from stable_baselines3 import SAC

    # the shipped action map, frames and extension, on static16 as in earlier measurements
    cfg = dataclasses.replace(shipped_env_config(), families=("static16",), weights=())
    env = PathRLEnv(cfg)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    ts, ctl = [], 0
    for _ in range(n):
        t0 = time.perf_counter()
        obs, _, term, trunc, info = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        ts.append(time.perf_counter() - t0)
        ctl += info["control_steps"]
        if term or trunc:
            obs, _ = env.reset()
    med, p95 = _stats(ts)
    print(
        f"env step (one option, {ctl / n:.1f} control steps avg): median {med * 1e3:.2f} ms "
        f"p95 {p95 * 1e3:.2f} ms -> {1 / np.mean(ts):.0f} options/s"
    )
    model = SAC(
        "MultiInputPolicy", env, buffer_size=10, policy_kwargs=policy_kwargs(), device="cpu"
    )
    ts = []
    for _ in range(300):
        t0 = time.perf_counter()
        model.predict(obs, deterministic=True)
        ts.append(time.perf_counter() - t0)
    med, p95 = _stats(ts[20:])
    print(f"policy inference (predict, batch 1): median {med * 1e3:.3f} ms p95 {p95 * 1e3:.3f} ms")
    from navkit.learned.pathrl_planner import PathRLPlanner

    planner = PathRLPlanner()  # the shipped checkpoint, as deployed: actor forward only
    ts = []
    for _ in range(300):
        t0 = time.perf_counter()
        planner.act(obs)
        ts.append(time.perf_counter() - t0)
    med, p95 = _stats(ts[20:])
    print(f"planner decision (PathRLPlanner.act): median {med * 1e3:.3f} ms p95 {p95 * 1e3:.3f} ms")


def bench_shield(episodes: int) -> None:
    """Planning-call latency of ``pathrl`` with and without the path shield, on the same
    static24 scenes (validation seeds 7000..): the shield's check runs every call, its
    candidate scoring only when the policy's path is not clear."""
    from navkit.learned.pathrl_planner import PathRLPlanner

    from navkit.registry import follower_for
    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    for shielded in (False, True):
        planner = PathRLPlanner(shield=shielded)
        lat: list[float] = []
        events = 0
        for seed in range(7000, 7000 + episodes):
            sc = make_scenario("static24", seed)
            ep = run_episode(sc, planner, follower_for(planner), seed=seed)[0]
            lat += ep.plan_latencies
            events += len(planner.shield_events)
        med, p95 = _stats(lat)
        print(
            f"pathrl planning call, shield={shielded}: median {med * 1e3:.3f} ms "
            f"p95 {p95 * 1e3:.3f} ms max {max(lat) * 1e3:.2f} ms over {len(lat)} calls "
            f"({events} replaced by the shield)"
        )


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument(
        "--variants",
        default=(
            "sb3_default_norm,sb3,sb3_shared,shared_encoder,shared_encoder_bf16,"
            "shared_encoder_channels_last,shared_encoder_small,shared_encoder_small_mirror,"
            "shared_encoder_tiny"
        ),
    )
    p.add_argument("--env", action="store_true")
    p.add_argument("--env-steps", type=int, default=500)
    p.add_argument("--shield-episodes", type=int, default=30)
    p.add_argument(
        "--malloc",
        choices=("keep", "default", "ab"),
        default="keep",
        help="glibc allocation thresholds: as training sets them (keep), glibc's (default), "
        "or alternating blocks of both in one process (ab)",
    )
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    print(f"torch threads={torch.get_num_threads()} batch={a.batch}")
    for v in a.variants.split(","):
        if v:
            bench_grad(v, a.batch, a.steps, a.malloc)
    if a.env:
        torch.set_num_threads(1)
        bench_env(a.env_steps)
        bench_shield(a.shield_episodes)


if __name__ == "__main__":
    main()
