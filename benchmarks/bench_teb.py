"""TEB settings side by side: planning-call time, solves and iterations in closed loop.

Every setting (a ``teb`` planner spec, e.g. ``teb`` and ``teb:tol=0.0001``) drives the same
static16 episodes (test seeds from ``--first-seed``) in this process, interleaved episode by
episode so that the shared machine's slow phases hit every setting alike. Printed per
setting: the ``plan()`` call's wall time (median and p95, the first call of an episode,
which builds nothing but initialises the band, included) and its CPU time (the process's, so
that preemption by a neighbour process, which inflates the wall-time tail on a shared
machine, does not count), the solver's time and iterations
of the calls that solved, the share of calls that solved, and the episodes reached. The
success that decides a setting is measured on 100 paired episodes with ``navkit compare``
(docs/benchmarks.md); this script is the timing. Example::

    .venv/bin/python benchmarks/bench_teb.py --settings teb,teb:hold=0.3,tol=0.0001 --episodes 6
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _stats(ts: list[float], scale: float = 1e3) -> str:
    a = np.asarray(ts, dtype=float) * scale
    if len(a) == 0:
        return "n=0"
    return f"median {np.median(a):7.2f}  p95 {np.percentile(a, 95):7.2f}  (n={len(a)})"


def run_episode_timed(spec: str, family: str, seed: int) -> dict[str, list[float] | bool]:
    """One closed-loop episode of planner ``spec``; the per-call records."""
    from navkit.planning import PlannerContext
    from navkit.registry import make_planner
    from navkit.scenarios import resolve_scenario
    from navkit.sim import Simulation

    sc = resolve_scenario(family, seed)
    planner = make_planner(spec)
    planner.reset(PlannerContext(sc, sc.robot, 0, seed))
    sim = Simulation(sc, seed=seed)
    calls: list[float] = []
    cpu: list[float] = []
    solves: list[float] = []
    iters: list[float] = []
    reached = False
    for _ in range(round(sc.time_limit / sc.robot.dt)):
        obs = sim.observe(0, planner.needs_costmap, planner.oracle)
        c0 = time.process_time()
        res = planner.plan(obs)
        cpu.append(time.process_time() - c0)
        calls.append(res.latency)
        if "solve_time" in res.info and res.info.get("iterations") is not None:
            solves.append(float(res.info["solve_time"]))
            iters.append(float(res.info["iterations"]))
        assert res.plan is not None
        rep = sim.step([(res.plan.v, res.plan.delta)])  # type: ignore[union-attr]
        if rep.collision[0]:
            break
        if rep.reached[0]:
            reached = True
            break
    planner.close()
    return {"calls": calls, "cpu": cpu, "solves": solves, "iters": iters, "reached": reached}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--settings", default="teb", help="comma-separated teb planner specs")
    ap.add_argument("--family", default="static16")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=0)
    args = ap.parse_args()
    from navkit.evaluation.compare_cli import split_planner_list

    specs = split_planner_list(args.settings)  # "teb:a=1,b=2,teb" as navkit compare reads it
    for spec in specs:  # warm-up: the problem build, imports
        run_episode_timed(spec, args.family, args.first_seed)
    print(f"load average at start {os.getloadavg()}")
    t0 = time.perf_counter()
    rec: dict[str, dict[str, list[float]]] = {
        s: {"calls": [], "cpu": [], "solves": [], "iters": [], "reached": []} for s in specs
    }
    for seed in range(args.first_seed, args.first_seed + args.episodes):
        for spec in specs:
            r = run_episode_timed(spec, args.family, seed)
            for k in ("calls", "cpu", "solves", "iters"):
                rec[spec][k] += r[k]  # type: ignore[arg-type]
            rec[spec]["reached"].append(float(bool(r["reached"])))
    print(
        f"{args.family}, seeds {args.first_seed}-{args.first_seed + args.episodes - 1}, "
        f"{time.perf_counter() - t0:.0f} s, load average at end {os.getloadavg()}"
    )
    for spec in specs:
        r = rec[spec]
        share = len(r["solves"]) / max(len(r["calls"]), 1)
        it = np.asarray(r["iters"])
        print(f"{spec}")
        print(f"  plan() call [ms]  {_stats(r['calls'])}")
        print(f"  plan() CPU [ms]   {_stats(r['cpu'])}")
        print(
            f"  solve [ms]        {_stats(r['solves'])}  iterations median "
            f"{np.median(it) if len(it) else float('nan'):.0f} p95 "
            f"{np.percentile(it, 95) if len(it) else float('nan'):.0f}"
        )
        print(
            f"  calls that solved {100 * share:.0f} %, reached "
            f"{int(sum(r['reached']))}/{len(r['reached'])}"
        )


if __name__ == "__main__":
    main()
