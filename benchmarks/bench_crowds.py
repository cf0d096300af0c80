"""Step time of the crowd models, and of navkit's ORCA against RVO2 in the same run.

Run: ``.venv/bin/python benchmarks/bench_crowds.py [--steps 2000] [--model NAME]
[--agents 20 50 100] [--rvo2 DIR] [--no-fresh]``.

Two parts, each printing the median and 95th percentile of the wall time and of the thread
CPU time of one step (on a shared machine the CPU time is the better measure of the code
itself: wall time also counts the time the process waited for a core):

1. ``models``: one ``group.step(dt, ctx)`` with 20 pedestrians among 16 static obstacles (8
   discs, 8 rotated boxes) and a robot in a 10 m x 10 m arena, after a warm-up, for ORCA
   (compiled kernel, and the pure Python/numpy reference backend) and the social force
   model. Targets: ORCA <= 1 ms per step, SFM <= 0.3 ms.
2. ``orca vs RVO2``: for each ``--agents`` count, a scene both libraries can represent
   exactly: the arena grows with the crowd (10 m x 10 m per 20 agents), with 8 rotated
   boxes per 20 agents, and pedestrians walking back and forth between two free points
   (``loop``).
   navkit's ``OrcaAgents.step`` (preferred velocities, ORCA, integration, waypoints) and
   RVO2's ``doStep`` (k-d trees, ORCA, integration; the preferred velocities are set
   outside the timed call) run interleaved, step by step, on the same scene with the same
   parameters (``safety_margin`` 0, as RVO2 has no margin), so that load on the machine hits
   both alike. Reported twice: *fresh*, the first ``--fresh-steps`` steps of a new Python
   process (numba's cache loaded by one step of another scene first), and *warm*, ``--steps``
   steps after a warm-up in this process. Target: navkit's ORCA step for 100 agents within
   1.2x of RVO2 built with ``-O3``.

RVO2 (the C++ library through its Cython binding ``rvo2``, e.g. sybrenstuvel/Python-RVO2) is
not a navkit dependency: build it outside the project (``cmake -DCMAKE_BUILD_TYPE=Release``
for libRVO) and give the folder holding the built module with ``--rvo2 DIR`` or on
``PYTHONPATH``. Without it the RVO2 column is skipped with a message.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from types import ModuleType
from typing import Any

import numpy as np

from navkit.agents import AgentContext, AgentSpec, ExternalAgents
from navkit.crowds.orca import OrcaAgents, OrcaParams
from navkit.crowds.social_force import SocialForceAgents
from navkit.crowds.spawn import sample_agent_specs, sample_free_positions
from navkit.geometry import rect_corners

#: name -> (group class, its params, agent model name, target [ms])
MODELS: dict[str, tuple[Any, dict[str, Any], str, float]] = {
    "orca": (OrcaAgents, {}, "orca", 1.0),
    "orca_python": (OrcaAgents, {"backend": "python"}, "orca", 1.0),
    "social_force": (SocialForceAgents, {}, "social_force", 0.3),
}

DT = 0.1
"""Time step [s] of every benchmark."""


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
    model: str, steps: int, seed: int = 0, n: int = 20, dt: float = DT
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


# -- navkit's ORCA against RVO2 -------------------------------------------------------------
def make_crowd(n: int, seed: int = 0) -> tuple[AgentContext, list[AgentSpec]]:
    """The comparison scene for ``n`` agents: a square arena of ``10 * sqrt(n / 20)`` m
    sides, ``round(8 n / 20)`` rotated boxes (0.4-1.2 m sides), agents of radius 0.2-0.3 m
    and preferred speed 0.5-1.2 m/s walking back and forth between their start and a free
    goal at least half the arena side away (``loop``)."""
    rng = np.random.default_rng([seed, n])
    side = 10.0 * float(np.sqrt(n / 20.0))
    bounds = (0.0, 0.0, side, side)
    n_box = round(8 * n / 20)
    sizes = rng.uniform(0.4, 1.2, (n_box, 2))
    rxy = sample_free_positions(rng, 0.5 * np.hypot(sizes[:, 0], sizes[:, 1]) + 0.1, bounds)
    rects = np.column_stack((rxy, sizes, rng.uniform(-np.pi, np.pi, n_box)))
    ctx = AgentContext(rects=rects, bounds=bounds)
    specs = sample_agent_specs(rng, n, bounds, ctx.circles, ctx.rects, min_travel=0.5 * side)
    return ctx, [replace(s, waypoints=(*s.waypoints, s.start), on_arrival="loop") for s in specs]


def import_rvo2(path: str | None) -> ModuleType | None:
    """The ``rvo2`` module (from ``path`` first if given), or ``None`` if not importable."""
    if path:
        sys.path.insert(0, path)
    try:
        import rvo2
    except ImportError:
        return None
    return rvo2


class Rvo2Crowd:
    """The same crowd in RVO2: the arena walls as the four convex blocks navkit's ORCA uses,
    each box as a counter-clockwise polygon; waypoints handled as navkit's ``loop``."""

    def __init__(
        self, rvo2: ModuleType, ctx: AgentContext, specs: list[AgentSpec], prm: OrcaParams
    ) -> None:
        self.sim = rvo2.PyRVOSimulator(
            DT, prm.neighbor_dist, prm.max_neighbors, prm.time_horizon, prm.time_horizon_obst,
            0.3, 1.0,
        )  # fmt: skip
        xmin, ymin, xmax, ymax = ctx.bounds
        w, h, t = xmax - xmin, ymax - ymin, prm.wall_thickness
        walls = np.array(
            [
                [xmin - 0.5 * t, 0.5 * (ymin + ymax), t, h + 2 * t, 0.0],
                [xmax + 0.5 * t, 0.5 * (ymin + ymax), t, h + 2 * t, 0.0],
                [0.5 * (xmin + xmax), ymin - 0.5 * t, w + 2 * t, t, 0.0],
                [0.5 * (xmin + xmax), ymax + 0.5 * t, w + 2 * t, t, 0.0],
            ]
        )
        boxes = np.concatenate((np.asarray(ctx.rects, dtype=float).reshape(-1, 5), walls))
        for poly in rect_corners(boxes):  # counter-clockwise, as RVO2 wants
            self.sim.addObstacle([tuple(map(float, v)) for v in poly])
        self.sim.processObstacles()
        for s in specs:
            self.sim.addAgent(
                tuple(map(float, s.start)), prm.neighbor_dist, prm.max_neighbors,
                prm.time_horizon, prm.time_horizon_obst, s.radius, s.speed, (0.0, 0.0),
            )  # fmt: skip
        self.n = len(specs)
        self.speeds = np.array([s.speed for s in specs])
        self.route = [np.array(s.waypoints, dtype=float) for s in specs]
        self.leg = [0] * self.n

    def set_preferred(self) -> None:
        """Preferred velocities as navkit's (capped to reach the goal in one step), and the
        ``loop`` waypoint switch; not part of the timed ``doStep``."""
        for i in range(self.n):
            p = np.array(self.sim.getAgentPosition(i))
            d = self.route[i][self.leg[i]] - p
            dist = float(np.hypot(*d))
            if dist < 0.1:
                self.leg[i] = (self.leg[i] + 1) % len(self.route[i])
                d = self.route[i][self.leg[i]] - p
                dist = float(np.hypot(*d))
            v = d * (min(self.speeds[i], dist / DT) / dist) if dist > 1e-12 else 0.0 * d
            self.sim.setAgentPrefVelocity(i, (float(v[0]), float(v[1])))


def compare(
    n: int, steps: int, warmup: int, rvo2: ModuleType | None, seed: int = 0
) -> dict[str, list[float]]:
    """Wall and thread-CPU times [s] of ``steps`` interleaved steps of navkit's ORCA and
    RVO2 (if given) on :func:`make_crowd` ``(n)``, after ``warmup`` steps of each."""
    prm = OrcaParams(safety_margin=0.0)
    ctx, specs = make_crowd(n, seed)
    group = OrcaAgents(specs, np.random.default_rng(seed), params=prm)
    crowd = Rvo2Crowd(rvo2, ctx, specs, prm) if rvo2 is not None else None
    out: dict[str, list[float]] = {
        k: [] for k in ("navkit", "navkit_cpu", "rvo2", "rvo2_cpu", "pref")
    }
    clock = time.perf_counter
    tclock = time.thread_time
    for k in range(warmup + steps):
        c0 = tclock()
        t0 = clock()
        group.step(DT, ctx)
        t1 = clock()
        c1 = tclock()
        if k >= warmup:
            out["navkit"].append(t1 - t0)
            out["navkit_cpu"].append(c1 - c0)
        if crowd is not None:
            crowd.set_preferred()
            c0 = tclock()
            t0 = clock()
            crowd.sim.doStep()
            t1 = clock()
            c1 = tclock()
            if k >= warmup:
                out["rvo2"].append(t1 - t0)
                out["rvo2_cpu"].append(c1 - c0)
    return out


def _fresh_child(n: int, steps: int, rvo2_path: str | None) -> None:
    """In a new process: load the kernel (one step of a tiny other scene), then print the
    times of the first ``steps`` steps of the comparison as JSON."""
    rvo2 = import_rvo2(rvo2_path)
    warm_ctx, warm_specs = make_crowd(20, seed=99)
    OrcaAgents(warm_specs, np.random.default_rng(0)).step(DT, warm_ctx)
    print(json.dumps(compare(n, steps, 0, rvo2)))


def _stats(times: list[float]) -> str:
    us = np.asarray(times) * 1e6
    return f"{np.median(us):7.1f} / {np.percentile(us, 95):7.1f}"


def _report(label: str, n: int, t: dict[str, list[float]]) -> None:
    line = f"  {label:5s} {n:4d} agents, {len(t['navkit']):5d} steps: navkit {_stats(t['navkit'])}"
    line += f" (CPU {_stats(t['navkit_cpu'])})"
    if t["rvo2"]:
        ratio = np.median(t["navkit_cpu"]) / np.median(t["rvo2_cpu"])
        line += f" | RVO2 {_stats(t['rvo2'])} (CPU {_stats(t['rvo2_cpu'])})"
        line += f" | CPU median ratio {ratio:.2f}"
    print(line, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--model", choices=sorted(MODELS), action="append")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--agents", type=int, nargs="+", default=[20, 50, 100])
    ap.add_argument("--rvo2", metavar="DIR", help="folder holding the built rvo2 module")
    ap.add_argument("--fresh-steps", type=int, default=200)
    ap.add_argument("--no-fresh", action="store_true", help="skip the fresh-process runs")
    ap.add_argument("--no-models", action="store_true", help="skip part 1")
    ap.add_argument("--fresh-child", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.fresh_child is not None:
        _fresh_child(args.fresh_child, args.fresh_steps, args.rvo2)
        return
    if not args.no_models:
        for model in args.model or list(MODELS):
            wall, cpu = bench(model, args.steps, args.seed)
            w, c = wall * 1e3, cpu * 1e3
            print(
                f"crowd step {model:13s} 20 agents, 16 obstacles, {len(w)} steps: wall median "
                f"{np.median(w):.3f} ms p95 {np.percentile(w, 95):.3f} ms; thread-CPU median "
                f"{np.median(c):.3f} ms p95 {np.percentile(c, 95):.3f} ms "
                f"(target <= {MODELS[model][3]} ms)"
            )
    rvo2 = import_rvo2(args.rvo2)
    print("orca vs RVO2, one step [us], median / p95, wall (thread CPU):")
    if rvo2 is None:
        print("  RVO2 not importable (give --rvo2 DIR or PYTHONPATH): RVO2 column skipped")
    if not args.no_fresh:
        for n in args.agents:
            cmd = [sys.executable, __file__, "--fresh-child", str(n)]
            cmd += ["--fresh-steps", str(args.fresh_steps)]
            if args.rvo2:
                cmd += ["--rvo2", args.rvo2]
            res = subprocess.run(cmd, capture_output=True, text=True, check=True, env=os.environ)
            _report("fresh", n, json.loads(res.stdout.strip().splitlines()[-1]))
    for n in args.agents:
        _report("warm", n, compare(n, args.steps, 200, rvo2, args.seed))


if __name__ == "__main__":
    main()
