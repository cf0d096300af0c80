"""Occupancy-grid maps and global routes (``make bench``): median and p95, one process.

* the laser (``Simulation.scan``) per step on static16 scenes (the baseline) and on a
  1000 x 1000-cell map (50 m x 50 m at 0.05 m: rooms, doors and clutter), interleaved pose
  by pose in the same run; and the grid march the map laser falls back to where more than
  48 of the map's boxes are in range;
* the footprint clearance (``World.static_clearance``) on both;
* the global route (:func:`navkit.routes.plan_route`) between far-apart free points of the
  1000 x 1000 map, and the one-time costs per map (loading the image, the clearance grid
  the route planner searches, the box decomposition planners see).

Targets: the map laser within 2x of the static16 laser; a route <= 100 ms.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from navkit.maps import FREE, OCCUPIED, OccupancyMap, load_map, save_map
from navkit.routes import clearance_grid, plan_route
from navkit.scenarios import load_scenario, make_scenario
from navkit.sim import Simulation


def _stats(samples: list[float], unit: float = 1e6, name: str = "us") -> str:
    a = np.array(samples) * unit
    return (
        f"median {np.median(a):8.1f} {name}  p95 {np.percentile(a, 95):8.1f} {name}  (n={len(a)})"
    )


def building(n: int = 1000, seed: int = 0) -> OccupancyMap:
    """A ``n`` x ``n`` map of 0.05 m cells: a grid of 5 m rooms with 1 m doors, 300 random
    0.4 m blocks, an outer wall."""
    rng = np.random.default_rng(seed)
    cells = np.full((n, n), FREE, dtype=np.uint8)
    cells[:4, :] = cells[-4:, :] = cells[:, :4] = cells[:, -4:] = OCCUPIED
    for k in range(100, n, 100):
        cells[k : k + 4, :] = OCCUPIED
        cells[:, k : k + 4] = OCCUPIED
        for d in range(50, n, 100):
            cells[k : k + 4, d - 10 : d + 10] = FREE
            cells[d - 10 : d + 10, k : k + 4] = FREE
    for _ in range(300):
        x, y = rng.integers(8, n - 16, 2)
        cells[x : x + 8, y : y + 8] = OCCUPIED
    return OccupancyMap(cells, 0.05)


def _free_poses(sim: Simulation, k: int, rng: np.random.Generator) -> list[tuple[float, ...]]:
    w, h = sim.world.width, sim.world.height
    out: list[tuple[float, ...]] = []
    while len(out) < k:
        x, y, th = rng.uniform(0.5, w - 0.5), rng.uniform(0.5, h - 0.5), rng.uniform(-3, 3)
        box = np.array([x, y, 0.3, 0.2, th])
        if sim.world.static_clearance(box) > 0.1:
            out.append((x, y, th))
    return out


def _place(sim: Simulation, pose: tuple[float, ...]) -> np.ndarray:
    """Put robot 0's footprint centre at ``pose``; returns its footprint box."""
    x, y, th = pose
    st = sim.robots[0].state
    off = sim.robot_config.center_offset
    st.x, st.y, st.theta = x - off * math.cos(th), y - off * math.sin(th), th
    return np.array([x, y, 0.3, 0.2, th])


def _time_pair(
    sims: list[Simulation], poses: list[list[tuple[float, ...]]], rounds: int
) -> tuple[list[list[float]], list[list[float]]]:
    """Scan and clearance times [s] in each world, interleaved pose by pose, so that the load
    of a shared machine weighs on every world alike."""
    scans: list[list[float]] = [[] for _ in sims]
    clears: list[list[float]] = [[] for _ in sims]
    for k in range(rounds):
        for w, sim in enumerate(sims):
            box = _place(sim, poses[w][k % len(poses[w])])
            t0 = time.perf_counter()
            sim.scan(0)
            scans[w].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sim.world.static_clearance(box)
            clears[w].append(time.perf_counter() - t0)
    return scans, clears


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=2000, help="laser poses per world")
    ap.add_argument("--routes", type=int, default=30, help="global routes on the big map")
    args = ap.parse_args()
    rng = np.random.default_rng(0)

    # Baseline: static16 scenes (10 seeds) and the big map, timed in the same loop.
    base_sims = [Simulation(make_scenario("static16", seed), seed=seed) for seed in range(10)]
    base_poses = [_free_poses(s, max(args.poses // 10, 1), rng) for s in base_sims]
    with tempfile.TemporaryDirectory() as tmp:
        grid = building()
        yaml_path = save_map(grid, Path(tmp) / "big.yaml")
        t0 = time.perf_counter()
        loaded = load_map(yaml_path)
        t_load = time.perf_counter() - t0
        t0 = time.perf_counter()
        _ = loaded.distance, loaded.runs
        t_edt = time.perf_counter() - t0
        t0 = time.perf_counter()
        n_rects = len(loaded.rects)
        t_rects = time.perf_counter() - t0
        scene = Path(tmp) / "scene.yaml"
        scene.write_text(
            f"map: {yaml_path}\nrobots:\n  - start: [2.0, 2.0, 0.0]\n    goal: [48.0, 48.0, 0.0]\n"
        )
        sc = load_scenario(scene)
        sim = Simulation(sc)
        poses = _free_poses(sim, args.poses, rng)
        base_scan: list[float] = []
        base_clear: list[float] = []
        map_scan: list[float] = []
        map_clear: list[float] = []
        per = max(args.poses // 10, 1)
        _time_pair([base_sims[0], sim], [base_poses[0], poses], 20)  # compile / warm
        for seed in range(10):
            chunk = poses[seed * per : (seed + 1) * per] or poses
            (a, m), (b, n) = _time_pair([base_sims[seed], sim], [base_poses[seed], chunk], per)
            base_scan += a
            map_scan += m
            base_clear += b
            map_clear += n

        # The grid march alone (what a map with more than RectIndex.MAX_GATHERED boxes in
        # range uses), on the same poses.
        from navkit._kernels import grid_laser_scan

        g = sim.world.grid
        assert g is not None
        ca, sa = sim.laser.cos_angles, sim.laser.sin_angles
        grid_march: list[float] = []
        for x, y, th in poses:
            t0 = time.perf_counter()
            grid_laser_scan(x, y, th, ca, sa, g.runs, g.resolution, sim.sensor.max_range)
            grid_march.append(time.perf_counter() - t0)

        cfg = sc.route_config
        t0 = time.perf_counter()
        cg = clearance_grid(sc, sim.world.grid, cfg)
        t_cg = time.perf_counter() - t0
        ends = _free_poses(sim, 4 * args.routes, rng)
        plan_route(cg, np.array(ends[0]), np.array(ends[1]), cfg)  # compile
        routes: list[float] = []
        lengths: list[float] = []
        k = 0
        while len(routes) < args.routes and k + 1 < len(ends):
            pa, pb = np.array(ends[k]), np.array(ends[k + 1])
            k += 2
            if math.hypot(*(pa[:2] - pb[:2])) < 25.0:
                continue
            t0 = time.perf_counter()
            r = plan_route(cg, pa, pb, cfg)
            routes.append(time.perf_counter() - t0)
            lengths.append(r.length if r is not None else math.nan)

    ms, bs = float(np.median(map_scan)), float(np.median(base_scan))
    print("laser per step (Simulation.scan, 180 beams, 4 m):")
    print(f"  static16 scenes        {_stats(base_scan)}")
    print(f"  1000 x 1000 map        {_stats(map_scan)}")
    print(f"  ratio of medians       {ms / bs:.2f} (target <= 2)")
    print(f"  grid march (fallback)  {_stats(grid_march)}")
    print("footprint clearance per step (World.static_clearance):")
    print(f"  static16 scenes        {_stats(base_clear)}")
    print(f"  1000 x 1000 map        {_stats(map_clear)}")
    print(f"global route on the 1000 x 1000 map (start-goal >= 25 m, {cg.nx} x {cg.ny} cells):")
    print(f"  plan_route             {_stats(routes, 1e3, 'ms')} (target <= 100 ms)")
    print(f"  route length           median {np.nanmedian(lengths):.1f} m")
    print("one-time costs of the 1000 x 1000 map:")
    print(f"  load (PGM, classify)   {t_load * 1e3:8.1f} ms")
    print(f"  distance transforms    {t_edt * 1e3:8.1f} ms")
    print(f"  boxes for planners     {t_rects * 1e3:8.1f} ms ({n_rects} boxes)")
    print(f"  route clearance grid   {t_cg * 1e3:8.1f} ms")


if __name__ == "__main__":
    main()
