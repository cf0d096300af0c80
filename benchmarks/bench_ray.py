"""Ray executor against the local executor (``python benchmarks/bench_ray.py``).

The script starts a private ``--cpus``-CPU Ray cluster on this machine (``ray.init``, timed
on its own: a real cluster is already running when ``navkit compare`` starts) and then

1. Throughput as a user sees it: the same manifest (``--scenarios`` x ``--episodes``,
   planner ``straight`` with pure pursuit, navkit's real simulator) run ``--reps`` times per
   executor, interleaved, each time by a *fresh driver process* (like one ``navkit compare``)
   into a fresh store: the local executor with ``--cpus`` worker processes, and
   :class:`RayExecutor` connected to the running cluster. Timed: ``run_harness`` only (the
   driver's imports and, for Ray, ``ray.init(address=...)`` are reported apart). Both
   include their start-up: the local pool's fork server and workers, Ray's worker
   processes for the new job (imports, numba cache load, first episode). Reported: median
   and p95 wall time, episodes/s = episodes / median wall, and Ray's slowdown = median(ray)
   / median(local) - 1.
2. Steady state: the same manifest again in *this* process, whose Ray workers are already
   warm after the first run (what a long run approaches), against the local executor in
   this process (fresh pool each run, as it always does).
3. Per-task overhead: ``--overhead-episodes`` zero-work fake episodes on warm workers, one
   episode per task (``max_task_episodes=1``): (wall x CPUs) / tasks is what one task costs
   (submission, scheduling, streaming its result back, the driver's store commit); the
   same with the default grouping, and with the local executor, per episode.

The machine is shared with other work; read the numbers as noisy.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from navkit.evaluation.harness import (
    CoreRunner,
    EpisodeRunner,
    Executor,
    LocalExecutor,
    PlannerRun,
    run_harness,
)
from navkit.evaluation.manifest import Manifest, build_manifest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.store import EpisodeStore
from navkit.evaluation.testing import FakeRunner


def _timed(
    m: Manifest, runs: list[PlannerRun], runner: EpisodeRunner, ex: Executor, cpus: int
) -> float:
    with tempfile.TemporaryDirectory() as d, EpisodeStore(Path(d) / "s.sqlite") as st:
        t0 = time.perf_counter()
        s = run_harness(m, runs, st, runner, workers=cpus, progress=False, executor=ex)
        wall = time.perf_counter() - t0
        if s.ran != len(m) * len(runs) or s.failed:
            raise RuntimeError(f"benchmark run incomplete: {s}")
        return wall


def _stats(x: list[float]) -> str:
    a = np.asarray(x)
    return f"median {np.median(a):7.3f} s  p95 {np.percentile(a, 95):7.3f} s  (n={len(a)})"


def _sim_case(args: argparse.Namespace) -> tuple[Manifest, list[PlannerRun]]:
    m = build_manifest(args.scenarios.split(","), args.episodes, seed=0)
    return m, [PlannerRun("straight", "pure_pursuit", collect_provenance(object(), object()))]


def child(args: argparse.Namespace) -> None:
    """One fresh driver: print ``{"wall": s, "connect": s}`` as JSON."""
    m, runs = _sim_case(args)
    connect = 0.0
    ex: Executor = LocalExecutor()
    if args.child == "ray":
        import ray
        from navkit.evaluation.ray_executor import RayExecutor

        t0 = time.perf_counter()
        ray.init(address=args.address, logging_level=logging.WARNING, log_to_driver=False)
        connect = time.perf_counter() - t0
        ex = RayExecutor()
    wall = _timed(m, runs, CoreRunner(), ex, args.cpus)
    print(json.dumps({"wall": wall, "connect": connect}))


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenarios", default="empty,static4")
    ap.add_argument("--episodes", type=int, default=100, help="per scenario (100)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--cpus", type=int, default=2)
    ap.add_argument("--overhead-episodes", type=int, default=400)
    ap.add_argument("--child", choices=("local", "ray"), help=argparse.SUPPRESS)
    ap.add_argument("--address", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args)
        return
    try:
        import ray
    except ImportError:
        print("ray is not installed (pip install 'navkit[ray]'); skipped")
        return
    tmp = tempfile.mkdtemp(prefix="nkbench", dir="/tmp")  # Ray's socket paths must be short
    os.environ.setdefault("RAY_AUTH_MODE", "disabled")  # no token file in the home folder
    t0 = time.perf_counter()
    ray.init(
        num_cpus=args.cpus,
        include_dashboard=False,
        _temp_dir=tmp,
        logging_level=logging.WARNING,
        log_to_driver=False,
    )
    print(f"ray {ray.__version__}: ray.init(num_cpus={args.cpus}) {time.perf_counter() - t0:.1f} s")
    try:
        address = ray.get_runtime_context().gcs_address
        fresh_drivers(args, address)
        steady_state(args)
        overhead(args)
    finally:
        t0 = time.perf_counter()
        ray.shutdown()
        print(f"ray.shutdown() {time.perf_counter() - t0:.1f} s")
        shutil.rmtree(tmp, ignore_errors=True)


def _report(walls: dict[str, list[float]], n: int) -> None:
    med = {}
    for name, w in walls.items():
        med[name] = float(np.median(w))
        print(f"  {name:<5} {_stats(w)}   {n / med[name]:6.1f} episodes/s")
    print(f"  ray slowdown vs local (medians): {100 * (med['ray'] / med['local'] - 1):+.1f} %")


def fresh_drivers(args: argparse.Namespace, address: str) -> None:
    m, runs = _sim_case(args)
    n = len(m) * len(runs)
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    connects = []
    base = [sys.executable, __file__, "--scenarios", args.scenarios]
    base += ["--episodes", str(args.episodes), "--cpus", str(args.cpus), "--address", address]
    for rep in range(args.reps):
        for name in ("local", "ray") if rep % 2 == 0 else ("ray", "local"):
            out = subprocess.run(
                [*base, "--child", name], capture_output=True, text=True, check=True
            ).stdout
            res = json.loads(out.strip().splitlines()[-1])
            walls[name].append(res["wall"])
            if name == "ray":
                connects.append(res["connect"])
    print(
        f"throughput, fresh driver per run: {n} episodes ({args.scenarios} x {args.episodes}, "
        f"straight + pure_pursuit) at {args.cpus} CPUs:"
    )
    _report(walls, n)
    print(f"  (ray.init(address=...) of each ray driver, not included: {_stats(connects)})")


def steady_state(args: argparse.Namespace) -> None:
    from navkit.evaluation.ray_executor import RayExecutor

    m, runs = _sim_case(args)
    n = len(m) * len(runs)
    runner = CoreRunner()
    cold = _timed(m, runs, runner, RayExecutor(), args.cpus)
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    execs: dict[str, Executor] = {"local": LocalExecutor(), "ray": RayExecutor()}
    for rep in range(args.reps):
        for name in ("local", "ray") if rep % 2 == 0 else ("ray", "local"):
            walls[name].append(_timed(m, runs, runner, execs[name], args.cpus))
    print(f"steady state, one driver, Ray workers warm after a first run of {cold:.2f} s:")
    _report(walls, n)


def overhead(args: argparse.Namespace) -> None:
    from navkit.evaluation.ray_executor import RayExecutor

    m = build_manifest(["a"], args.overhead_episodes, seed=0)
    runs = [PlannerRun("p", "pp", collect_provenance(object(), object()))]
    fake = FakeRunner()
    n, c = len(m), args.cpus
    walls: dict[str, list[float]] = {"one per task": [], "grouped": [], "local": []}
    execs: dict[str, Any] = {
        "one per task": RayExecutor(max_task_episodes=1),
        "grouped": RayExecutor(),
        "local": LocalExecutor(),
    }
    _timed(m, runs, fake, execs["one per task"], c)  # warm
    for _ in range(args.reps):
        for name, ex in execs.items():
            walls[name].append(_timed(m, runs, fake, ex, c))
    print(f"per-task overhead ({n} zero-work episodes, {c} CPUs):")
    one = float(np.median(walls["one per task"]))
    print(
        f"  ray, one episode per task: {_stats(walls['one per task'])} -> "
        f"{one * c / n * 1e3:.2f} ms per task (x CPUs), {one / n * 1e3:.2f} ms wall per episode"
    )
    for name in ("grouped", "local"):
        label = "ray, grouped (default)" if name == "grouped" else "local executor"
        print(
            f"  {label + ':':<27}{_stats(walls[name])} -> "
            f"{np.median(walls[name]) / n * 1e3:.2f} ms wall per episode"
        )


if __name__ == "__main__":
    main()
