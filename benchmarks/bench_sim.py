"""Simulator step timings (``make bench``): median and p95 over many steps, one process.

Measures one control step of a static-16 scene: robot step + collision/clearance check +
the 180-degree laser (the observation), with and without the 84x84 costmap; the same for
the 8 robots of agents8; and the crowd scenes: dyn4x4 (4 static obstacles, 2 ORCA and 2
social-force pedestrians) and ped6 against static16 in the same loop (observe with the
costmap, then step), with the ratio of the medians (issue target: dyn4x4 <= 1.5x).
``--crowd-only`` runs just that comparison (for a before/after run of two trees);
``--crowd-parts`` times the parts of that loop on static16 and dyn4x4 (the laser, the
costmap, the rest of the observation, the step, and within the step the crowd models' steps,
the rest of ``World.step_agents`` and the robots as discs), medians over all steps.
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
    ap.add_argument(
        "--crowd-parts", action="store_true", help="only the parts of the crowd loop's time"
    )
    args = ap.parse_args()
    if args.crowd_parts:
        crowd_parts(args.steps, args.seeds)
        return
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


def crowd_parts(steps: int, seeds: int, rounds: int = 3) -> None:
    """Medians [us] of the parts of the crowd loop's step on static16 and dyn4x4: timers
    around the laser, the costmap, the observation (laser and costmap again, as planners
    get it) and the step; within the step, timers around the crowd models' ``step``, the
    whole ``World.step_agents`` and ``Simulation.robots_as_agents`` (each timer adds about
    0.3 us to what it encloses)."""
    from collections import defaultdict
    from collections.abc import Callable
    from typing import Any

    from navkit.crowds.orca import OrcaAgents
    from navkit.crowds.social_force import SocialForceAgents
    from navkit.world import World

    acc: dict[str, list[float]] = defaultdict(list)

    def timed(cls: type, name: str, label: str) -> None:
        f: Callable[..., Any] = getattr(cls, name)

        def g(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            r = f(*a, **k)
            acc[label].append(time.perf_counter() - t0)
            return r

        setattr(cls, name, g)

    timed(OrcaAgents, "step", "orca")
    timed(SocialForceAgents, "step", "social force")
    timed(World, "step_agents", "step_agents")
    timed(Simulation, "robots_as_agents", "robots as discs")

    def loop(family: str, n_steps: int, n_seeds: int) -> None:
        for seed in range(n_seeds):
            sim = Simulation(make_scenario(family, seed), seed=seed)
            for k in range(n_steps):
                t0 = time.perf_counter()
                ranges = sim.scan(0)
                t1 = time.perf_counter()
                sim.costmap_renderer.render(ranges)
                t2 = time.perf_counter()
                sim.observe(0, costmap=True)
                t3 = time.perf_counter()
                sim.step([(0.3, 0.0)])
                t4 = time.perf_counter()
                acc["laser"].append(t1 - t0)
                acc["costmap"].append(t2 - t1)
                acc["observe + costmap"].append(t3 - t2)
                acc["step"].append(t4 - t3)
                if k % 50 == 49:
                    sim.reset(seed)

    for fam in ("static16", "dyn4x4"):  # warm-up: kernels load from their cache
        loop(fam, 20, 1)
    for _round in range(rounds):
        for fam in ("static16", "dyn4x4"):
            acc.clear()
            loop(fam, steps, seeds)
            parts = "  ".join(f"{k} {np.median(v) * 1e6:.1f}" for k, v in acc.items())
            print(f"{fam:<9} (us) {parts}")


if __name__ == "__main__":
    main()
