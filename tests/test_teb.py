"""TEB-like optimiser: band feasibility on fixed scenes, warm starts, failures, closed loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from navkit.planners.teb import TebPathPlanner, TebPlanner

from navkit.config import ConfigError
from navkit.geometry import box_clearance
from navkit.planning import (
    AgentObservation,
    CommandPlan,
    PathPlan,
    PlannerContext,
    PlanStatus,
)
from navkit.robot import AckermannRobot, RobotState, footprint_box, integrate
from navkit.scenarios import RobotSpec, Scenario, make_scenario
from navkit.sim import Simulation, run_episode

pytest.importorskip("casadi")

OBSTACLE_SCENE = Scenario(
    robots=(RobotSpec((1.0, 5.0, 0.0), (4.0, 5.0, 0.0)),), circles=((2.5, 5.05, 0.3),)
)


@pytest.fixture(scope="module")
def teb() -> TebPlanner:
    """One planner (one OCP build) for the module; each test resets it."""
    return TebPlanner(route="straight", lookahead=5.0)


@pytest.fixture(scope="module")
def teb_default() -> TebPlanner:
    """The default configuration (OMPL route), built once."""
    return TebPlanner()


def _first_band(planner: TebPlanner, sc: Scenario, v0: float = 0.0):
    planner.reset(PlannerContext(sc, sc.robot, 0, 0))
    obs = Simulation(sc, seed=0).observe(0)
    obs.state.v = v0
    return planner.plan(obs), obs


def test_band_is_collision_free_and_within_limits(teb: TebPlanner) -> None:
    res, _obs = _first_band(teb, OBSTACLE_SCENE)
    assert res.status is PlanStatus.OK, res.info
    assert isinstance(res.plan, CommandPlan)
    band = teb._band
    assert band is not None
    robot = OBSTACLE_SCENE.robot
    X, U = band.X, band.U
    circles = OBSTACLE_SCENE.circles_array
    rects = OBSTACLE_SCENE.rects_array
    margin = teb.config.margin
    # Clearance of the real footprint box at every pose, and along every arc between poses
    # (the constraints hold at the poses; between them the loss is second order).
    for k in range(1, len(X)):
        c = min(box_clearance(footprint_box(robot, *X[k, :3]), circles, rects))
        assert c >= margin - 1e-3
    for k in range(len(U)):
        v, d, dt = U[k]
        for f in np.linspace(0.0, 1.0, 6):
            x, y, th = integrate(X[k, 0], X[k, 1], X[k, 2], v, d, robot.wheelbase, f * dt)
            c = min(box_clearance(footprint_box(robot, x, y, th), circles, rects))
            assert c >= margin - 0.02
    # Limits: speed, steering (hence curvature), acceleration, steering rate, intervals.
    v, d, dt = U[:, 0], U[:, 1], U[:, 2]
    assert (v >= -1e-6).all() and (v <= robot.max_speed + 1e-6).all()
    assert (np.abs(d) <= robot.max_steer + 1e-6).all()
    vp = np.concatenate(([0.0], v[:-1]))
    assert (v - vp <= robot.max_accel * dt + 1e-6).all()
    assert (vp - v <= robot.max_decel * dt + 1e-6).all()
    dp = np.concatenate(([0.0], d[:-1]))
    assert (np.abs(d - dp) <= robot.max_steer_rate * dt + 1e-6).all()
    assert dt[0] == pytest.approx(robot.dt, abs=1e-9)
    # The first control is exactly what the simulated robot applies (no clipping).
    r = AckermannRobot(robot, RobotState(*OBSTACLE_SCENE.robots[0].start))
    assert r.step(v[0], d[0]) == pytest.approx((v[0], d[0]))
    assert (dt[1:] >= teb.config.dt_min - 1e-6).all() and (dt[1:] <= teb.config.dt_max + 1e-6).all()
    # Geometric curvature of the band (heading change over arc length) <= tan(max)/L.
    ds = np.hypot(*np.diff(X[:, :2], axis=0).T)
    moving = ds > 1e-4
    kappa = np.abs(np.diff(X[:, 2]))[moving] / ds[moving]
    assert kappa.max() <= robot.max_curvature * 1.01
    # The band must actually detour around the disc and end at the goal.
    assert np.abs(X[:, 1] - 5.0).max() > 0.3
    assert math.hypot(X[-1, 0] - 4.0, X[-1, 1] - 5.0) < 0.1


def test_dynamics_match_the_robot(teb: TebPlanner) -> None:
    """Executing the band's controls on the simulator's robot reproduces its poses."""
    _res, _obs = _first_band(teb, OBSTACLE_SCENE)
    band = teb._band
    assert band is not None
    robot = OBSTACLE_SCENE.robot
    x, y, th = band.X[0, :3]
    for k, (v, d, dt) in enumerate(band.U):
        x, y, th = integrate(x, y, th, v, d, robot.wheelbase, dt)
        assert math.hypot(x - band.X[k + 1, 0], y - band.X[k + 1, 1]) < 1e-4


def test_warm_restarts_converge_in_few_iterations(teb: TebPlanner) -> None:
    sc = OBSTACLE_SCENE
    teb.reset(PlannerContext(sc, sc.robot, 0, 0))
    sim = Simulation(sc, seed=0)
    iters = []
    cold = 0
    for step in range(30):
        res = teb.plan(sim.observe(0))
        assert res.status is PlanStatus.OK
        assert isinstance(res.plan, CommandPlan)
        if step == 0:
            assert not res.info["warm"]
            cold = res.info["iterations"]
        else:
            assert res.info["warm"]
            iters.append(res.info["iterations"])
        sim.step([(res.plan.v, res.plan.delta)])
    # Interior-point warm starts (fatrop takes no dual guess): about half a cold solve
    # while the band bends round the disc.
    assert np.median(iters) <= 20
    assert np.median(iters) <= 0.6 * cold
    assert max(iters) < teb.config.max_iter


def test_agents_are_avoided_at_their_predicted_positions(teb: TebPlanner) -> None:
    sc = Scenario(robots=(RobotSpec((1.0, 5.0, 0.0), (4.5, 5.0, 0.0)),))
    teb.reset(PlannerContext(sc, sc.robot, 0, 0))
    obs = Simulation(sc, seed=0).observe(0)
    # A pedestrian walking towards the robot along its line.
    p0, vel, rad = np.array([[4.0, 5.0]]), np.array([[-0.4, 0.0]]), np.array([0.2])
    obs.agents = AgentObservation(p0, vel, rad, ("pedestrian",))
    res = teb.plan(obs)
    assert res.status is PlanStatus.OK, res.info
    band = teb._band
    assert band is not None
    robot = sc.robot
    for k in range(1, len(band.X)):
        x = band.X[k]
        agent = p0[0] + vel[0] * x[6]
        box = footprint_box(robot, *x[:3])
        c = box_clearance(box, np.array([[agent[0], agent[1], rad[0]]]), np.zeros((0, 5)))[0]
        assert c >= teb.config.agent_margin - 1e-3


def test_infeasible_start_fails_and_brakes(teb: TebPlanner) -> None:
    """At full speed 3 cm before a wall the robot cannot stop or turn away in time: the
    solver must fail (not silently return its iterate) and the planner brake."""
    robot_front = 1.0 + 0.25
    sc = Scenario(
        robots=(RobotSpec((1.0, 5.0, 0.0), (4.0, 5.0, 0.0)),),
        rects=((robot_front + 0.03 + 0.1, 5.0, 0.2, 1.5, 0.0),),
    )
    res, _obs = _first_band(teb, sc, v0=0.6)
    assert res.status in (PlanStatus.SOLVER_FAILED, PlanStatus.TIMEOUT)
    assert isinstance(res.plan, CommandPlan)
    assert res.plan.v == 0.0
    assert res.info["fallback"] == "brake"
    # The iteration cap bounds the work (fatrop has no wall-clock option).
    assert res.info["iterations"] <= teb.config.max_iter_cold


def test_failure_falls_back_to_the_previous_band(teb: TebPlanner) -> None:
    sc = OBSTACLE_SCENE
    teb.reset(PlannerContext(sc, sc.robot, 0, 0))
    sim = Simulation(sc, seed=0)
    res = teb.plan(sim.observe(0))
    assert res.status is PlanStatus.OK and isinstance(res.plan, CommandPlan)
    band = teb._band
    assert band is not None
    sim.step([(res.plan.v, res.plan.delta)])
    obs = sim.observe(0)
    # Make the next solve fail: a goal that is not a number poisons the problem.
    orig = teb._local_goal
    teb._local_goal = lambda o, r, ob: (np.array([np.nan, np.nan, 0.0]), True)
    try:
        res2 = teb.plan(obs)
    finally:
        teb._local_goal = orig
    assert res2.status in (PlanStatus.SOLVER_FAILED, PlanStatus.TIMEOUT)
    assert res2.info["fallback"] == "previous_band"
    assert isinstance(res2.plan, CommandPlan)
    # The previous band's control one period later (its first interval is one period).
    assert res2.plan.v == pytest.approx(band.U[1, 0])
    assert res2.plan.delta == pytest.approx(band.U[1, 1])


def _reinit_after_one_step(planner: TebPlanner):
    """Plan, step once, then plan again as after a failed warm solve (re-initialisation)."""
    sc = OBSTACLE_SCENE
    planner.reset(PlannerContext(sc, sc.robot, 0, 0))
    sim = Simulation(sc, seed=0)
    res = planner.plan(sim.observe(0))
    assert res.status is PlanStatus.OK and isinstance(res.plan, CommandPlan)
    sim.step([(res.plan.v, res.plan.delta)])
    planner._need_init = True
    return planner.plan(sim.observe(0)), planner._band


def test_keep_band_keeps_the_last_feasible_band_on_reinitialisation(teb: TebPlanner) -> None:
    """With ``keep_band`` a re-initialisation whose first candidate (the last feasible band,
    shifted) solves stops there; without it every candidate (that band, the straight guess,
    the detours left and right of the disc) is solved and the cheapest wins."""
    kept = TebPlanner(route="straight", lookahead=5.0, keep_band=True)
    res_all, band_all = _reinit_after_one_step(teb)
    res_kept, band_kept = _reinit_after_one_step(kept)
    for res in (res_all, res_kept):
        assert res.status is PlanStatus.OK and not res.info["warm"]
        assert res.info["n_candidates"] == 4
    assert "candidates_skipped" not in res_all.info
    assert res_kept.info["candidates_skipped"] == 3
    assert band_all is not None and band_kept is not None
    assert band_all.cost <= band_kept.cost + 1e-9
    # The band kept goes round the disc on the side the first band chose.
    side = np.sign(band_kept.X[len(band_kept.X) // 2, 1] - 5.05)
    assert side == np.sign(band_all.X[len(band_all.X) // 2, 1] - 5.05) != 0


def test_path_variant_hands_over_a_timed_band() -> None:
    p = TebPathPlanner(route="straight", lookahead=5.0, n_intervals=20)
    res, _obs = _first_band(p, OBSTACLE_SCENE)
    assert p.kind == "path"
    assert res.status is PlanStatus.OK
    assert isinstance(res.plan, PathPlan) and res.plan.times is not None
    assert res.plan.poses.shape == (21, 3)
    assert (np.diff(res.plan.times) > 0).all()
    assert p.replan_period == pytest.approx(0.2)


def test_bad_options_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="dt_min"):
        TebPlanner(dt_min=0.0)
    with pytest.raises(ConfigError, match="solver"):
        TebPlanner(solver="snopt")
    with pytest.raises(ConfigError, match="unknown key"):
        TebPlanner(horizon=3)


def test_closed_loop_static16_reaches_goals(teb_default: TebPlanner) -> None:
    """TEB alone (command output, OMPL route, sensed obstacles) on static-16 seeds."""
    planner = teb_default
    results = []
    for seed in range(5):
        sc = make_scenario("static16", seed)
        ep = run_episode(sc, planner, seed=seed, record_scene=False)[0]
        assert not ep.outcome.is_collision, (seed, ep.outcome)
        results.append(ep.success)
    assert sum(results) >= 4, results


def test_closed_loop_is_deterministic(teb_default: TebPlanner) -> None:
    sc = make_scenario("static4", 3)
    planner = teb_default
    a = run_episode(sc, planner, seed=3, max_steps=40, record_scene=False)[0]
    b = run_episode(sc, planner, seed=3, max_steps=40, record_scene=False)[0]
    assert np.array_equal(a.states, b.states)


@pytest.mark.slow
def test_contract_checker() -> None:
    from navkit.check import check_planner

    check_planner(TebPlanner())
    check_planner(TebPathPlanner())


def test_shared_built_problem_does_not_change_results() -> None:
    """Planners share one built problem per process; an episode is the same whether the
    compiled function is fresh or has already served other episodes."""
    import copy

    from navkit.planners.teb import _built_ocp

    sc = make_scenario("static4", 3)
    served = TebPlanner()
    run_episode(make_scenario("static16", 1), served, seed=1, max_steps=30, record_scene=False)
    shared = TebPlanner()
    a = run_episode(sc, shared, seed=3, max_steps=40, record_scene=False)[0]
    assert shared._ocp is served._ocp and copy.deepcopy(shared)._ocp is shared._ocp
    _built_ocp.cache_clear()  # the next planner builds its own
    fresh = TebPlanner()
    b = run_episode(sc, fresh, seed=3, max_steps=40, record_scene=False)[0]
    assert fresh._ocp is not served._ocp
    assert np.array_equal(a.states, b.states)


# -- hold: following the solved band between solves ------------------------------------------
@pytest.fixture(scope="module")
def teb_hold() -> TebPlanner:
    return TebPlanner(route="straight", lookahead=5.0, hold=0.3)


def test_hold_follows_the_solved_band_then_solves(teb_hold: TebPlanner) -> None:
    """With ``hold=0.3`` the planner solves, then commands the band's next intervals for two
    control periods (the robot stays on the band), then solves again."""
    sc = OBSTACLE_SCENE
    teb_hold.reset(PlannerContext(sc, sc.robot, 0, 0))
    sim = Simulation(sc, seed=0)
    res = teb_hold.plan(sim.observe(0))
    assert res.status is PlanStatus.OK and "solve_time" in res.info
    band = teb_hold._band
    assert band is not None and isinstance(res.plan, CommandPlan)
    held = []
    for step in range(1, 4):
        sim.step([(res.plan.v, res.plan.delta)])
        res = teb_hold.plan(sim.observe(0))
        assert res.status is PlanStatus.OK and isinstance(res.plan, CommandPlan)
        held.append(bool(res.info.get("held")))
        if res.info.get("held"):
            # The control of the band's interval that contains this time.
            t = step * sc.robot.dt
            k = int(np.searchsorted(band.X[:, 6], t + 1e-6, side="right")) - 1
            assert (res.plan.v, res.plan.delta) == (band.U[k, 0], band.U[k, 1])
    assert held == [True, True, False]
    assert teb_hold._band is not band  # solved anew after 0.3 s


def test_hold_solves_when_the_robot_is_off_its_band_or_the_band_is_blocked(
    teb_hold: TebPlanner,
) -> None:
    sc = OBSTACLE_SCENE
    for change in ("moved", "blocked"):
        teb_hold.reset(PlannerContext(sc, sc.robot, 0, 0))
        sim = Simulation(sc, seed=0)
        res = teb_hold.plan(sim.observe(0))
        band = teb_hold._band
        assert band is not None and isinstance(res.plan, CommandPlan)
        sim.step([(res.plan.v, res.plan.delta)])
        obs = sim.observe(0)
        if change == "moved":
            obs.state.y += 2 * teb_hold.config.hold_tolerance
        else:  # a pedestrian stands on the band 1 s ahead
            k = int(np.searchsorted(band.X[:, 6], 1.1))
            obs.agents = AgentObservation(
                band.X[k : k + 1, :2].copy(), np.zeros((1, 2)), np.array([0.2]), ("pedestrian",)
            )
        res = teb_hold.plan(obs)
        assert not res.info.get("held"), change
        assert "solve_time" in res.info


def test_hold_option_is_validated() -> None:
    with pytest.raises(ConfigError, match="hold"):
        TebPlanner(hold=-0.1)


def test_warm_solver_options_are_validated() -> None:
    """The warm solve's barrier start and bound push must be positive: refused in one line."""
    for name in ("warm_mu_init", "warm_bound_push"):
        for bad in (0.0, -1e-4):
            with pytest.raises(ConfigError, match=f"{name}: must be positive") as err:
                TebPlanner(**{name: bad})
            assert "\n" not in str(err.value)


# -- jit: the problem's functions compiled to machine code ----------------------------------


def _jit_env(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("NAVKIT_CACHE_DIR", str(tmp_path / "cache"))
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")


@pytest.mark.slow
def test_jit_gives_the_same_episode_and_compiles_once(tmp_path, monkeypatch, capsys) -> None:
    """Compiled functions drive the same episode to the last bit; the compile happens once
    (a second build loads the cache) and leaves nothing in the working directory."""
    from navkit.planners.teb import _built_ocp

    _jit_env(tmp_path, monkeypatch)
    sc = make_scenario("static16", 2)
    a = run_episode(sc, TebPlanner(), seed=2, max_steps=60, record_scene=False)[0]
    b = run_episode(sc, TebPlanner(jit=True), seed=2, max_steps=60, record_scene=False)[0]
    assert "compiling teb's functions" in capsys.readouterr().err
    assert np.array_equal(a.states, b.states) and a.outcome == b.outcome
    _built_ocp.cache_clear()
    c = run_episode(sc, TebPlanner(jit=True), seed=2, max_steps=60, record_scene=False)[0]
    assert "compiling" not in capsys.readouterr().err
    assert np.array_equal(a.states, c.states)
    assert list((tmp_path / "work").iterdir()) == []
    cache = tmp_path / "cache" / "casadi"
    assert len(list(cache.glob("teb-*-cold.casadi"))) == 1
    assert [f.suffix for f in next(cache.glob("*.build")).iterdir()] == [".so", ".so"]


def test_jit_without_a_compiler_is_one_config_error(tmp_path, monkeypatch) -> None:
    _jit_env(tmp_path, monkeypatch)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    planner = TebPlanner(jit=True, n_intervals=5)
    with pytest.raises(ConfigError, match=r"teb: compiling its functions failed .*C compiler"):
        planner.reset(PlannerContext(OBSTACLE_SCENE, OBSTACLE_SCENE.robot, 0, 0))
    assert list((tmp_path / "work").iterdir()) == []


def test_the_cache_key_is_the_problem() -> None:
    """The key follows the build's inputs (an option, the robot, the footprint discs) and
    not ``jit`` itself; the same problem has one key whatever was built before it."""
    from navkit.planners.casadi_jit import function_key
    from navkit.planners.teb import TebConfig, _problem

    robot = OBSTACLE_SCENE.robot
    offsets = np.array([-0.1, 0.0, 0.1])

    def key(cfg=None, rb=robot, off=offsets):
        return function_key(_problem(rb, cfg or TebConfig(), off))

    base = key()
    assert key() == base and key(TebConfig(jit=True)) == base
    assert key(TebConfig(w_time=2.0)) != base and key(TebConfig(warm_mu_init=1e-3)) != base
    assert key(off=offsets * 1.01) != base
    assert key(rb=dataclasses.replace(robot, max_speed=0.5)) != base
