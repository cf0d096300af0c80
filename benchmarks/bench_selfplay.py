"""Self-play (``make bench``): the multi-robot environment's cost per robot-step, and the
learner's throughput in robot-transitions per second with 8 robots against 1 robot.

1. ``MultiRobotEnv`` on agents8 with random actions, both action kinds: wall time of one
   ``step`` divided by the robot decisions that ended in it (path: an option each; velocity:
   one control step each), median and p95 over steps.
2. Throughput, same learner (``pathrl/default``'s SAC, shared encoder, batch 256, one
   gradient step per vectorised step, updates running): agents8 with ``run.peers:
   straight`` (robot 0 learns, 7 peers on straight lines: 1 transition per step) against
   ``self_play`` (every robot's decisions are transitions; one batched policy forward per
   step over the deciding robots); and the velocity action (``sac/default``'s learner with
   one-step returns): one robot alone on static16 against agents8 self-play, where every
   robot decides at every step. Reported: robot-transitions per second over windows of 50
   transitions, median and p95 of the window rates, transitions per vectorised step, and
   the ratio of the medians (issue target >= 4x); once with the learner updating, once
   with the policy acting only (the collection side: the environments and the batched
   forward).
3. PPO and PSD self-play collection (``ppo/default``'s and ``psd/default``'s networks, one
   agents8 scene of 8 slots, ``ppo.n_steps`` 64): per vectorised step of PPO's collector,
   the ``SelfPlayVecEnv`` step alone and the whole collector step (the batched policy
   forward over all 8 slots, the env step, the masked buffer's add), each divided by the
   robot transitions the step made, median and p95 over steps (the policy update between
   rollouts not counted; ``run.torch_threads`` 1, as the trainer collects); against one robot
   alone on static16 (``peers: straight``, a DummyVecEnv of one env).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any, Literal

import numpy as np
from navkit.learned.curriculum import CurriculumTracker, Stage
from navkit.learned.multi_env import MultiRobotEnv
from navkit.learned.trainer import build_model, load_plan, make_vec_env, self_play_slots


def _stats(a: np.ndarray, name: str) -> str:
    return (
        f"median {np.median(a):8.2f} {name}  p95 {np.percentile(a, 95):8.2f} {name}  (n={len(a)})"
    )


def env_cost(kind: Literal["path", "velocity"], steps: int) -> np.ndarray:
    """Seconds per robot decision of each step of MultiRobotEnv (ms)."""
    env = MultiRobotEnv(kind)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    out: list[float] = []
    while len(out) < steps:
        if not env.agents:
            env.reset()
        acts = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents}
        t0 = time.perf_counter()
        _, _, term, trunc, info = env.step(acts)
        dt = time.perf_counter() - t0
        made = sum(bool(info[a]["deciding"] or term[a] or trunc[a]) for a in info)
        out.append(dt * 1e3 / max(made, 1))
    return np.array(out)


def throughput(
    peers: str, transitions: int, warmup: int, updates: bool, algo: str = "pathrl"
) -> tuple[np.ndarray, float]:
    """Robot-transitions per second, windows of 50; with ``updates`` the learner trains
    (``pathrl/default``'s one gradient step per vectorised step), else the policy only acts
    (one batched forward per step, no gradient steps). ``algo="sac"``: the velocity action
    (``sac/default``'s learner with one-step returns); ``peers="single"``: one robot alone
    (static16). Returns the window rates and the mean transitions per vectorised step."""
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = load_plan("default", algo)[-1].config
    fams = ("static16",) if peers == "single" else ("agents8",)
    run = dataclasses.replace(
        cfg.run,
        peers="straight" if peers == "single" else peers,
        n_envs=1,
        vec="dummy",
        seed=0,
        curriculum=(Stage(name="s", families=fams),),
    )
    assert cfg.sac is not None
    sac = dataclasses.replace(
        cfg.sac,
        n_steps=1,
        learning_starts=warmup if updates else 0,
        gradient_steps=cfg.sac.gradient_steps if updates else 0,
        buffer_size=20_000,
    )
    cfg = dataclasses.replace(cfg, run=run, sac=sac)
    slots = self_play_slots(cfg)
    assert (slots == 8) == (peers == "self_play")
    venv = make_vec_env(cfg, CurriculumTracker(cfg.curriculum), 0)
    model = build_model(cfg, venv)
    rates: list[float] = []

    class Count(BaseCallback):
        def _on_training_start(self) -> None:
            self.made = 0
            self.steps = 0
            self.mark: tuple[float, int] | None = None

        def _on_step(self) -> bool:
            infos: list[dict[str, Any]] = self.locals["infos"]
            self.made += sum(bool(i.get("transition", True)) for i in infos)
            if self.made < warmup:
                return True
            self.steps += 1
            now = time.perf_counter()
            if self.mark is None:
                self.mark = (now, self.made)
            elif self.made - self.mark[1] >= 50:
                rates.append((self.made - self.mark[1]) / (now - self.mark[0]))
                self.mark = (now, self.made)
            return self.made < warmup + transitions

    count = Count()
    model.learn(10**9, callback=count, log_interval=10**9)
    venv.close()
    return np.array(rates), (count.made - warmup) / max(count.steps, 1)


def ppo_step_cost(algo: str, peers: str, steps: int) -> tuple[np.ndarray, np.ndarray, float]:
    """PPO/PSD collection, ms per robot transition of each vectorised step: the env step
    alone and the whole collector step (forward, env step, buffer add); and the mean
    transitions per step. ``peers="single"``: one robot alone on static16."""
    from stable_baselines3.common.callbacks import BaseCallback

    cfg = load_plan("default", algo)[-1].config
    fams = ("static16",) if peers == "single" else ("agents8",)
    run = dataclasses.replace(
        cfg.run,
        peers="straight" if peers == "single" else "self_play",
        n_envs=1,
        vec="dummy",
        seed=0,
        curriculum=(Stage(name="s", families=fams),),
    )
    assert cfg.ppo is not None
    ppo = dataclasses.replace(cfg.ppo, n_steps=64, batch_size=64, n_epochs=1)
    cfg = dataclasses.replace(cfg, run=run, ppo=ppo)
    assert (self_play_slots(cfg) == 8) == (peers == "self_play")
    import torch

    venv = make_vec_env(cfg, CurriculumTracker(cfg.curriculum), 0)
    torch.set_num_threads(cfg.run.torch_threads)  # the trainer's collection threads (1)
    model = build_model(cfg, venv)
    env_ms: list[float] = []
    step_ms: list[float] = []
    made_steps: list[int] = []
    wait = venv.step_wait
    last_env = [0.0]

    def timed_wait() -> Any:
        t0 = time.perf_counter()
        out = wait()
        last_env[0] = time.perf_counter() - t0
        return out

    venv.step_wait = timed_wait

    class Count(BaseCallback):
        def _on_rollout_start(self) -> None:
            self.mark: float | None = None

        def _on_step(self) -> bool:
            now = time.perf_counter()
            infos: list[dict[str, Any]] = self.locals["infos"]
            made = sum(bool(i.get("transition", True)) for i in infos)
            if self.mark is not None and made:
                step_ms.append((now - self.mark) * 1e3 / made)
                env_ms.append(last_env[0] * 1e3 / made)
                made_steps.append(made)
            self.mark = now
            return len(step_ms) < steps

    model.learn(10**9, callback=Count(), log_interval=10**9)
    venv.close()
    return np.array(env_ms), np.array(step_ms), float(np.mean(made_steps))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env-steps", type=int, default=300)
    ap.add_argument("--transitions", type=int, default=400, help="measured, per setting")
    ap.add_argument("--warmup", type=int, default=300, help="transitions before measuring")
    ap.add_argument("--ppo-steps", type=int, default=300, help="PPO collector steps measured")
    ap.add_argument("--only-ppo", action="store_true", help="only the PPO/PSD rows (3.)")
    args = ap.parse_args()
    if not args.only_ppo:
        sac_rows(args)
    print("PPO/PSD self-play collection [ms per robot transition]")
    for algo in ("ppo", "psd"):
        for peers, label in (
            ("single", "1 robot  (static16)"),
            ("self_play", "8 robots (agents8) "),
        ):
            env_ms, step_ms, per_step = ppo_step_cost(algo, peers, args.ppo_steps)
            print(f"  {algo:3s} {label} env step   {_stats(env_ms, 'ms')}")
            print(
                f"  {algo:3s} {label} collector {_stats(step_ms, 'ms')}  "
                f"{per_step:.2f} transitions per step"
            )


def sac_rows(args: argparse.Namespace) -> None:
    for kind in ("path", "velocity"):
        print(
            f"MultiRobotEnv {kind:8s} agents8  {_stats(env_cost(kind, args.env_steps), 'ms')}"
            " per robot decision"
        )
    cases = [("pathrl", "straight", "1 robot  (agents8, straight peers)")]
    cases += [("pathrl", "self_play", "8 robots (agents8, self-play)     ")]
    cases += [("sac", "single", "1 robot  (static16, velocity)     ")]
    cases += [("sac", "self_play", "8 robots (agents8, self-play)     ")]
    for updates in (True, False):
        what = "learner updating" if updates else "policy acting only (no gradient steps)"
        print(f"throughput [robot-transitions/s], {what}")
        med: dict[tuple[str, str], float] = {}
        for algo, peers, label in cases:
            n = args.transitions * (4 if peers == "self_play" else 1)
            rates, per_step = throughput(peers, n, args.warmup, updates, algo)
            med[algo, peers] = float(np.median(rates))
            print(f"  {algo:6s} {label} {_stats(rates, 'tr/s')}  {per_step:.2f} per step")
        for algo, one in (("pathrl", "straight"), ("sac", "single")):
            ratio = med[algo, "self_play"] / med[algo, one]
            print(f"  {algo:6s} ratio of medians 8 robots / 1 robot {ratio:.2f}x (target >= 4x)")


if __name__ == "__main__":
    main()
