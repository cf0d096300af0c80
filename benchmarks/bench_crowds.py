"""Step time of the crowd models: 20 pedestrians, 16 static obstacles, 10 m x 10 m arena.

Run: ``.venv/bin/python benchmarks/bench_crowds.py [--steps 2000] [--model NAME]``.
Prints the median and 95th percentile of the wall time and of the thread CPU time of one
``group.step(dt, ctx)`` (single process, after a warm-up) for ORCA (compiled kernel, and
the pure Python/numpy reference backend) and the social force model. On a shared machine
the CPU time is the better measure of the code itself: wall time also counts the time the
process waited for a core. Targets (issue 3): ORCA <= 1 ms per step, SFM <= 0.3 ms.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from navkit.agents import AgentContext, ExternalAgents
from navkit.crowds.orca import OrcaAgents
from navkit.crowds.social_force import SocialForceAgents
from navkit.crowds.spawn import sample_agent_specs, sample_free_positions

#: name -> (group class, its params, agent model name, target [ms])
MODELS: dict[str, tuple[Any, dict[str, Any], str, float]] = {
    "orca": (OrcaAgents, {}, "orca", 1.0),
    "orca_python": (OrcaAgents, {"backend": "python"}, "orca", 1.0),
    "social_force": (SocialForceAgents, {}, "social_force", 0.3),
}


def make_scene(seed: int = 0) -> tuple[AgentContext, np.random.Generator]:
    """8 discs (r 0.2-0.5 m) and 8 rotated boxes (0.4-1.2 m sides) in a 10 m x 10 m arena,
    one robot disc moving through it."""
    rng = np.random.default_rng(seed)
    bounds = (0.0, 0.0, 10.0, 10.0)
    cr = rng.uniform(0.2, 0.5, 8)
    cxy = sample_free_positions(rng, cr + 0.3, bounds)
    circles = np.column_stack((cxy, cr))
    sizes = rng.uniform(0.4, 1.2, (8, 2))
    rxy = sample_free_positions(
        rng,
        0.5 * np.hypot(sizes[:, 0], sizes[:, 1]) + 0.3,
        bounds,
        occupied=np.column_stack((cxy, cr + 0.3)),
    )
    rects = np.column_stack((rxy, sizes, rng.uniform(-np.pi, np.pi, 8)))
    robot = ExternalAgents(
        positions=np.array([[1.0, 1.0]]), velocities=np.array([[0.4, 0.3]]), radii=np.array([0.2])
    )
    return AgentContext(circles=circles, rects=rects, bounds=bounds, others=robot), rng


def bench(
    model: str, steps: int, seed: int = 0, n: int = 20, dt: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Wall and thread-CPU time [s] of each of ``steps`` steps (after 50 warm-up steps)."""
    cls, params, agent_model, _ = MODELS[model]
    ctx, rng = make_scene(seed)
    specs = sample_agent_specs(
        rng,
        n,
        ctx.bounds,
        ctx.circles,
        ctx.rects,
        keep_out=np.array([[1.0, 1.0, 0.5]]),
        model=agent_model,
    )
    group = cls(specs, np.random.default_rng(seed), params=params)
    for _ in range(50):  # warm-up (and the numba compile or cache load)
        group.step(dt, ctx)
    wall = np.empty(steps)
    cpu = np.empty(steps)
    clock = time.perf_counter
    tclock = time.thread_time
    for k in range(steps):
        c0 = tclock()
        t0 = clock()
        group.step(dt, ctx)
        wall[k] = clock() - t0
        cpu[k] = tclock() - c0
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--model", choices=sorted(MODELS), action="append")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for model in args.model or list(MODELS):
        wall, cpu = bench(model, args.steps, args.seed)
        w, c = wall * 1e3, cpu * 1e3
        print(
            f"crowd step {model:13s} 20 agents, 16 obstacles, {len(w)} steps: wall median "
            f"{np.median(w):.3f} ms p95 {np.percentile(w, 95):.3f} ms; thread-CPU median "
            f"{np.median(c):.3f} ms p95 {np.percentile(c, 95):.3f} ms "
            f"(target <= {MODELS[model][3]} ms)"
        )


if __name__ == "__main__":
    main()
