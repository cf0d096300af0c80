"""What the ROS 2 node adds to a planning call (``make bench``; target: <= 2 ms), median and
p95, measured in the same run as the bare planning call.

For each planner, episodes of navkit's simulator are driven twice on the same scenes:

* ``bare``: ``navkit run``'s host loop; each planning call's wall time (the planner alone);
* ``node``: the simulator published as a ROS robot (scan, odometry over Fast DDS shared
  memory, one process) and the ``navkit ros`` node commanding it in lockstep; per control
  step, from publishing the scan to receiving the command, less that step's planning time:
  ``added`` = the node's message conversion, observation (costmap from the scan), follower,
  the command's publication, and both DDS hops with the executor's dispatch. ``node own`` is
  the node's part without the transport. The first step of each goal (planner and follower
  reset, the first plan) and the path message (published after the command) are reported
  apart; ``path included`` is the same steps with the path's publication left in (what a
  robot in the node's own process waits: its command callback runs after the node's).

Without the ``navkit[ros]`` extra only the node's core (observation and follower, no
messages) is measured and the ROS part is reported as skipped.
"""

from __future__ import annotations

import argparse
import math
import os
import time
import warnings

import numpy as np

from navkit.registry import follower_for, make_planner
from navkit.ros.core import NavCore, NodeConfig, Scan
from navkit.scenarios import make_scenario
from navkit.sim import Simulation, run_episode

TARGET = 2e-3
"""[s] The issue's bound on what the node adds to a planning call."""


def _stats(a: list[float] | np.ndarray) -> str:
    x = np.asarray(a) * 1e3
    if len(x) == 0:
        return "(no samples)"
    return f"median {np.median(x):6.3f} ms  p95 {np.percentile(x, 95):6.3f} ms  (n={len(x)})"


def bare(planner: str, family: str, seeds: range) -> list[float]:
    out: list[float] = []
    for seed in seeds:
        ep = run_episode(
            make_scenario(family, seed), p := make_planner(planner), follower_for(p), seed=seed
        )[0]
        out += ep.plan_latencies
    return out


def core_only(planner: str, family: str, seeds: range) -> tuple[list[float], list[float]]:
    """(added per planning step, added per control step) [s] of the ROS-free core, the first
    step of each goal (planner reset) left out."""
    plan_steps: list[float] = []
    all_steps: list[float] = []
    for seed in seeds:
        sc = make_scenario(family, seed)
        sim = Simulation(sc, seed=seed)
        core = NavCore(NodeConfig(planner=planner, trigger="scan", seed=seed))
        core.set_goal(np.array(sc.robots[0].goal))
        a = sim.laser.angles
        wb = sc.robot.wheelbase
        for k in range(round(sc.time_limit / sc.robot.dt)):
            s = sim.robots[0].state
            r = sim.scan(0).astype(np.float32)
            t0 = time.perf_counter()
            core.set_odom(s.x, s.y, s.theta, s.v, s.v * math.tan(s.delta) / wb, sim.time)
            core.set_scan(Scan(r.astype(float), a[0], a[1] - a[0], 0.0, 4.0, sim.time))
            out = core.step(sim.time)
            dt = time.perf_counter() - t0
            assert out is not None
            added = dt - out.plan_time
            if k > 0:
                all_steps.append(added)
                if out.plan_time > 0:
                    plan_steps.append(added)
            rep = sim.step([(out.v, out.delta)])
            if rep.reached[0] or rep.collision[0]:
                break
    return plan_steps, all_steps


def over_ros(planner: str, family: str, seeds: range, ctx, executor: str) -> dict[str, list[float]]:
    from navkit.ros.node import NavkitNode, make_executor
    from navkit.ros.sim_bridge import SimRobotNode, drive_lockstep

    res: dict[str, list[float]] = {
        "added_plan": [],
        "added_all": [],
        "own": [],
        "plan": [],
        "path": [],
        "with_path": [],
        "first": [],
    }
    for seed in seeds:
        sc = make_scenario(family, seed)
        nav = NavkitNode({"planner": planner, "trigger": "scan", "seed": seed}, context=ctx)
        robot = SimRobotNode(sc, seed, "twist", context=ctx)
        ex = make_executor(ctx, executor)
        ex.add_node(nav)
        ex.add_node(robot)
        try:
            r = drive_lockstep(ex, robot)
        finally:
            ex.shutdown()
            nav.core.close()
            nav.destroy_node()
            robot.destroy_node()
        timings = list(nav.timings)[: len(r.latencies)]
        for k, (lat, (own, plan, path)) in enumerate(zip(r.latencies, timings, strict=True)):
            # in one process the robot's callback runs after the node's, path message included;
            # the node publishes the path after the command, so a robot elsewhere has it by then
            added = lat - plan - path
            if k == 0:  # a new goal: planner and follower reset, first plan
                res["first"].append(added)
                continue
            res["added_all"].append(added)
            res["own"].append(own)
            if path > 0:
                res["path"].append(path)
            if plan > 0:
                res["added_plan"].append(added)
                res["with_path"].append(lat - plan)
                res["plan"].append(plan)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--planners", default="straight,pathrl,ppo")
    ap.add_argument("--family", default="static16")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--executor", choices=("events", "single"), default="events")
    args = ap.parse_args()
    seeds = range(args.seeds)
    ctx = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            import rclpy
            from rclpy.context import Context
    except ImportError:
        print("ROS part skipped: rclpy is not installed (pip install 'navkit[ros]')")
    else:
        from navkit.ros import configure_middleware

        configure_middleware("shm", int(os.environ.get("NAVKIT_BENCH_ROS_DOMAIN", "78")))
        ctx = Context()
        rclpy.init(context=ctx)
    worst = 0.0
    try:
        for planner in args.planners.split(","):
            print(
                f"== {planner} on {args.family}, seeds 0-{args.seeds - 1}"
                + (f", {args.executor} executor" if ctx is not None else "")
            )
            print(f"  bare planning call          {_stats(bare(planner, args.family, seeds))}")
            plan_steps, all_steps = core_only(planner, args.family, seeds)
            print(f"  core adds, planning steps   {_stats(plan_steps)}")
            print(f"  core adds, every step       {_stats(all_steps)}")
            if ctx is not None:
                r = over_ros(planner, args.family, seeds, ctx, args.executor)
                print(f"  node: its planning calls    {_stats(r['plan'])}")
                print(f"  node adds, planning steps   {_stats(r['added_plan'])}")
                over = int(np.sum(np.asarray(r["added_plan"]) > TARGET))
                print(f"  planning steps over 2 ms    {over} of {len(r['added_plan'])}")
                print(f"  node adds, every step       {_stats(r['added_all'])}")
                print(f"  node's own work (no DDS)    {_stats(r['own'])}")
                print(f"  path message, after the cmd {_stats(r['path'])}")
                print(f"  node adds, path included    {_stats(r['with_path'])}")
                print(f"  first step of a goal (reset) {_stats(r['first'])}")
                if r["added_plan"]:
                    worst = max(worst, float(np.percentile(r["added_plan"], 95)))
    finally:
        if ctx is not None:
            rclpy.try_shutdown(context=ctx)
    if ctx is not None:
        verdict = "within" if worst <= TARGET else "ABOVE"
        print(f"node adds to a planning call: worst p95 {worst * 1e3:.3f} ms, {verdict} 2 ms")


if __name__ == "__main__":
    main()
