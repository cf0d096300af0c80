"""Global routes and sub-goals (:mod:`navkit.routes`), and the guarantee that scenes without a
map or a route behave exactly as before routes existed.

The fingerprints below were computed from the code before maps and routes were added: for each
episode, a hash of the ``states`` array rounded to 1e-9 and the metrics. Any change in how an
existing scene is simulated, sensed or planned shows up here.
"""

from __future__ import annotations

import hashlib
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from navkit.config import ConfigError
from navkit.maps import FREE, OCCUPIED, OccupancyMap, load_map, save_map
from navkit.metrics import episode_metrics
from navkit.registry import follower_for, make_planner
from navkit.routes import NO_ROUTE_STATUS, SubgoalTracker, clearance_grid, plan_route
from navkit.scenarios import load_scenario, make_scenario
from navkit.sim import Outcome, Simulation, run_episode

_KEYS = ("outcome", "n_collisions", "length", "time", "curvature", "delta_theta", "min_clearance")

#: "family/planner/seed" -> per robot [states hash, *metrics of _KEYS].
FINGERPRINTS: dict[str, list[list[object]]] = {
    "static16/straight/0": [
        ["de976bb1553b25fe", "collision_static", 1.0, 1.17, 2.2, 0.375638329, 0.044839078, 0.0]
    ],
    "static16/straight/1": [
        ["6be044d571481770", "collision_static", 1.0, 1.65, 3.0, 0.017430599, 0.00412247, 0.0]
    ],
    "static16/straight/2": [
        ["f87dcbd5d5cf9d6d", "collision_static", 1.0, 0.69, 1.4, 0.428333732, 0.057395493, 0.0]
    ],
    "static16/teb/0": [
        [
            "45f020300936a50a",
            "success",
            0.0,
            5.197923193,
            9.0,
            0.153535267,
            0.010011622,
            0.059715757,
        ]
    ],
    "static16/teb/1": [
        [
            "8a7fe1af25db3f75",
            "success",
            0.0,
            6.025585781,
            10.4,
            0.37853844,
            0.024542946,
            0.062194124,
        ]
    ],
    "static16/teb/2": [
        [
            "eee2dfe7796a33ed",
            "success",
            0.0,
            6.507123849,
            11.2,
            0.495161878,
            0.027138683,
            0.043572301,
        ]
    ],
    "dyn4x4/straight/0": [
        ["75aa45a63f58c2e9", "collision_static", 1.0, 2.37, 4.2, 0.014717262, 0.003556773, 0.0]
    ],
    "dyn4x4/straight/1": [
        [
            "6044e325e899db45",
            "collision_static",
            1.0,
            1.469358745,
            2.7,
            0.72352406,
            0.057087338,
            0.0,
        ]
    ],
    "dyn4x4/straight/2": [
        ["8ce51b457245cf7f", "success", 0.0, 4.77, 8.2, 0.096103604, 0.012130291, 0.071789904]
    ],
    "agents8/straight/0": [
        ["40265f2a8b683ebe", "collision_static", 1.0, 0.87, 1.7, 0.0, 0.0, 0.0],
        ["47d07558d598a877", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["2b8eacb80faa03fa", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["b4f1dde26d4218d7", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["019a36a3a6fade9e", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["6ce2d3e8737573df", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["9abbc790490f962f", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["46a7f588245f9039", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
    ],
    "agents8/straight/1": [
        ["34f5cc9fe4a1e038", "collision_robot", 1.0, 2.01, 3.6, 0.0, 0.0, 0.0],
        ["9d8ac917aca576ba", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["2107dfe486c8b744", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["033a2d2c4eb7ea3d", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["d3ea189c12502bc6", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["7c44a19b32ba8098", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["8dd2cb752834b3c9", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["f904ba83a1f82cbb", "collision_robot", 1.0, 2.01, 3.6, 0.0, 0.0, 0.0],
    ],
    "agents8/straight/2": [
        ["2a4c853c1c70f01e", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["5ed8153fa300398d", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["02d763496d94930f", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["990752b01b2cc2a5", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["642fe9d464a4478d", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["a2553862a01e0ff5", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["a4cf0bf5c091f849", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["af28b9e88e0fd8eb", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
    ],
    "static16/pathrl/0": [
        [
            "c96e3ff61c6f210a",
            "success",
            0.0,
            6.78515384,
            11.6,
            0.551281122,
            0.044144688,
            0.127945374,
        ]
    ],
    "static16/ompl/0": [
        [
            "ae4f49cf4c8df464",
            "timeout",
            0.0,
            5.123173582,
            10.0,
            0.233014447,
            0.013172959,
            0.107653574,
        ]
    ],
    "dyn4x4/teb/0": [
        [
            "65a69cf169879616",
            "success",
            0.0,
            4.143523904,
            9.1,
            0.380595846,
            0.029994801,
            0.060045867,
        ]
    ],
}
_MAX_STEPS = {"straight": 200, "teb": 120, "pathrl": 150, "ompl": 100}
#: the planner settings the fingerprints were computed with: TEB's defaults of that code, and
#: a shipped PathRL model that is not retrained (its row was recorded after routes existed,
#: on an AVX2 CPU: a policy's float sums differ in the last bits across SIMD widths, so it
#: is compared to 1e-6, not by the states hash; every other planner is bit-exact)
_SPEC = {
    "teb": "teb:n_intervals=30,warm_mu_init=0.001",
    "pathrl": "pathrl:checkpoint=second-difference",
}
_MAX_STEPS_OF = {"agents8/straight": 150, "dyn4x4/teb": 100}


def _fingerprint(family: str, planner: str, seed: int) -> list[list[object]]:
    steps = _MAX_STEPS_OF.get(f"{family}/{planner}", _MAX_STEPS[planner])
    sc = make_scenario(family, seed)
    eps = run_episode(
        sc,
        p := make_planner(_SPEC.get(planner, planner)),
        follower_for(p),
        seed=seed,
        max_steps=steps,
        record_scene=False,
    )
    rows: list[list[object]] = []
    for ep in eps:
        m = episode_metrics(ep)
        h = hashlib.sha256(np.round(ep.states, 9).tobytes()).hexdigest()[:16]
        rows.append([h] + [m[k] if isinstance(m[k], str) else round(float(m[k]), 9) for k in _KEYS])
    return rows


_FAST = [k for k in FINGERPRINTS if "/straight/" in k or k == "static16/teb/0"]
_SLOW = [k for k in FINGERPRINTS if k not in _FAST]


def _check(key: str) -> None:
    family, planner, seed = key.split("/")
    got, want = _fingerprint(family, planner, int(seed)), FINGERPRINTS[key]
    if planner != "pathrl":
        assert got == want
        return
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert g[1] == w[1] and g[2:] == pytest.approx(w[2:], abs=1e-6)


@pytest.mark.parametrize("key", _FAST)
def test_existing_scenes_unchanged(key: str) -> None:
    _check(key)


@pytest.mark.slow
@pytest.mark.parametrize("key", _SLOW)
def test_existing_scenes_unchanged_all(key: str) -> None:
    _check(key)


# ---------------------------------------------------------------------------------------
# Global planner and sub-goal rule
# ---------------------------------------------------------------------------------------


def _corridor_scene(tmp_path: Path, goal: tuple[float, float, float] = (1.0, 4.0, math.pi)) -> Path:
    """An L-shaped free region in a 5 m x 5 m map: a corridor along y = 1 m and one up x = 4 m."""
    cells = np.full((100, 100), OCCUPIED, dtype=np.uint8)
    cells[5:95, 5:35] = FREE  # bottom corridor, y 0.25-1.75 m
    cells[65:95, 5:95] = FREE  # right corridor, x 3.25-4.75 m
    cells[5:95, 65:95] = FREE  # top corridor, y 3.25-4.75 m
    save_map(OccupancyMap(cells, 0.05), tmp_path / "l.yaml")
    data = {
        "map": "l.yaml",
        "robots": [{"start": [1.0, 1.0, 0.0], "goal": list(goal)}],
        "route": "auto",
    }
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(data))
    return tmp_path / "s.yaml"


def test_astar_cost_equals_dijkstra() -> None:
    """The A* cell path's cost equals the shortest-path cost of scipy's Dijkstra on the same
    8-connected graph (the heuristic is admissible)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from navkit.routes import _astar

    rng = np.random.default_rng(0)
    nx, ny, h, infl, pref, w = 30, 25, 0.1, 0.2, 0.6, 2.0
    dist = rng.uniform(0.0, 1.0, size=(nx, ny))
    dist[rng.uniform(size=(nx, ny)) < 0.25] = 0.0
    dist[0, 0] = dist[-1, -1] = 1.0

    def step_cost(d: float, diag: bool) -> float:
        pen = min(max(1.0 - (d - infl) / (pref - infl), 0.0), 1.0)
        return (math.sqrt(2.0) if diag else 1.0) * h * (1.0 + w * pen)

    rows, cols, vals = [], [], []
    for i in range(nx):
        for j in range(ny):
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    a, b = i + di, j + dj
                    if (di or dj) and 0 <= a < nx and 0 <= b < ny and dist[a, b] >= infl:
                        rows.append(i * ny + j)
                        cols.append(a * ny + b)
                        vals.append(step_cost(dist[a, b], bool(di and dj)))
    graph = coo_matrix((vals, (rows, cols)), shape=(nx * ny, nx * ny)).tocsr()
    best = dijkstra(graph, indices=0)[nx * ny - 1]
    path = _astar(dist, 0, 0, nx - 1, ny - 1, h, infl, pref, w, 0.0)
    if not np.isfinite(best):
        assert len(path) == 0
        return
    cost = sum(
        step_cost(dist[b[0], b[1]], bool(abs(b - a).sum() == 2))
        for a, b in itertools.pairwise(path)
    )
    assert cost == pytest.approx(best, rel=1e-9)


def test_route_keeps_clear_of_walls_and_ends_at_the_goal(tmp_path: Path) -> None:
    sc = load_scenario(_corridor_scene(tmp_path))
    grid = sc.occupancy_map()
    cg = clearance_grid(sc, grid, sc.route_config)
    start, goal = np.array(sc.robots[0].start), np.array(sc.robots[0].goal)
    route = plan_route(cg, start, goal, sc.route_config)
    assert route is not None
    np.testing.assert_allclose(route.poses[0, :2], start[:2])
    np.testing.assert_allclose(route.poses[-1], goal)
    # Around the L: at least the Manhattan-like detour, at most a generous bound.
    assert 3.0 + 3.0 + 3.0 - 1.0 < route.length < 12.0
    for a, b in zip(route.poses[:-1], route.poses[1:], strict=True):
        assert cg.segment_clearance(a, b) >= sc.route_config.inflation - 1e-9 or (
            min(np.hypot(*(a[:2] - start[:2])), np.hypot(*(b[:2] - goal[:2]))) < 0.6
        )


def test_subgoal_rule(tmp_path: Path) -> None:
    sc = load_scenario(_corridor_scene(tmp_path))
    cfg = sc.route_config
    cg = clearance_grid(sc, sc.occupancy_map(), cfg)
    goal = np.array(sc.robots[0].goal)
    route = plan_route(cg, np.array(sc.robots[0].start), goal, cfg)
    assert route is not None
    tr = SubgoalTracker(cg, goal, cfg, route)
    # At the start the sub-goal is the route's point one look-ahead ahead (it is in sight).
    sg = tr.subgoal(1.0, 1.0, 0.0)
    np.testing.assert_allclose(sg, route.point_at(cfg.lookahead), atol=1e-9)
    # Near the corner the look-ahead point is round it: the sub-goal is pulled back into sight.
    for x in np.arange(1.0, 4.01, 0.1):
        sg = tr.subgoal(float(x), 1.0, 0.0)
        assert cg.segment_clearance(np.array((x, 1.0)), sg) >= cfg.sight_clearance
        # at most a look-ahead along the route from the robot's projection (chord <= arc)
        proj = route.point_at(route.progress)
        assert 0.0 < np.hypot(sg[0] - proj[0], sg[1] - proj[1]) <= cfg.lookahead + 1e-6
    # The end of the route is the goal pose itself.
    assert np.array_equal(tr.subgoal(1.5, 4.0, 0.0), goal)


def test_off_route_replans_from_the_robot(tmp_path: Path) -> None:
    sc = load_scenario(_corridor_scene(tmp_path))
    cfg = sc.route_config
    cg = clearance_grid(sc, sc.occupancy_map(), cfg)
    goal = np.array(sc.robots[0].goal)
    route = plan_route(cg, np.array(sc.robots[0].start), goal, cfg)
    tr = SubgoalTracker(cg, goal, cfg, route)
    tr.subgoal(1.0, 1.0, 0.0)
    tr.subgoal(4.0, 2.5, 5.0)  # far from the route's progress point: blocked
    assert tr.statuses.get("route_replan") == 1
    assert tr.route is not None and np.hypot(*(tr.route.poses[0, :2] - (4.0, 2.5))) < 1e-9
    tr.subgoal(1.0, 4.0, 5.1)  # blocked again, but within replan_period: no re-plan
    assert tr.statuses.get("route_replan") == 1


def test_no_route_is_an_outcome_not_a_crash(tmp_path: Path) -> None:
    # A goal in a walled-off pocket of the bottom corridor.
    p = _corridor_scene(tmp_path, goal=(2.0, 1.0, 0.0))
    grid = load_map(tmp_path / "l.yaml")
    cells = grid.cells.copy()
    cells[30:32, :] = OCCUPIED  # wall across the bottom corridor at x = 1.5 m
    save_map(OccupancyMap(cells, 0.05), tmp_path / "l.yaml")
    sc = load_scenario(p)
    ep = run_episode(sc, p := make_planner("straight"), follower_for(p), record_scene=False)[0]
    assert ep.outcome is Outcome.NO_ROUTE
    assert ep.plan_statuses == {NO_ROUTE_STATUS: 1}
    assert ep.error is None  # a result the harness stores, not an error row it reruns
    assert len(ep.commands) == 0


def test_planner_gets_the_subgoal_and_success_is_the_goal(tmp_path: Path) -> None:
    sc = load_scenario(_corridor_scene(tmp_path))
    sim = Simulation(sc)
    obs = sim.observe(0)
    assert obs.route is not None
    assert not np.allclose(obs.goal, sc.robots[0].goal)
    st = sim.robots[0].state
    c, s = math.cos(st.theta), math.sin(st.theta)
    dx, dy = obs.goal[0] - st.x, obs.goal[1] - st.y
    np.testing.assert_allclose(obs.relative_goal[:2], [c * dx + s * dy, -s * dx + c * dy])
    np.testing.assert_allclose(sim.goals[0], sc.robots[0].goal)
    assert Simulation(sc, route="none").observe(0).route is None


def test_explicit_waypoints(tmp_path: Path) -> None:
    p = _corridor_scene(tmp_path)
    data = yaml.safe_load(p.read_text())
    data["route"] = [[4.0, 1.0], [4.0, 4.0]]
    p.write_text(yaml.safe_dump(data))
    sc = load_scenario(p)
    sim = Simulation(sc)
    tr = sim.trackers[0]
    assert tr is not None and tr.route is not None
    np.testing.assert_allclose(tr.route.poses[:, :2], [[1, 1], [4, 1], [4, 4], [1, 4]])
    data["robots"].append({"start": [1.0, 4.0, 0.0], "goal": [2.0, 4.0, 0.0]})
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="explicit waypoints need a one-robot scene"):
        load_scenario(p)
    data["route"] = "sometimes"
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="route: must be one of"):
        load_scenario(p)


def test_a_route_takes_the_straight_planner_through_a_building() -> None:
    sc = make_scenario("hall", 0)
    routed = run_episode(sc, p := make_planner("straight"), follower_for(p), record_scene=False)[0]
    assert routed.outcome is Outcome.SUCCESS
    assert routed.route is not None
    plain = run_episode(
        sc, p := make_planner("straight"), follower_for(p), record_scene=False, route="none"
    )[0]
    assert plain.outcome is Outcome.COLLISION_STATIC and plain.route is None


def test_route_option_is_part_of_the_scene_identity() -> None:
    from navkit.evaluation.compare_cli import RoutedRunner
    from navkit.evaluation.manifest import scene_hash
    from navkit.evaluation.store import RunKey

    # The hall family is routed: --route auto is the same scene, --route none another.
    assert RoutedRunner(route="auto").scene_hash("hall") == scene_hash("hall")
    assert RoutedRunner(route="none").scene_hash("hall") != scene_hash("hall")
    assert RoutedRunner(route="none").scene_hash("static16") == scene_hash("static16")
    assert RoutedRunner(route="auto").scene_hash("static16") != scene_hash("static16")
    key = RunKey(planner="straight", follower="pure_pursuit", scenario="hall", seed=0, episode=0)
    assert RoutedRunner(route="auto").run(key)[0].outcome == "success"
    assert RoutedRunner(route="none").run(key)[0].outcome == "collision_static"


def test_cli_route_option_and_bad_map(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from navkit.cli import main

    assert main(["run", "--planner", "straight", "--scenario", "hall", "--route", "none"]) == 0
    out = capsys.readouterr().out
    assert "route none" in out and "collision_static" in out
    p = _corridor_scene(tmp_path)
    (tmp_path / "l.yaml").write_text("image: l.pgm\nresolution: -1\norigin: [0, 0, 0]\n")
    assert main(["run", "--planner", "straight", "--scenario", str(p)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "resolution: must be positive" in err[0]
