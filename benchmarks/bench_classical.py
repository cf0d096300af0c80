"""Benchmark the classical comparators: TEB, MPC, OMPL (and pure pursuit for reference).

Usage::

    .venv/bin/python benchmarks/bench_classical.py [--what teb,mpc,ompl,pp,grid]
        [--episodes 4] [--problems 100] [--calls 300]

Prints median and p95 of per-call wall time [ms] (plus the machine's load average, since the
machine is shared and timings are noisy):

* ``teb``: solve time per cycle of the TEB-like optimiser in closed loop on static-16 seeds
  (``--episodes``), fatrop vs IPOPT, warm (shifted previous band) vs cold (straight-line
  guess from the same states, one candidate), plus iterations, and the whole ``plan()``
  call (route, slots, checks included); the infeasible case of ``tests/test_teb.py``.
* ``mpc``: MPC follower ``command()`` time tracking a circle and a lane change, per solver.
* ``ompl``: time to the first solution per OMPL planner on ``--problems`` static-16
  problems (Dubins; BIT* also with Reeds-Shepp), success rate, and path length after the
  default improvement phase.
* ``pp``: pure pursuit ``command()`` time; ``grid``: one validity-checker call.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from typing import Any

import numpy as np


def _stats(ts: list[float] | np.ndarray, scale: float = 1e3) -> str:
    a = np.asarray(ts, dtype=float) * scale
    if len(a) == 0:
        return "n=0"
    return f"median {np.median(a):8.3f}  p95 {np.percentile(a, 95):8.3f}  (n={len(a)})"


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"load average {a:.2f} {b:.2f} {c:.2f}"


def bench_teb(episodes: int) -> None:
    from navkit.planners.teb import TebPlanner

    from navkit.planning import PlannerContext
    from navkit.scenarios import make_scenario
    from navkit.sim import Simulation

    for solver in ("fatrop", "ipopt"):
        planner = TebPlanner(solver=solver)
        cold_planner = TebPlanner(solver=solver, homotopy=False, route="straight")
        sc0 = make_scenario("static16", 0)
        t0 = time.perf_counter()
        planner.reset(PlannerContext(sc0, sc0.robot, 0, 0))  # the OCP build
        build = time.perf_counter() - t0
        warm: list[float] = []
        warm_it: list[int] = []
        cold: list[float] = []
        cold_it: list[int] = []
        plan_t: list[float] = []
        statuses: dict[str, int] = {}
        states = []
        successes = 0
        for seed in range(episodes):
            sc = make_scenario("static16", seed)
            planner.reset(PlannerContext(sc, sc.robot, 0, seed))
            sim = Simulation(sc, seed=seed)
            for step in range(int(sc.time_limit / sc.robot.dt)):
                obs = sim.observe(0)
                res = planner.plan(obs)
                statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
                if step > 0:
                    plan_t.append(res.latency)
                if res.info.get("warm") and res.status.value == "ok":
                    warm.append(res.info["solve_time"])
                    warm_it.append(res.info["iterations"])
                if step % 3 == 0:
                    states.append((sc, obs))
                assert res.plan is not None
                rep = sim.step([(res.plan.v, res.plan.delta)])
                if rep.collision[0]:
                    break
                if rep.reached[0]:
                    successes += 1
                    break
        for sc, obs in states[:300]:
            cold_planner.reset(PlannerContext(sc, sc.robot, 0, 0))
            res = cold_planner.plan(obs)
            if res.status.value == "ok":
                cold.append(res.info["solve_time"])
                cold_it.append(res.info["iterations"])
        print(
            f"TEB {solver}: OCP build {build:.2f} s, episodes {successes}/"
            f"{episodes} reached, statuses {statuses}"
        )
        print(
            f"  warm solve [ms]      {_stats(warm)}   iterations median "
            f"{np.median(warm_it):.0f} p95 {np.percentile(warm_it, 95):.0f}"
        )
        print(
            f"  cold solve [ms]      {_stats(cold)}   iterations median "
            f"{np.median(cold_it) if cold_it else float('nan'):.0f}"
        )
        print(f"  plan() call [ms]     {_stats(plan_t)}")
    # The infeasible case (tests/test_teb.py): full speed 3 cm before a wall.
    from navkit.scenarios import RobotSpec, Scenario

    sc = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (4.0, 5.0, 0.0)),),
        rects=((1.0 + 0.25 + 0.03 + 0.1, 5.0, 0.2, 1.5, 0.0),),
    )
    p = TebPlanner(route="straight")
    lat, sts = [], set()
    for _ in range(20):
        p.reset(PlannerContext(sc, sc.robot, 0, 0))
        obs = Simulation(sc, seed=0).observe(0)
        obs.state.v = 0.6
        r = p.plan(obs)
        lat.append(r.latency)
        sts.add(r.status.value)
    print(f"TEB fatrop infeasible start [ms] {_stats(lat)}  statuses {sorted(sts)}")


def _mpc_paths() -> dict[str, np.ndarray]:
    a = np.linspace(0.0, 2 * math.pi, 400)
    circle = np.column_stack((np.sin(a), 1.0 - np.cos(a), a))
    x = np.linspace(0.0, 6.0, 241)
    y = np.where(x < 2.0, 0.0, np.where(x > 3.5, 0.5, 0.25 * (1 - np.cos(math.pi * (x - 2) / 1.5))))
    lane = np.column_stack((x, y, np.arctan2(np.gradient(y), np.gradient(x))))
    return {"circle": circle, "lane_change": lane}


def bench_mpc(calls: int) -> None:
    from navkit.followers.mpc import MpcFollower
    from navkit.paths import TrackedPath
    from navkit.planning import PathPlan
    from navkit.robot import AckermannRobot, RobotConfig, RobotState

    rc = RobotConfig()
    for solver in ("fatrop", "sqp", "ipopt"):
        for horizon in (15, 20):
            f = MpcFollower(solver=solver, horizon=horizon)
            t0 = time.perf_counter()
            f.reset(rc)
            build = time.perf_counter() - t0
            ts, solve_t, its = [], [], []
            n = 0
            while n < calls:
                for _name, poses in _mpc_paths().items():
                    tp = TrackedPath(PathPlan(poses))
                    f.new_path(tp)
                    robot = AckermannRobot(rc, RobotState(0.0, 0.0, 0.0))
                    for _ in range(120):
                        tp.update(robot.state.x, robot.state.y)
                        t = time.perf_counter()
                        c = f.command(robot.state, tp, True)
                        ts.append(time.perf_counter() - t)
                        solve_t.append(f.last_info.get("wall_time", math.nan))
                        its.append(f.last_info.get("iter_count", -1))
                        n += 1
                        if c.done:
                            break
                        robot.step(c.v, c.delta)
            print(
                f"MPC {solver:6s} N={horizon}: build {build:.2f} s; command() [ms] {_stats(ts)};"
                f" solver [ms] {_stats(solve_t)}; iterations median {np.median(its):.0f};"
                f" failures {f.stats['failures']}/{f.stats['solves']}"
            )


def bench_ompl(problems: int) -> None:
    from navkit.planners.global_route import FootprintGrid, footprint_discs
    from navkit.planners.ompl_planner import OmplConfig, planning_radius, solve

    from navkit.robot import RobotConfig
    from navkit.scenarios import make_scenario

    rc = RobotConfig()
    scenes = [make_scenario("static16", s) for s in range(problems)]
    offs, r = footprint_discs(rc, 3)
    t0 = time.perf_counter()
    grids = [
        FootprintGrid((0.0, 0.0, *sc.arena), sc.circles_array, sc.rects_array, offs, r, 0.05)
        for sc in scenes
    ]
    print(f"OMPL footprint grid build: {(time.perf_counter() - t0) / problems * 1e3:.1f} ms/map")
    variants: list[tuple[str, str]] = [
        ("rrtstar", "dubins"),
        ("informed_rrtstar", "dubins"),
        ("bitstar", "dubins"),
        ("bitstar", "reeds_shepp"),
    ]
    for planner, space in variants:
        first, ok, lengths, totals = [], 0, [], []
        cfg0 = OmplConfig(planner=planner, space=space, improve_iterations=0)
        cfg1 = OmplConfig(planner=planner, space=space)
        radius = planning_radius(cfg0, rc)
        for seed, (sc, g) in enumerate(zip(scenes, grids, strict=True)):
            s, goal = np.array(sc.robots[0].start), np.array(sc.robots[0].goal)
            res = solve(g, s, goal[:2], radius, cfg0, seed)
            if res.poses is not None:
                ok += 1
                first.append(res.info["first_solution_time"])
            res1 = solve(g, s, goal[:2], radius, cfg1, seed)
            if res1.poses is not None:
                lengths.append(res1.info["length"] / math.hypot(*(goal[:2] - s[:2])))
                totals.append(res1.info["total_time"])
        print(
            f"OMPL {planner:16s} {space:11s}: solved {ok}/{problems}; first solution [ms] "
            f"{_stats(first)}"
        )
        print(
            f"     with {cfg1.improve_iterations} improvement polls: plan [ms] {_stats(totals)};"
            f" length / straight-line distance median {np.median(lengths):.3f}"
        )


def bench_pp(calls: int) -> None:
    from navkit.followers.pure_pursuit import PurePursuit
    from navkit.paths import TrackedPath
    from navkit.planning import PathPlan
    from navkit.robot import AckermannRobot, RobotConfig, RobotState

    rc = RobotConfig()
    f = PurePursuit()
    f.reset(rc)
    ts: list[float] = []
    while len(ts) < calls:
        for poses in _mpc_paths().values():
            tp = TrackedPath(PathPlan(poses))
            robot = AckermannRobot(rc, RobotState(0.0, 0.0, 0.0))
            for _ in range(120):
                tp.update(robot.state.x, robot.state.y)
                t = time.perf_counter()
                c = f.command(robot.state, tp, True)
                ts.append(time.perf_counter() - t)
                if c.done:
                    break
                robot.step(c.v, c.delta)
    print(f"pure pursuit command() [us] {_stats(ts, 1e6)}")


def bench_grid(calls: int) -> None:
    from navkit.planners.global_route import FootprintGrid, footprint_discs
    from ompl import base as ob

    from navkit.robot import RobotConfig
    from navkit.scenarios import make_scenario

    rc = RobotConfig()
    sc = make_scenario("static16", 0)
    offs, r = footprint_discs(rc, 3)
    g = FootprintGrid((0.0, 0.0, *sc.arena), sc.circles_array, sc.rects_array, offs, r, 0.05)
    chk = g.checker([(1.0, 1.0), (9.0, 9.0)], 0.3)
    space = ob.DubinsStateSpace(0.3)
    rng = np.random.default_rng(0)
    states: list[Any] = []
    for p in rng.uniform((0, 0, -3.1), (10, 10, 3.1), (1000, 3)):
        st = space.allocState()
        st.setX(float(p[0]))
        st.setY(float(p[1]))
        st.setYaw(float(p[2]))
        states.append(st)
    per = []
    for _ in range(max(calls // 10, 20)):
        t = time.perf_counter()
        for st in states:
            chk(st)
        per.append((time.perf_counter() - t) / len(states))
    print(f"validity checker call [us] {_stats(per, 1e6)} (batches of {len(states)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--what", default="teb,mpc,ompl,pp,grid")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--calls", type=int, default=300)
    args = ap.parse_args()
    print(_load())
    what = set(args.what.split(","))
    if "grid" in what:
        bench_grid(args.calls)
    if "pp" in what:
        bench_pp(args.calls)
    if "mpc" in what:
        bench_mpc(args.calls)
    if "ompl" in what:
        bench_ompl(args.problems)
    if "teb" in what:
        bench_teb(args.episodes)
    print(_load())


if __name__ == "__main__":
    main()
