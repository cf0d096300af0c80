"""Throughput of the velocity baselines (navkit/Velocity-v0, PPO, SAC, PSD).

Prints median and p95 over repetitions of:

* env steps/s of one ``VelocityEnv`` (static16; PSD layout on dyn4x4), in-process, with a
  fixed cruising action (scene generation at resets included);
* PPO training env steps/s including its updates (SubprocVecEnv, the shipped config's
  n_envs / n_steps / batch / epochs, shortened rollouts), and the update cost per sample;
* SAC gradient steps/s (SharedEncoderSAC, the shipped config's batch, the lean extractor);
* planner decision latency (``ppo`` planner, batch-1 policy forward + frame history).

Usage: ``.venv/bin/python benchmarks/bench_velocity.py [--reps 5] [--quick]``. The machine
is shared and noisy: read medians and p95 together.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time
from collections.abc import Callable

import numpy as np
import torch


def _stats(xs: list[float]) -> str:
    a = np.asarray(xs)
    return f"median {np.median(a):9.1f}  p95 {np.percentile(a, 95):9.1f}  (n={len(a)})"


def bench_env(reps: int, steps: int, ped: bool) -> list[float]:
    from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig

    fam = ("dyn4x4",) if ped else ("static16",)
    env = VelocityEnv(VelocityEnvConfig(families=fam, pedestrian_map=ped))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rates = []
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(steps):
            _, _, te, tr, _ = env.step(np.array([0.6, rng.uniform(-0.4, 0.4)]))
            if te or tr:
                env.reset()
        rates.append(steps / (time.perf_counter() - t))
    return rates


def bench_ppo(
    reps: int, algo: str, rollouts: int, n_envs: int = 0, update_threads: int = -1
) -> tuple[list[float], list[float]]:
    """(env steps/s incl. updates, update microseconds per sample-epoch); ``n_envs`` > 0
    overrides the shipped config's number of subprocess envs, ``update_threads`` >= 0 its
    update threads."""
    from navkit.learned.curriculum import CurriculumTracker
    from navkit.learned.velocity_train import (
        _make_callback,
        build_model,
        load_config,
        make_vec_env,
        use_update_threads,
    )

    cfg = load_config(None, algo)
    cfg = dataclasses.replace(cfg, eval_every=0, checkpoint_every=0, max_wall_s=0.0)
    if n_envs > 0:
        cfg = dataclasses.replace(cfg, n_envs=n_envs)
    if update_threads >= 0:
        cfg = dataclasses.replace(cfg, update_threads=update_threads)
    torch.set_num_threads(cfg.torch_threads)
    env = make_vec_env(cfg, 0)
    model = build_model(cfg, env, 0, None)
    use_update_threads(model, cfg)
    upd: list[float] = []
    orig_train: Callable[[], None] = model.train

    def timed_train() -> None:
        t = time.perf_counter()
        orig_train()
        upd.append(time.perf_counter() - t)

    model.train = timed_train  # type: ignore[method-assign]
    per_rollout = cfg.ppo.n_steps * cfg.n_envs
    rates = []
    upd_per_sample = []
    with tempfile.TemporaryDirectory() as d:
        from pathlib import Path

        for r in range(reps + 1):
            tracker = CurriculumTracker(cfg.curriculum)
            cb = _make_callback(cfg, Path(d), tracker, time.time(), 10**9, False)
            upd.clear()
            t = time.perf_counter()
            model.learn(per_rollout * rollouts, callback=cb, reset_num_timesteps=False)
            dt = time.perf_counter() - t
            if r == 0:
                continue  # warm-up (worker start, JIT)
            rates.append(per_rollout * rollouts / dt)
            upd_per_sample.append(1e6 * sum(upd) / (per_rollout * rollouts * cfg.ppo.n_epochs))
    env.close()
    return rates, upd_per_sample


def bench_sac(reps: int, n_grad: int, config: str | None = None) -> list[float]:
    from navkit.learned.velocity_env import VelocityEnv
    from navkit.learned.velocity_train import build_model, load_config
    from stable_baselines3.common.vec_env import DummyVecEnv

    cfg = load_config(config, "sac")
    cfg = dataclasses.replace(
        cfg, n_envs=1, sac=dataclasses.replace(cfg.sac, buffer_size=3000, learning_starts=0)
    )
    torch.set_num_threads(cfg.torch_threads)
    env = DummyVecEnv([lambda: VelocityEnv(cfg.env)])
    model = build_model(cfg, env, 0, None)
    model.learn(1200)  # fills the buffer (and trains once per step)
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        model.train(gradient_steps=n_grad, batch_size=cfg.sac.batch_size)
        out.append(n_grad / (time.perf_counter() - t))
    return out


def bench_planner(reps: int) -> list[float]:
    from navkit.learned.networks import policy_kwargs
    from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig
    from navkit.learned.velocity_planners import PPOPlanner, save_checkpoint_folder
    from stable_baselines3 import PPO

    from navkit.planning import PlannerContext
    from navkit.scenarios import make_scenario
    from navkit.sim import Simulation

    cfg = VelocityEnvConfig()
    with tempfile.TemporaryDirectory() as d:
        m = PPO("MultiInputPolicy", VelocityEnv(cfg), policy_kwargs=policy_kwargs(), device="cpu")
        save_checkpoint_folder(m, "ppo", cfg, d)
        planner = PPOPlanner(checkpoint=d)
    sc = make_scenario("static16", 0)
    sim = Simulation(sc)
    planner.reset(PlannerContext(sc, sc.robot))
    lat = []
    for _ in range(reps):
        obs = sim.observe(0, costmap=True)
        res = planner.plan(obs)
        lat.append(1e3 * res.latency)
    return lat


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--quick", action="store_true", help="fewer steps per repetition")
    p.add_argument("--ppo-envs", default="", help="also time PPO with these n_envs, e.g. 8")
    p.add_argument(
        "--update-threads",
        type=int,
        default=0,
        help="also time PPO with this many update threads",
    )
    p.add_argument(
        "--sac-configs",
        default=",nstep",
        help="SAC configs to time, comma-separated ('' = velocity_sac.yaml); default: the "
        "default and the n-step config",
    )
    p.add_argument("--only-ppo", action="store_true", help="skip the env, SAC and planner parts")
    a = p.parse_args()
    from navkit.learned.allocator import keep_freed_memory

    keep_freed_memory()  # as the training processes do (navkit.learned.allocator)
    steps = 500 if a.quick else 2000
    if not a.only_ppo:
        print(f"env steps/s, static16 (1 process):      {_stats(bench_env(a.reps, steps, False))}")
        print(f"env steps/s, dyn4x4 PSD map (1 proc.):  {_stats(bench_env(a.reps, steps, True))}")
    rates, ups = bench_ppo(a.reps, "ppo", 1 if a.quick else 2)
    print(f"PPO env steps/s incl. updates:          {_stats(rates)}")
    print(f"PPO update us per sample per epoch:     {_stats(ups)}")
    for n in [int(x) for x in a.ppo_envs.split(",") if x]:
        rates, ups = bench_ppo(a.reps, "ppo", 1 if a.quick else 2, n_envs=n)
        print(f"PPO env steps/s incl. updates, {n} envs:  {_stats(rates)}")
        if a.update_threads:
            rates, ups = bench_ppo(
                a.reps, "ppo", 1 if a.quick else 2, n_envs=n, update_threads=a.update_threads
            )
            print(
                f"PPO env steps/s incl. updates, {n} envs, {a.update_threads} update threads: "
                f"{_stats(rates)}  update us/sample/epoch {_stats(ups)}"
            )
    if a.only_ppo:
        return
    from navkit.learned.velocity_train import load_config

    for name in a.sac_configs.split(","):
        conf = name or None
        sac = bench_sac(a.reps, 20 if a.quick else 50, conf)
        s = load_config(conf, "sac").sac
        print(
            f"SAC gradient steps/s ({name or 'default'} config, batch {s.batch_size}, "
            f"{s.n_steps}-step returns): {_stats(sac)}"
        )
    lat = bench_planner(200)
    print(f"load average during the run: {os.getloadavg()}")
    print(
        f"ppo planner decision latency [ms]:      median {np.median(lat):.3f}  "
        f"p95 {np.percentile(lat, 95):.3f}"
    )


if __name__ == "__main__":
    main()
