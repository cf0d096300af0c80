"""Interleaved A/B of PathRL's SAC gradient step: this checkout against an older revision.

Usage::

    .venv/bin/python benchmarks/bench_sac_ab.py --against 9c6ee15 [--blocks 30]

``git show REV:learned/sac.py`` is loaded as a module beside the current
:class:`navkit.learned.sac.SharedEncoderSAC`; both train the shipped network (8-16-32 extractor,
batch 64, mirror augmentation, 1 thread) on identically filled replay buffers of random
PathRL-layout observations, alternating blocks of 10 gradient steps so that the shared
machine's slow and fast phases hit both. Prints median and p95 per step. Why a separate
script: on this machine the absolute speed drifts by more than most code changes between
benchmark runs, so only an interleaved comparison in one process measures a change.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_pathrl


def _old_class(rev: str) -> Any:
    src = subprocess.run(
        ["git", "show", f"{rev}:learned/sac.py"], check=True, capture_output=True, text=True
    ).stdout
    path = Path(tempfile.mkdtemp()) / "sac_old.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("sac_old", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.SharedEncoderSAC


def _model(cls: Any) -> Any:
    from navkit.learned.networks import policy_kwargs
    from stable_baselines3.common.logger import configure

    env = bench_pathrl._RandomEnv()
    env.observation_space.seed(0)
    m = cls(
        "MultiInputPolicy",
        env,
        buffer_size=5000,
        batch_size=64,
        learning_starts=0,
        policy_kwargs=policy_kwargs(share_features_extractor=True, channels=(8, 16, 32)),
        device="cpu",
        verbose=0,
        seed=0,
    )
    m.mirror_augment = True
    bench_pathrl.fill_replay(m, env, seed=0)
    m.set_logger(configure(None, []))
    return m


def main() -> None:
    from navkit.learned.sac import SharedEncoderSAC

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--against", required=True, help="git revision of the old learned/sac.py")
    ap.add_argument("--blocks", type=int, default=30)
    args = ap.parse_args()
    torch.set_num_threads(1)
    models = {
        args.against: _model(_old_class(args.against)),
        "this checkout": _model(SharedEncoderSAC),
    }
    times: dict[str, list[float]] = {k: [] for k in models}
    for _ in range(args.blocks):
        for name, m in models.items():
            for _ in range(10):
                t0 = time.perf_counter()
                m.train(gradient_steps=1, batch_size=64)
                times[name].append(time.perf_counter() - t0)
    for name, ts in times.items():
        a = np.asarray(ts[20:]) * 1e3
        print(f"{name:>14}: median {np.median(a):.2f} ms  p95 {np.percentile(a, 95):.2f} ms")


if __name__ == "__main__":
    main()
