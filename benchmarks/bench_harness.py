"""Evaluation-harness throughput and scaling (``python benchmarks/bench_harness.py``).

1. Episodes per second per worker for each planner: episodes run in this process
   (``workers=0``), median and p95 of the episode wall time, rate = 1 / mean.
2. Scaling of ``navkit compare``'s wall time from 1 to 2 worker processes on the same
   manifest: each configuration run ``--reps`` times into a fresh store (pool start-up and
   per-worker imports/JIT included, as a user sees it); median and p95 of the wall time and
   speed-up = median(1 worker) / median(2 workers).
3. The same scaling with a CPU-bound fake episode of fixed length (``--fake-ms``), which
   isolates the harness's own overhead (IPC, store commits, progress) from the simulator.
4. The machine's own ceiling, without navkit: fixed workloads (a pure-Python loop, a NumPy
   loop on cache-sized arrays, and one streaming 32 MB arrays) timed in one process alone
   and in two processes at once; ceiling = 2 x t(alone) / t(two at once). Where the two
   vCPUs share a physical core, caches or memory bandwidth this is below 2 for the affected
   kind of work, and no process layout of the harness can beat it.

The machine is shared; read the numbers as noisy.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from navkit.evaluation.harness import (
    CoreRunner,
    EpisodeRunner,
    PlannerRun,
    default_workers,
    execute,
    run_harness,
)
from navkit.evaluation.manifest import Manifest, build_manifest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.store import EpisodeStore, RunKey
from navkit.evaluation.testing import FakeRunner


def _runs(planners: list[str], follower: str) -> list[PlannerRun]:
    from navkit.registry import make_follower, make_planner

    out = []
    for spec in planners:
        p = make_planner(spec)
        f = "none" if p.kind == "command" else follower
        out.append(PlannerRun(spec, f, collect_provenance(p, make_follower(follower))))
    return out


def per_planner_rate(manifest: Manifest, runs: list[PlannerRun], runner: EpisodeRunner) -> None:
    print("episodes per second per worker (in-process, one worker):")
    for r in runs:
        # warm-up: imports, JIT
        e0 = manifest.entries[0]
        execute(runner, RunKey(r.planner, r.follower, e0.scenario, e0.seed, e0.episode))
        walls, failed = [], 0
        for e in manifest:
            res = execute(runner, RunKey(r.planner, r.follower, e.scenario, e.seed, e.episode))
            walls.append(res.wall_s)
            failed += res.error is not None
        w = np.array(walls)
        print(
            f"  {r.planner:<24} {1.0 / w.mean():7.2f} ep/s   episode wall median "
            f"{np.median(w) * 1e3:8.1f} ms  p95 {np.percentile(w, 95) * 1e3:8.1f} ms  "
            f"(n={len(w)}, errors={failed})"
        )


def scaling(
    label: str,
    manifest: Manifest,
    runs: list[PlannerRun],
    runner: EpisodeRunner,
    reps: int,
    workers: tuple[int, ...],
) -> None:
    n_eps = len(manifest) * len(runs)
    res: dict[int, list[float]] = {w: [] for w in workers}
    for _ in range(reps):
        for w in workers:  # interleaved, so slow phases of the shared machine hit both
            with tempfile.TemporaryDirectory() as d, EpisodeStore(Path(d) / "s.sqlite") as st:
                t0 = time.perf_counter()
                s = run_harness(manifest, runs, st, runner, workers=w, progress=False)
                res[w].append(time.perf_counter() - t0)
                assert s.ran == n_eps
    print(f"scaling, {label}: {n_eps} episodes, {reps} repetitions")
    for w in workers:
        a = np.array(res[w])
        print(
            f"  {w} worker(s): wall median {np.median(a):7.2f} s  p95 "
            f"{np.percentile(a, 95):7.2f} s  -> {n_eps / np.median(a):7.1f} ep/s"
        )
    if 1 in res and 2 in res:
        print(
            f"  speed-up 1 -> 2 workers (median/median): "
            f"{np.median(res[1]) / np.median(res[2]):.2f}x"
        )


def _busy_python(n: int) -> float:
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i * i % 7
    return time.perf_counter() - t0


def _busy_numpy(n: int) -> float:
    rng = np.random.default_rng(0)
    a = rng.random((64, 64))
    t0 = time.perf_counter()
    for _ in range(n):
        a = np.tanh(a @ a.T * 0.01 + a)
    return time.perf_counter() - t0


def _busy_memory(n: int) -> float:
    """Streams 32 MB arrays (far beyond the 2 MB of L2 per core): bandwidth-bound."""
    a = np.ones(4_000_000)
    b = np.empty_like(a)
    t0 = time.perf_counter()
    for _ in range(n):
        np.multiply(a, 1.0000001, out=b)
        np.add(b, 1e-9, out=a)
    return time.perf_counter() - t0


def machine_ceiling(reps: int) -> None:
    """Item 4 of the module docstring: 1 vs 2 concurrent processes on a fixed workload."""
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    print("machine ceiling (no navkit): fixed workload, 1 process alone vs 2 at once")
    workloads = (
        ("python loop", _busy_python, 6_000_000),
        ("numpy small", _busy_numpy, 20_000),
        ("numpy 32 MB", _busy_memory, 150),
    )
    for name, fn, n in workloads:
        alone, pair = [], []
        with ctx.Pool(2) as pool:
            for _ in range(reps):
                alone.append(pool.apply(fn, (n,)))
                pair.append(float(np.mean(pool.map(fn, [n, n]))))
        t1, t2 = float(np.median(alone)), float(np.median(pair))
        print(
            f"  {name:<12} alone median {t1:6.2f} s, two at once {t2:6.2f} s each -> "
            f"ceiling {2 * t1 / t2:.2f}x"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--planners", default="straight")
    ap.add_argument("--follower", default="pure_pursuit")
    ap.add_argument("--scenarios", default="static16,agents8")
    ap.add_argument("--episodes", type=int, default=30, help="per scenario")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--fake-ms", type=float, default=50.0)
    ap.add_argument("--only-ceiling", action="store_true", help="item 4 only")
    args = ap.parse_args()
    print(f"cores available: {default_workers()}")
    if args.only_ceiling:
        machine_ceiling(args.reps)
        return
    manifest = build_manifest(args.scenarios.split(","), args.episodes, seed=0)
    runs = _runs(args.planners.split(","), args.follower)
    per_planner_rate(manifest, runs, CoreRunner())
    scaling(
        "simulator (" + args.planners + " on " + args.scenarios + ")",
        manifest,
        runs,
        CoreRunner(),
        args.reps,
        (1, 2),
    )
    fake = FakeRunner(busy_s=args.fake_ms / 1e3)
    fm = build_manifest(["a"], 60, seed=0)
    scaling(f"fake CPU-bound {args.fake_ms:.0f} ms episodes", fm, runs[:1], fake, args.reps, (1, 2))
    machine_ceiling(args.reps)


if __name__ == "__main__":
    main()
