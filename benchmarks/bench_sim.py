"""Simulator step timings (``make bench``): median and p95 over many steps, one process.

Measures one control step of a static-16 scene: robot step + collision/clearance check +
the 180-degree laser (the observation), with and without the 84x84 costmap; and the full
closed loop with the straight planner and pure pursuit.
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
    args = ap.parse_args()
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
    import importlib.util

    missing = [
        m
        for m in ("navkit.crowds.orca", "navkit.crowds.social_force")
        if importlib.util.find_spec(m) is None
    ]
    if missing:  # the crowd models are a separate module set; say so rather than fail
        print(f"dyn4x4 skipped: {missing} not installed")
    else:
        s = bench_multi("dyn4x4", args.steps // 2, args.seeds, True)
        print(f"{'dyn4x4 step + laser + costmap':<36} {_stats(s)}")


if __name__ == "__main__":
    main()
