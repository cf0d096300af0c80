"""Where an episode's time goes: per planner, per scenario family and per stage of a step.

Runs episodes as the evaluation harness does (``make_planner`` / ``make_follower`` /
``run_episode``, one process, no pool) with a timer around each stage of a control step:

* ``laser``: :meth:`Simulation.scan` (the 180-beam laser against obstacles, agents, robots);
* ``costmap``: :meth:`CostmapRenderer.render`;
* ``observe``: the rest of :meth:`Simulation.observe` (the agents and obstacles in sensor
  range, the sub-goal on a route, the observation's arrays);
* ``crowd``: :meth:`World.step_agents` and :meth:`Simulation.robots_as_agents` (the crowd
  models, and the robots as discs for them);
* ``robot+coll``: the rest of :meth:`Simulation.step` (kinematics, collision and clearance
  checks, arrival);
* ``planner``: the planner's ``plan`` calls; ``follower``: the follower's ``command`` calls;
* ``other``: the episode's wall time minus all of the above (the episode loop, logging,
  deep copies of planners, ``reset``, scene and route set-up).

The timers wrap the methods on their classes for the run (the simulator itself is not
edited); their own cost is about 0.3 us per call. The report's share of each (planner,
family) cell is its mean episode wall time times the episodes Table I gives it. Example::

    .venv/bin/python benchmarks/bench_profile.py --episodes 3
    .venv/bin/python benchmarks/bench_profile.py --planners straight --families dyn4x4 --cprofile 20
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import pstats
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

STAGES = ("laser", "costmap", "observe", "crowd", "robot+coll", "planner", "follower", "other")

DEFAULT_PLANNERS = ("pathrl", "sac", "ppo", "psd", "teb", "ompl")
"""Table I's methods."""
DEFAULT_FAMILIES = ("static16", "static24", "dyn4x4", "ped6", "agents8")
"""Table I's scenarios."""


@dataclass
class StageTimer:
    """Accumulated inclusive time [s] and call counts per wrapped method."""

    total: dict[str, float] = field(default_factory=dict)
    calls: dict[str, int] = field(default_factory=dict)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.total[name] = self.total.get(name, 0.0) + time.perf_counter() - t0
                self.calls[name] = self.calls.get(name, 0) + 1

        return timed

    def get(self, name: str) -> float:
        return self.total.get(name, 0.0)


@contextmanager
def instrumented(timer: StageTimer, planner_cls: type, follower_cls: type | None) -> Iterator[None]:
    """Wrap the stages' methods on their classes for the duration of the block."""
    from navkit.sensing import CostmapRenderer
    from navkit.sim import Simulation
    from navkit.world import World

    targets: list[tuple[type, str, str]] = [
        (Simulation, "scan", "laser"),
        (CostmapRenderer, "render", "costmap"),
        (Simulation, "observe", "observe_incl"),
        (World, "step_agents", "step_agents"),
        (Simulation, "robots_as_agents", "robots_as_agents"),
        (Simulation, "step", "step_incl"),
        (planner_cls, "plan", "planner"),
    ]
    if follower_cls is not None:
        targets.append((follower_cls, "command", "follower"))
    saved = []
    for cls, attr, name in targets:
        orig = cls.__dict__.get(attr)
        fn = getattr(cls, attr)
        saved.append((cls, attr, orig))
        setattr(cls, attr, timer.wrap(name, fn))
    try:
        yield
    finally:
        for cls, attr, orig in reversed(saved):
            if orig is None:
                delattr(cls, attr)
            else:
                setattr(cls, attr, orig)


def stages_of(timer: StageTimer, wall: float) -> dict[str, float]:
    """Exclusive time [s] per stage (see the module docstring)."""
    laser = timer.get("laser")
    costmap = timer.get("costmap")
    crowd = timer.get("step_agents") + timer.get("robots_as_agents")
    out = {
        "laser": laser,
        "costmap": costmap,
        "observe": timer.get("observe_incl") - laser - costmap,
        "crowd": crowd,
        "robot+coll": timer.get("step_incl") - crowd,
        "planner": timer.get("planner"),
        "follower": timer.get("follower"),
    }
    out["other"] = wall - sum(out.values())
    return out


@dataclass
class Cell:
    planner: str
    family: str
    episodes: int
    robot_steps: int
    steps: int
    wall: float
    stages: dict[str, float]
    plan_calls: int


def profile_cell(planner: str, family: str, seeds: list[int]) -> Cell:
    """Run ``planner`` on ``family`` for ``seeds`` with the stage timers on."""
    from navkit.registry import follower_spec_for, make_follower, make_planner
    from navkit.scenarios import resolve_scenario
    from navkit.sim import run_episode

    timer = StageTimer()
    wall = 0.0
    robot_steps = steps = 0
    for seed in seeds:
        sc = resolve_scenario(family, seed)
        p = make_planner(planner)
        fid = follower_spec_for(p, None)
        f = None if fid == "none" else make_follower(fid)
        with instrumented(timer, type(p), None if f is None else type(f)):
            t0 = time.perf_counter()
            eps = run_episode(
                sc, p, f, seed, planner_id=planner, follower_id=fid, record_scene=False
            )
            wall += time.perf_counter() - t0
        robot_steps += sum(len(e.commands) for e in eps)
        steps += max(len(e.commands) for e in eps)
    return Cell(
        planner,
        family,
        len(seeds),
        robot_steps,
        steps,
        wall,
        stages_of(timer, wall),
        timer.calls.get("planner", 0),
    )


def print_table(cells: list[Cell], report_episodes: int) -> None:
    total_report = sum(c.wall / c.episodes * report_episodes for c in cells)
    head = (
        f"{'planner':<9}{'family':<10}{'s/ep':>7}{'steps':>7}{'us/step':>9}{'report':>8}  "
        + "".join(f"{s:>11}" for s in STAGES)
    )
    print(head)
    for c in cells:
        per_ep = c.wall / c.episodes
        share = per_ep * report_episodes / total_report if total_report > 0 else 0.0
        us_step = c.wall / max(c.steps, 1) * 1e6
        parts = "".join(f"{100 * c.stages[s] / c.wall:>10.1f}%" for s in STAGES)
        print(
            f"{c.planner:<9}{c.family:<10}{per_ep:>7.2f}{c.steps / c.episodes:>7.0f}"
            f"{us_step:>9.0f}{100 * share:>7.1f}%  {parts}"
        )
    wall = sum(c.wall for c in cells)
    allst = {s: sum(c.stages[s] for c in cells) for s in STAGES}
    weighted = {
        s: sum(c.stages[s] / c.episodes * report_episodes for c in cells) / total_report
        for s in STAGES
    }
    print(
        f"{'all (as run)':<19}{wall:>7.1f}s"
        + " " * 24
        + "".join(f"{100 * allst[s] / wall:>10.1f}%" for s in STAGES)
    )
    print(f"{'all (Table I mix)':<50}" + "".join(f"{100 * weighted[s]:>10.1f}%" for s in STAGES))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default=",".join(DEFAULT_PLANNERS))
    ap.add_argument("--families", default=",".join(DEFAULT_FAMILIES))
    ap.add_argument("--episodes", type=int, default=3, help="episodes per cell (seeds 0..n-1)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument(
        "--report-episodes", type=int, default=1000, help="Table I episodes per cell (weights)"
    )
    ap.add_argument(
        "--cprofile", type=int, default=0, help="also print the top N functions (cumulative)"
    )
    args = ap.parse_args()
    seeds = list(range(args.first_seed, args.first_seed + args.episodes))
    planners = [p for p in args.planners.split(",") if p]
    families = [f for f in args.families.split(",") if f]
    # Warm-up: numba kernels load from their cache, torch and casadi import, outside the timing.
    for p in planners:
        profile_cell(p, families[0], [seeds[0]])
    prof = cProfile.Profile() if args.cprofile else None
    cells = []
    for fam in families:
        for p in planners:
            if prof is not None:
                prof.enable()
            cells.append(profile_cell(p, fam, seeds))
            if prof is not None:
                prof.disable()
            print(f"  {p} {fam}: {cells[-1].wall:.1f} s", flush=True)
    print_table(cells, args.report_episodes)
    if prof is not None:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(args.cprofile)


if __name__ == "__main__":
    main()
