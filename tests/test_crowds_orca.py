"""ORCA pedestrians: the antipodal circle, obstacles, long dense runs, determinism, the LP.

Overlap tolerance: agent-agent and agent-obstacle penetration is asserted below 1e-3 m
(``TOL``); the measured values are far smaller (see each test), the tolerance only
absorbs rounding when discs end a step touching.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit.agents import AGENT_MODELS, AgentContext, AgentSpec, ExternalAgents, make_agent_groups
from navkit.config import ConfigError
from navkit.crowds.orca import OrcaAgents, OrcaParams, _lp2, _lp3
from navkit.crowds.spawn import SpawnError, sample_agent_specs
from navkit.geometry import point_circle_distance, point_rect_distance

TOL = 1e-3
DT = 0.1


def _min_gap(pos: np.ndarray, rad: np.ndarray) -> float:
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    gap = d - rad[:, None] - rad[None, :]
    np.fill_diagonal(gap, np.inf)
    return float(gap.min())


def _obstacle_gap(pos: np.ndarray, rad: np.ndarray, ctx: AgentContext) -> float:
    g = [np.inf]
    if len(ctx.circles):
        g.append(float((point_circle_distance(pos, ctx.circles) - rad[:, None]).min()))
    if len(ctx.rects):
        g.append(float((point_rect_distance(pos, ctx.rects) - rad[:, None]).min()))
    xmin, ymin, xmax, ymax = ctx.bounds
    walls = np.stack((pos[:, 0] - xmin, xmax - pos[:, 0], pos[:, 1] - ymin, ymax - pos[:, 1]))
    g.append(float((walls - rad[None]).min()))
    return min(g)


def _circle(
    n: int = 20, radius_circle: float = 4.0, jitter: float = 0.0, seed: int = 0, **params: float
) -> OrcaAgents:
    """``n`` agents on a circle, each heading for its antipode. With ``jitter`` [m] the
    starts are perturbed, point-symmetrically: agent ``i + n/2`` starts at minus agent
    ``i``'s start, so the configuration keeps its 180-degree rotation symmetry exactly."""
    h = n // 2
    a = 2.0 * np.pi * np.arange(h) / n
    p = radius_circle * np.stack((np.cos(a), np.sin(a)), axis=1)
    p = p + np.random.default_rng(seed).uniform(-jitter, jitter, p.shape)
    p = np.concatenate((p, -p))
    specs = [
        AgentSpec(
            start=(float(x), float(y)),
            waypoints=((float(-x), float(-y)),),
            model="orca",
            speed=1.0,
            radius=0.3,
        )
        for x, y in p
    ]
    return OrcaAgents(specs, np.random.default_rng(seed), params=params)


def test_circle_swap_no_overlap_all_arrive_point_symmetric() -> None:
    """20 agents (radius 0.3 m, 1 m/s) on a 4 m circle swap to their antipodes.

    A perfectly symmetric start deadlocks ORCA (next test), as RVO2 is known to; the
    starts here are jittered by up to 0.1 m, keeping exact point symmetry. Measured:
    all arrive after 15-26 s (seeds 0-5), minimum gap about +0.07 m (the 0.05 m safety
    margin), point-symmetry error 0 (the update is exactly odd in the positions)."""
    g = _circle(jitter=0.1, seed=0)
    ctx = AgentContext(bounds=(-6.0, -6.0, 6.0, 6.0))
    traj = [g.positions.copy()]
    arrived = np.zeros(len(g), dtype=bool)
    min_gap = np.inf
    for _ in range(400):  # 40 s; a straight walk takes 8 s
        g.step(DT, ctx)
        traj.append(g.positions.copy())
        min_gap = min(min_gap, _min_gap(g.positions, g.radii))
        arrived |= np.hypot(*(g.positions - g.goals).T) < 0.1
        if arrived.all():
            break
    t = np.array(traj)
    assert arrived.all(), f"{(~arrived).sum()} agents did not arrive within 40 s"
    assert min_gap > -TOL
    assert min_gap > 0.0  # measured about 0.07 m
    np.testing.assert_allclose(t[:, :10], -t[:, 10:], atol=1e-9)  # point symmetry
    assert len(t) > 100  # they did have to negotiate (a free walk is 80 steps)


def test_circle_exactly_symmetric_start_is_symmetric_and_collision_free() -> None:
    """The unperturbed circle: mirror-symmetric, so every agent's constraints are
    symmetric about its radial line and ORCA keeps it radial: the known symmetric
    deadlock (RVO2 shows it too). Motion stays point-symmetric and overlap-free."""
    g = _circle()
    ctx = AgentContext(bounds=(-6.0, -6.0, 6.0, 6.0))
    traj = []
    for _ in range(200):
        g.step(DT, ctx)
        traj.append(g.positions.copy())
        assert _min_gap(g.positions, g.radii) > -TOL
    t = np.array(traj)
    np.testing.assert_allclose(t[:, :10], -t[:, 10:], atol=1e-9)
    assert np.isfinite(t).all()


def test_head_on_pair_passes_on_the_right() -> None:
    specs = [
        AgentSpec(start=(-3.0, 0.0), waypoints=((3.0, 0.0),), model="orca", radius=0.3),
        AgentSpec(start=(3.0, 0.0), waypoints=((-3.0, 0.0),), model="orca", radius=0.3),
    ]
    g = OrcaAgents(specs, np.random.default_rng(0))
    ctx = AgentContext(bounds=(-5.0, -5.0, 5.0, 5.0))
    ys = []
    for _ in range(100):
        g.step(DT, ctx)
        ys.append(g.positions[:, 1].copy())
        assert _min_gap(g.positions, g.radii) > 0.0
    np.testing.assert_allclose(g.positions, [[3.0, 0.0], [-3.0, 0.0]], atol=1e-6)
    y = np.array(ys)
    assert y[:, 0].min() < -0.1 and y[:, 1].max() > 0.1  # each swerved to its right


def test_margin_zero_is_plain_rvo2_and_the_default_margin_keeps_agents_apart() -> None:
    """With ``safety_margin: 0`` (plain RVO2) the dense circle overlaps slightly where
    linearProgram3 must violate half-planes, yet everyone arrives; the default 0.05 m
    margin absorbs the violation: no overlap. Measured (seed 0): minimum gap -0.013 m
    (margin 0) and +0.09 m (default); the last agent arrives after 20.2 s and 16.3 s."""
    ctx = AgentContext(bounds=(-6.0, -6.0, 6.0, 6.0))
    gaps = {}
    for margin in (0.0, 0.05):
        g = _circle(jitter=0.05, seed=0, safety_margin=margin)
        gap = np.inf
        for _ in range(300):
            g.step(DT, ctx)
            gap = min(gap, _min_gap(g.positions, g.radii))
        gaps[margin] = gap
        assert g.infeasible_count > 0
        assert (np.hypot(*(g.positions - g.goals).T) < 0.1).all()
    assert gaps[0.0] < -0.005
    assert gaps[0.05] > 0.0


def _obstacle_world() -> AgentContext:
    return AgentContext(
        circles=np.array([[3.0, 5.0, 0.6], [7.0, 2.5, 0.4]]),
        rects=np.array(
            [[5.0, 5.0, 2.0, 0.5, 0.7], [7.0, 7.5, 1.0, 1.0, 0.0], [2.5, 2.0, 0.4, 1.6, -0.3]]
        ),
        bounds=(0.0, 0.0, 10.0, 10.0),
    )


def test_agents_aimed_through_obstacles_never_penetrate() -> None:
    """Agents whose straight path crosses a disc, a rotated box or a box corner, and one
    aimed into a wall corner: they go around (or stop), never into them."""
    ctx = _obstacle_world()
    starts = [(1.0, 5.0), (5.0, 3.0), (3.5, 6.8), (7.0, 9.5), (9.0, 1.0), (1.0, 1.0)]
    goals = [(5.0, 5.0), (5.0, 7.0), (6.5, 3.2), (7.0, 5.5), (11.0, -1.0), (4.0, 3.0)]
    specs = [
        AgentSpec(start=s, waypoints=(g,), model="orca", speed=1.2, radius=0.25)
        for s, g in zip(starts, goals, strict=True)
    ]
    g = OrcaAgents(specs, np.random.default_rng(0))
    assert _obstacle_gap(g.positions, g.radii, ctx) > 0
    worst = np.inf
    for _ in range(300):
        g.step(DT, ctx)
        worst = min(worst, _obstacle_gap(g.positions, g.radii, ctx))
    assert worst > -TOL
    # The one whose goal is free got around the box to it.
    assert np.hypot(*(g.positions[1] - goals[1])) < 0.1


def test_dense_crowd_10000_steps_finite_and_collision_free() -> None:
    """20 agents in a 6 m x 6 m room with 4 obstacles, starting in rows 1e-6 m apart,
    random new goals on arrival: 10,000 steps, no NaN/inf, no overlap, no penetration."""
    rng = np.random.default_rng(2)
    ctx = AgentContext(
        circles=np.array([[1.5, 4.5, 0.4], [4.5, 1.5, 0.3]]),
        rects=np.array([[4.5, 4.5, 0.8, 0.5, 0.4], [1.5, 1.5, 0.6, 0.6, -0.2]]),
        bounds=(0.0, 0.0, 6.0, 6.0),
    )
    r = 0.2
    starts = [
        (1.0 + i * (2 * r + 1e-6), 2.6 + (2 * r + 1e-6) * j) for j in range(3) for i in range(8)
    ]
    specs = [
        AgentSpec(
            start=s,
            waypoints=((3.0, 3.0),),
            model="orca",
            speed=float(rng.uniform(0.5, 1.2)),
            radius=r,
            on_arrival="new_goal",
        )
        for s in starts
    ]
    g = OrcaAgents(specs, np.random.default_rng(2))
    assert _min_gap(g.positions, g.radii) > 0
    worst_agent = worst_obst = np.inf
    for k in range(10_000):
        g.step(DT, ctx)
        if k % 10 == 0:
            worst_agent = min(worst_agent, _min_gap(g.positions, g.radii))
            worst_obst = min(worst_obst, _obstacle_gap(g.positions, g.radii, ctx))
    assert np.isfinite(g.positions).all() and np.isfinite(g.velocities).all()
    assert worst_agent > -TOL
    assert worst_obst > -TOL
    assert (np.hypot(*g.velocities.T) <= g.pref_speeds + 1e-9).all()


def test_determinism_same_seed_same_motion() -> None:
    def run(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        specs = [
            AgentSpec(
                start=(1.0 + 1.5 * (i % 5), 1.0 + 2.0 * (i // 5)),
                waypoints=(tuple(rng.uniform(1, 9, 2)),),
                model="orca",
                speed=1.0,
                radius=0.25,
                on_arrival="new_goal",
            )
            for i in range(15)
        ]
        g = make_agent_groups(specs, np.random.default_rng(seed))[0]
        assert isinstance(g, OrcaAgents)
        out = []
        for _ in range(300):
            g.step(DT, _obstacle_world())
            out.append(g.positions.copy())
        return np.array(out)

    a = run(1)
    np.testing.assert_array_equal(a, run(1))
    assert not np.array_equal(a, run(2))


def test_robot_is_avoided_with_full_responsibility() -> None:
    """A robot that does not react drives through an agent's path: the agent keeps out of
    its way (minus the margin), unless told not to see robots."""

    def run(react: bool) -> float:
        specs = [
            AgentSpec(
                start=(5.0, 1.0), waypoints=((5.0, 9.0),), model="orca", speed=1.0, radius=0.3
            )
        ]
        g = OrcaAgents(specs, np.random.default_rng(0), params={"react_to_others": react})
        dmin = np.inf
        for k in range(80):
            rp = np.array([[1.0 + 0.1 * k, 5.0]])  # 1 m/s along y = 5
            ctx = AgentContext(others=ExternalAgents(rp, np.array([[1.0, 0.0]]), np.array([0.3])))
            g.step(DT, ctx)
            rp_next = rp + np.array([[0.1, 0.0]])
            dmin = min(dmin, float(np.hypot(*(g.positions[0] - rp_next[0]))) - 0.6)
        return dmin

    assert run(True) > -TOL
    assert run(False) < -0.3


def test_compiled_kernel_equals_python_reference() -> None:
    """The numba kernel and the Python/numpy backend give bit-identical motion (obstacles,
    a robot, linearProgram3 fallbacks included)."""
    ctx = _obstacle_world()
    specs = sample_agent_specs(np.random.default_rng(4), 16, ctx.bounds, ctx.circles, ctx.rects)
    groups = [
        OrcaAgents(specs, np.random.default_rng(4), params={"backend": b})
        for b in ("python", "numba")
    ]
    for k in range(150):
        rp = np.array([[1.0 + 0.05 * k, 5.0 + 0.02 * k]])
        c = AgentContext(
            circles=ctx.circles,
            rects=ctx.rects,
            bounds=ctx.bounds,
            others=ExternalAgents(rp, np.array([[0.5, 0.2]]), np.array([0.25])),
        )
        for g in groups:
            g.step(DT, c)
        np.testing.assert_array_equal(groups[0].positions, groups[1].positions)
    assert groups[0].infeasible_count == groups[1].infeasible_count > 0


# -- linear programs ---------------------------------------------------------------------
def _brute(lines: list[list[float]], radius: float, opt: tuple[float, float]) -> tuple:
    th, rr = np.meshgrid(np.linspace(0, 2 * np.pi, 361), np.linspace(0, radius, 201))
    v = np.stack((rr * np.cos(th), rr * np.sin(th)), -1).reshape(-1, 2)
    L = np.array(lines)
    viol = L[None, :, 2] * (L[None, :, 1] - v[:, None, 1]) - L[None, :, 3] * (
        L[None, :, 0] - v[:, None, 0]
    )
    return v, viol.max(axis=1)


def test_lp2_matches_brute_force_when_feasible() -> None:
    rng = np.random.default_rng(0)
    n_feasible = 0
    for _ in range(30):
        lines = []
        for _ in range(4):
            a = rng.uniform(0, 2 * np.pi)
            p = rng.uniform(-0.3, 0.3, 2)  # lines near the origin: 0 is often feasible
            lines.append([p[0], p[1], math.cos(a), math.sin(a)])
        opt = tuple(rng.uniform(-1.5, 1.5, 2))
        fail, x, y = _lp2(lines, 1.0, opt[0], opt[1], False)
        v, viol = _brute(lines, 1.0, opt)
        feas = viol <= 0
        if fail < len(lines):
            assert not feas.any() or viol.min() > -1e-2  # infeasible (up to the grid)
            continue
        n_feasible += 1
        assert math.hypot(x, y) <= 1.0 + 1e-9
        res_viol = max(ln[2] * (ln[1] - y) - ln[3] * (ln[0] - x) for ln in lines)
        assert res_viol <= 1e-9
        best = np.hypot(*(v[feas] - opt).T).min()
        assert math.hypot(x - opt[0], y - opt[1]) <= best + 1e-9
    assert n_feasible >= 10


def test_lp3_minimises_the_largest_violation() -> None:
    # Three half-planes with empty intersection: x >= 0.5, x <= -0.5 (via dirs), y >= 0.2.
    lines = [[0.5, 0.0, 0.0, -1.0], [-0.5, 0.0, 0.0, 1.0], [0.0, 0.2, 1.0, 0.0]]
    fail, x, y = _lp2(lines, 1.0, 0.0, 0.0, False)
    assert fail < len(lines)
    x, y = _lp3(lines, 0, fail, 1.0, x, y)
    worst = max(ln[2] * (ln[1] - y) - ln[3] * (ln[0] - x) for ln in lines)
    _, viol = _brute(lines, 1.0, (0.0, 0.0))
    assert worst == pytest.approx(viol.min(), abs=1e-2)  # 0.5: x = 0 splits the gap
    assert x == pytest.approx(0.0, abs=1e-9)


def test_registered_and_params_validated() -> None:
    assert AGENT_MODELS["orca"] == "navkit.crowds.orca:OrcaAgents"
    with pytest.raises(ConfigError, match="unknown key"):
        OrcaAgents(
            [AgentSpec(start=(1.0, 1.0))], np.random.default_rng(0), params={"time_horizn": 2.0}
        )
    with pytest.raises(ConfigError, match="time_horizon"):
        OrcaParams(time_horizon=0.0)
    g = OrcaAgents(
        [AgentSpec(start=(1.0, 1.0))], np.random.default_rng(0), params={"time_horizon": "3.5"}
    )
    assert g.params.time_horizon == 3.5


# -- spawning ----------------------------------------------------------------------------
def test_spawned_agents_overlap_nothing_and_are_deterministic() -> None:
    ctx = _obstacle_world()
    keep = np.array([[1.0, 9.0, 0.5], [9.0, 9.0, 0.5]])  # robot start and goal
    for seed in range(5):
        specs = sample_agent_specs(
            np.random.default_rng(seed),
            20,
            ctx.bounds,
            ctx.circles,
            ctx.rects,
            keep_out=keep,
            margin=0.05,
        )
        again = sample_agent_specs(
            np.random.default_rng(seed),
            20,
            ctx.bounds,
            ctx.circles,
            ctx.rects,
            keep_out=keep,
            margin=0.05,
        )
        assert specs == again
        rad = np.array([s.radius for s in specs])
        assert ((rad >= 0.2) & (rad <= 0.3)).all()
        assert all(0.5 <= s.speed <= 1.2 for s in specs)
        for pts in (np.array([s.start for s in specs]), np.array([s.waypoints[0] for s in specs])):
            assert _min_gap(pts, rad) > 0.05
            assert _obstacle_gap(pts, rad, ctx) > 0.05
            d_keep = np.hypot(
                pts[:, None, 0] - keep[None, :, 0], pts[:, None, 1] - keep[None, :, 1]
            )
            assert (d_keep > keep[None, :, 2] + rad[:, None]).all()


def test_spawn_reports_a_crowded_room() -> None:
    with pytest.raises(SpawnError, match="could not place agent"):
        sample_agent_specs(np.random.default_rng(0), 60, (0.0, 0.0, 3.0, 3.0))


def test_degenerate_obstacles_are_rejected() -> None:
    g = OrcaAgents([AgentSpec(start=(1.0, 1.0))], np.random.default_rng(0))
    with pytest.raises(ConfigError, match="rects"):
        g.step(DT, AgentContext(rects=np.array([[5.0, 5.0, 0.0, 1.0, 0.0]])))
    with pytest.raises(ConfigError, match="bounds"):
        g.step(DT, AgentContext(bounds=(0.0, 0.0, -1.0, 10.0)))
    with pytest.raises(ConfigError, match="dt"):
        g.step(0.0, AgentContext())
