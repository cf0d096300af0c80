"""Batched planning in agents8 (``python benchmarks/bench_batch.py``).

For each learned planner, agents8 episodes (8 robots, one planner copy each) run with
``run_episode(..., batch_planning=True)`` (one ``plan_batch`` call, one policy forward, for
the robots that plan at the same step) and with ``batch_planning=False`` (one ``plan`` call
and one forward per robot), alternating on the same seeds in one process. Printed per mode:

* step time [ms]: wall time of one control step of the episode loop (every robot's
  observation, planning and follower, and the simulator step), between successive
  simulator steps (the first step, which holds the episode set-up, left out); median and
  p95 over all steps;
* planning [ms/step]: the plan calls' wall time (``Episode.plan_latencies``, a batched
  call counted once) summed over the robots and divided by the steps;
* policy forwards per step: calls of the policy's feature extractor, mean and maximum over
  the steps (with batching: 1 per step where two or more robots plan); the robots that
  planned per step are the per-robot mode's forwards;
* whether the two modes gave identical episodes (states, commands and outcomes of every
  robot).

Usage: ``.venv/bin/python benchmarks/bench_batch.py [--planners pathrl,ppo,sac,psd]
[--seeds 2] [--steps 100]``. The machine is shared and noisy: read medians and p95 together.
"""

from __future__ import annotations

import argparse
import copy
import time
from typing import Any

import numpy as np

import navkit.sim as sim_module
from navkit.planning import Planner
from navkit.registry import follower_for, make_planner
from navkit.scenarios import make_scenario
from navkit.sim import Episode, run_episode


def _extractors(planner: Planner) -> list[Any]:
    from navkit.learned.networks import PathRLExtractor

    p: Any = planner
    net = p.actor if hasattr(p, "actor") else p.policy.model.policy
    return [m for m in net.modules() if isinstance(m, PathRLExtractor)]


def run(
    base: Planner, seed: int, steps: int, batch: bool
) -> tuple[list[Episode], list[float], list[int]]:
    """One episode; step wall times [s] and policy forwards per step."""
    planner = copy.deepcopy(base)
    forwards: list[int] = []
    for m in _extractors(planner):
        m.register_forward_hook(lambda *_: forwards.append(1))
    marks: list[tuple[float, int]] = []
    real_advance = sim_module.advance

    def advance(*a: Any, **k: Any) -> Any:
        marks.append((time.perf_counter(), len(forwards)))
        return real_advance(*a, **k)

    sim_module.advance = advance
    try:
        eps = run_episode(
            make_scenario("agents8", seed),
            planner,
            follower_for(planner),
            max_steps=steps,
            record_scene=False,
            batch_planning=batch,
        )
    finally:
        sim_module.advance = real_advance
    # One mark per control step, at its simulator step. Step k >= 1 runs from step k-1's
    # simulator step to step k's (its observations, plans and followers); step 0 also holds
    # the episode set-up and is left out of the times.
    walls = np.diff([m[0] for m in marks]).tolist()
    fw = np.diff([0, *(m[1] for m in marks)]).tolist()
    return eps, walls, fw


def same(a: list[Episode], b: list[Episode]) -> bool:
    return all(
        x.outcome is y.outcome
        and np.array_equal(x.states, y.states)
        and np.array_equal(x.commands, y.commands)
        for x, y in zip(a, b, strict=True)
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="pathrl,ppo,sac,psd")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=100)
    a = ap.parse_args()
    print(
        f"agents8, seeds 0..{a.seeds - 1}, up to {a.steps} steps; step time [ms] median / p95;"
        " policy forwards per step mean / max; robots planning per step mean"
    )
    for spec in a.planners.split(","):
        base = make_planner(spec)
        run(base, 0, 3, True)  # warm-up
        res: dict[bool, tuple[list[float], list[int]]] = {True: ([], []), False: ([], [])}
        plan_s = {True: 0.0, False: 0.0}
        identical = True
        for seed in range(a.seeds):
            eps = {}
            for batch in (True, False) if seed % 2 == 0 else (False, True):
                e, walls, fw = run(base, seed, a.steps, batch)
                eps[batch] = e
                res[batch][0].extend(walls)
                res[batch][1].extend(fw)
                plan_s[batch] += sum(sum(x.plan_latencies) for x in e)
            identical &= same(eps[True], eps[False])
        med = {b: float(np.median(res[b][0])) * 1e3 for b in res}
        for b in (True, False):
            w = np.asarray(res[b][0]) * 1e3
            f = np.asarray(res[b][1])
            print(
                f"  {spec:<7} {'batched' if b else 'per-robot':<9} step {np.median(w):7.2f} / "
                f"{np.percentile(w, 95):7.2f} ms   planning {plan_s[b] / len(f) * 1e3:6.2f} "
                f"ms/step   forwards/step {f.mean():5.2f} / {f.max()}   (steps={len(f)})"
            )
        print(
            f"  {spec:<7} speed-up of the median step {med[False] / med[True]:.2f}x; robots "
            f"planning per step {np.mean(res[False][1]):.2f}; identical episodes: {identical}"
        )


if __name__ == "__main__":
    main()
