"""The report's replayed figures on 0 and 2 worker processes
(``python benchmarks/bench_figures.py``).

The failure gallery (:func:`navkit.evaluation.report_figures.failure_gallery`) replays each
failure it shows and draws it; the build hands these replays to its worker processes. This
times one gallery of ``--figures`` failures per planner (static16 episodes listed as failed, so
every one is replayed and drawn) built with 0 workers (this process) and with 2, alternating,
``--reps`` times each into fresh folders (pool start-up included, as a build pays it): median
and p95 of the gallery's wall time, speed-up = median(0) / median(2).

The machine is shared; read the numbers as noisy.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from navkit.evaluation.report_figures import failure_gallery

from navkit.registry import follower_spec_for, make_planner


def _rows(planners: list[str], figures: int) -> list[dict[str, object]]:
    followers = {p: follower_spec_for(make_planner(p), None) for p in planners}
    return [
        {
            "planner": p,
            "follower": followers[p],
            "scenario": "static16",
            "seed": seed,
            "episode": seed,
            "robot": 0,
            "success": False,
            "outcome": "collision_static",
        }
        for p in planners
        for seed in range(figures)
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="pathrl,sac", help="comma-separated planner specs")
    ap.add_argument("--figures", type=int, default=6, help="figures per planner")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    planners = [p for p in args.planners.split(",") if p]
    rows = _rows(planners, args.figures)
    walls: dict[int, list[float]] = {0: [], 2: []}
    for _ in range(args.reps):
        for workers in walls:
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                failure_gallery(rows, {}, args.figures, Path(d) / "failures", {}, workers)
                walls[workers].append(time.perf_counter() - t0)
    print(f"{len(rows)} figures ({', '.join(planners)}; static16), load {os.getloadavg()[0]:.2f}")
    for workers, w in walls.items():
        print(
            f"  workers {workers}: wall median {np.median(w):6.2f} s  p95 "
            f"{np.percentile(w, 95):6.2f} s  (n={len(w)})"
        )
    print(f"  speed-up 0 -> 2 workers: {np.median(walls[0]) / np.median(walls[2]):.2f}x")


if __name__ == "__main__":
    main()
