"""Simulator step timings (``make bench``): median and p95 over many steps, one process.

Measures one control step of a static-16 scene: robot step + collision/clearance check +
the 180-degree laser (the observation), with and without the 84x84 costmap; the same for
the 8 robots of agents8; and the crowd scenes: dyn4x4 (4 static obstacles, 2 ORCA and 2
social-force pedestrians) and ped6 against static16 in the same loop (observe with the
costmap, then step), with the ratio of the medians (issue target: dyn4x4 <= 1.5x).
``--crowd-only`` runs just that comparison (for a before/after run of two trees).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from navkit.scenarios import make_scenario
from navkit.sim import Simulation


def _stats(samples: list[float]) -> str:
    a = np.array(samples) * 1e6
    return f"median {np.median(a):7.1f} us  p95 {np.percentile(a, 95):7.1f} us  (n={len(a)})"


def bench_step(family: str, costmap: bool, steps: int, seeds: int) -> list[float]:
    out: list[float] = []
    for seed in range(seeds):
        sc = make_scenario(family, seed)
        sim = Simulation(sc, seed=seed)
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            cmd = (float(rng.uniform(0.2, 0.6)), float(rng.uniform(-0.3, 0.3)))
            t0 = time.perf_counter()
            sim.step([cmd])
            sim.observe(0, costmap=costmap)
            out.append(time.perf_counter() - t0)
            if not sim.world.inside_arena(
                np.array([sim.robots[0].state.x, sim.robots[0].state.y]), 0.5
            )[0]:
                sim.reset(seed)
    return out


def bench_multi(family: str, steps: int, seeds: int, costmap: bool) -> list[float]:
    """One control step of a multi-robot scene: every robot observes (laser, optionally the
    costmap), all robots step, agents move."""
    out: list[float] = []
    for seed in range(seeds):
        sc = make_scenario(family, seed)
        sim = Simulation(sc, seed=seed)
        n = len(sim.robots)
        for k in range(steps):
            t0 = time.perf_counter()
            for i in range(n):
                sim.observe(i, costmap=costmap)
            sim.step([(0.3, 0.0)] * n)
            out.append(time.perf_counter() - t0)
            if k % 50 == 49:
                sim.reset(seed)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--crowd-only", action="store_true", help="only the crowd-step ratio")
    args = ap.parse_args()
    if args.crowd_only:
        crowd_ratio(args.steps, args.seeds)
        return
    # Warm up numpy paths.
    bench_step("static16", True, 50, 1)
    for fam in ("static16", "static24"):
        for cm in (False, True):
            s = bench_step(fam, cm, args.steps, args.seeds)
            label = f"{fam} step + laser" + (" + costmap" if cm else "")
            print(f"{label:<36} {_stats(s)}  -> {1.0 / np.median(s):8.0f} steps/s")
    for cm in (False, True):
        s = bench_multi("agents8", args.steps // 4, args.seeds, cm)
        label = "agents8 (8 robots) step + laser" + (" + costmap" if cm else "")
        print(f"{label:<36} {_stats(s)}")
    crowd_ratio(args.steps, args.seeds)


def crowd_ratio(steps: int, seeds: int) -> None:
    """static16, dyn4x4 and ped6 through the same loop, interleaved in blocks so that the
    machine's drift hits all three alike; the ratio of medians to static16's."""
    import importlib.util

    missing = [
        m
        for m in ("navkit.crowds.orca", "navkit.crowds.social_force")
        if importlib.util.find_spec(m) is None
    ]
    if missing:  # the crowd models are a separate module set; say so rather than fail
        print(f"crowd scenes skipped: {missing} not installed")
        return
    fams = ("static16", "dyn4x4", "ped6")
    for fam in fams:  # warm-up: kernels load from their cache
        bench_multi(fam, 20, 1, True)
    samples: dict[str, list[float]] = {f: [] for f in fams}
    for _block in range(5):
        for fam in fams:
            samples[fam] += bench_multi(fam, steps // 5, seeds, True)
    base = float(np.median(samples["static16"]))
    for fam in fams:
        label = f"{fam} step + laser + costmap"
        ratio = float(np.median(samples[fam])) / base
        print(f"{label:<36} {_stats(samples[fam])}  {ratio:4.2f}x static16")


if __name__ == "__main__":
    main()
