"""PathRL replay memory (``make bench``): bytes per transition of a filled buffer, and the
cost of ``add`` and ``sample``, median and p95, FrameReplayBuffer against SB3's
DictReplayBuffer of full stacks (issue target: <= 10 KB per transition, 3 x 84 x 84 frames).

The fill is real: PathRL-v0 transitions (random actions, the ``default`` env config) on a
static16 / agents8 mix; random actions end episodes early, so the frames per transition
here are an upper bound for a trained policy's longer episodes. The 60,000-transition size
of the shipped configs is reported from the allocated arrays (``nbytes``, nothing filled).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from navkit.learned.pathrl_env import PathRLEnv
from navkit.learned.replay import FrameReplayBuffer
from navkit.learned.trainer import load_plan
from stable_baselines3.common.buffers import DictReplayBuffer


def _stats(samples: list[float], unit: float = 1e6, name: str = "us") -> str:
    a = np.array(samples) * unit
    return (
        f"median {np.median(a):8.1f} {name}  p95 {np.percentile(a, 95):8.1f} {name}  (n={len(a)})"
    )


def _plain_nbytes(buf: DictReplayBuffer) -> int:
    arrays = [*buf.observations.values(), *buf.next_observations.values()]
    arrays += [buf.actions, buf.rewards, buf.dones, buf.timeouts]
    return int(sum(a.nbytes for a in arrays))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--size", type=int, default=2000, help="transitions in the filled buffer")
    args = ap.parse_args()
    cfg = load_plan("default", "pathrl")[-1].config
    env = PathRLEnv(cfg.env)
    env.set_stage(("static16", "agents8"), (0.5, 0.5))
    plain = DictReplayBuffer(args.size, env.observation_space, env.action_space, device="cpu")
    shared = FrameReplayBuffer(args.size, env.observation_space, env.action_space, device="cpu")
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    add_plain: list[float] = []
    add_shared: list[float] = []
    episodes = 0
    for _ in range(args.size):
        act = rng.uniform(-1, 1, 3).astype(np.float32)
        nxt, rew, term, trunc, _info = env.step(act)
        o = {k: v[None] for k, v in obs.items()}
        n = {k: v[None] for k, v in nxt.items()}
        infos = [{"TimeLimit.truncated": trunc and not term}]
        for buf, times in ((plain, add_plain), (shared, add_shared)):
            t0 = time.perf_counter()
            buf.add(o, n, act[None], np.array([rew]), np.array([term or trunc]), infos)
            times.append(time.perf_counter() - t0)
        obs = nxt
        if term or trunc:
            episodes += 1
            obs, _ = env.reset()
    assert plain.full and shared.full
    sample_plain: list[float] = []
    sample_shared: list[float] = []
    for s in range(50):
        for buf, times in ((plain, sample_plain), (shared, sample_shared)):
            np.random.seed(s)  # noqa: NPY002 - SB3's RNG
            t0 = time.perf_counter()
            buf.sample(256)
            times.append(time.perf_counter() - t0)
    pb, sb = _plain_nbytes(plain), shared.nbytes()
    print(f"filled buffer of {args.size} PathRL transitions ({episodes} episodes, random actions)")
    print(f"  DictReplayBuffer   {pb / args.size / 1024:6.1f} KB per transition")
    print(
        f"  FrameReplayBuffer  {sb / args.size / 1024:6.1f} KB per transition "
        f"(target <= 10 KB; {shared.frames_written / args.size:.2f} frames written per "
        f"transition, {shared.frame_capacity / args.size:.2f} kept)"
    )
    big = FrameReplayBuffer(60_000, env.observation_space, env.action_space, device="cpu")
    big_plain = DictReplayBuffer(60_000, env.observation_space, env.action_space, device="cpu")
    print(
        f"  60,000 transitions: {big.nbytes() / 1e9:.2f} GB shared frames, "
        f"{_plain_nbytes(big_plain) / 1e9:.2f} GB full stacks"
    )
    print(f"  add     plain  {_stats(add_plain)}")
    print(f"  add     shared {_stats(add_shared)}")
    print(f"  sample  plain  {_stats(sample_plain)}  (batch 256)")
    print(f"  sample  shared {_stats(sample_shared)}  (batch 256)")


if __name__ == "__main__":
    main()
