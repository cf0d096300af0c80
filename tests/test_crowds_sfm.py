"""Social force model: analytic checks and pysocialforce as an independent oracle.

Oracle: pysocialforce 1.1.2 (``pip install pysocialforce``; the oracle tests skip without
it). On import it sets the root logger to DEBUG with its own handlers and opens
``file.log`` in the working directory; the fixture imports it from a temporary directory
and removes what it added. Its ``Simulator`` reads ``step_width``, ``agent_radius`` and
``max_speed_multiplier`` from the top level of the config (not from ``[scene]``), so the
test config sets them there.

Tolerances: the desired, Moussaid and obstacle terms are the same formulas evaluated in a
different order, so they agree to 1e-12 m/s^2; trajectories over 4 s agree to 1e-9 m.
The one formula difference (pysocialforce does not wrap the Moussaid angle to [-pi, pi),
so a pair whose two angles straddle +-pi gets a zero force instead of the correct one) is
checked explicitly. The Helbing-Molnar term of pysocialforce is a forward finite
difference with step 1e-3 m, so it is compared with a relative tolerance of 1e-2.
"""

from __future__ import annotations

import logging
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from navkit.agents import AGENT_MODELS, AgentContext, AgentSpec, ExternalAgents, make_agent_groups
from navkit.config import ConfigError
from navkit.crowds.social_force import SocialForceAgents, SocialForceParams, moussaid_force

DT = 0.1


def _group(
    starts: list[tuple[float, float]],
    goals: list[tuple[float, float]],
    speed: float | list[float] = 1.0,
    radius: float = 0.3,
    seed: int = 0,
    **params: Any,
) -> SocialForceAgents:
    speeds = speed if isinstance(speed, list) else [speed] * len(starts)
    specs = [
        AgentSpec(start=s, waypoints=(g,), model="social_force", speed=v, radius=radius)
        for s, g, v in zip(starts, goals, speeds, strict=True)
    ]
    return SocialForceAgents(specs, np.random.default_rng(seed), params=params)


FREE = AgentContext(bounds=(-100.0, -100.0, 100.0, 100.0))


# -- analytic checks -------------------------------------------------------------------------
def test_lone_agent_relaxes_exponentially_to_desired_velocity() -> None:
    tau, dt, v0 = 0.5, 0.01, 1.2
    g = _group([(0.0, 0.0)], [(1000.0, 0.0)], speed=v0, relaxation_time=tau, walls=False)
    g.velocities = np.array([[-0.5, 0.0]])  # opposite to the goal: y stays exactly 0
    v_init = g.velocities[0].copy()
    vd = np.array([v0, 0.0])
    for k in range(1, 201):
        g.step(dt, FREE)
        # Semi-implicit Euler of dv/dt = (vd - v)/tau: exactly geometric decay ...
        expect = vd + (1.0 - dt / tau) ** k * (v_init - vd)
        np.testing.assert_allclose(g.velocities[0], expect, atol=1e-12)
        # ... which is the continuous exp(-t/tau) to first order in dt/tau.
        cont = vd + math.exp(-k * dt / tau) * (v_init - vd)
        assert np.abs(g.velocities[0] - cont).max() < 0.01 * np.abs(v_init - vd).max()
    # After 2 s = 4 tau the remaining error is (1 - dt/tau)^200 of the start.
    assert np.abs(g.velocities[0] - vd).max() < 0.02 * np.abs(v_init - vd).max()  # e^-4


def test_speed_is_capped() -> None:
    g = _group([(0.0, 0.0)], [(50.0, 0.0)], speed=1.0, max_speed_factor=1.3, walls=False)
    g.velocities = np.array([[5.0, 0.0]])
    g.step(DT, FREE)
    assert np.hypot(*g.velocities[0]) == pytest.approx(1.3)


@pytest.mark.parametrize("interaction", ["moussaid", "helbing"])
def test_head_on_agents_repel_symmetrically(interaction: str) -> None:
    g = _group(
        [(-2.0, 0.0), (2.0, 0.0)],
        [(10.0, 0.0), (-10.0, 0.0)],
        interaction=interaction,
        walls=False,
    )
    g.velocities = np.array([[1.0, 0.0], [-1.0, 0.0]])
    f = g.forces(FREE)["agents"]
    assert f[0, 0] < 0.0 < f[1, 0]  # each pushed back, away from the other
    np.testing.assert_allclose(f[0], -f[1], atol=1e-15)
    traj = []
    for _ in range(80):
        g.step(DT, FREE)
        traj.append(g.positions.copy())
    t = np.array(traj)
    np.testing.assert_allclose(t[:, 0], -t[:, 1], atol=1e-12)  # point symmetry
    assert (t[:, 0, 0] < t[:, 1, 0]).all()  # a perfect head-on cannot sidestep: they stop
    assert np.hypot(*(t[:, 0] - t[:, 1]).T).min() > 0.2


def test_offset_pedestrians_sidestep() -> None:
    """With a small lateral offset the Moussaid turning term makes them pass each other."""
    g = _group([(-3.0, -0.05), (3.0, 0.05)], [(6.0, -0.05), (-6.0, 0.05)], walls=False)
    g.velocities = np.array([[1.0, 0.0], [-1.0, 0.0]])
    dmin = np.inf
    for _ in range(120):
        g.step(DT, FREE)
        dmin = min(dmin, float(np.hypot(*(g.positions[0] - g.positions[1]))))
    assert g.positions[0, 0] > 3.0 and g.positions[1, 0] < -3.0  # passed
    assert dmin > 0.4


def test_obstacles_and_walls_repel() -> None:
    ctx = AgentContext(
        circles=np.array([[2.0, 2.0, 0.5]]),
        rects=np.array([[6.0, 6.0, 1.0, 2.0, 0.3]]),
        bounds=(0.0, 0.0, 10.0, 10.0),
    )
    n_rect = np.array([math.cos(0.3), math.sin(0.3)])  # normal of the box's +x face
    starts = [(2.0, 2.9), tuple(np.array([6.0, 6.0]) + 0.9 * n_rect), (6.0, 6.0 - 0.1)]
    g = _group(starts, starts, walls=False)
    f = g.forces(ctx)["obstacles"]
    # Disc: gap 0.9 - 0.5 - 0.3 = 0.1 m, straight away from its centre: U exp(-g/R).
    np.testing.assert_allclose(f[0], [0.0, 10.0 * math.exp(-0.1 / 0.2)], atol=1e-12)
    # Box face: gap 0.9 - 0.5 - 0.3 = 0.1 m along the face normal.
    np.testing.assert_allclose(f[1], 10.0 * math.exp(-0.1 / 0.2) * n_rect, atol=1e-12)
    # Centre inside the box (0.1 m below its centre): it leaves through the nearer face,
    # here the box's -x face (local x = -0.1 sin 0.3, half length 0.5 m), with the gap
    # -(0.5 - |x_local|) - 0.3 < 0.
    lx = -0.1 * math.sin(0.3)
    expect = 10.0 * math.exp((0.5 - abs(lx) + 0.3) / 0.2) * -n_rect
    np.testing.assert_allclose(f[2], expect, rtol=1e-12)
    # Walls (bounds 10 m x 10 m): 0.1 m from the left wall, the others beyond the cutoff.
    walls = _group([(0.4, 5.0)], [(0.4, 5.0)]).forces(AgentContext())["obstacles"]
    np.testing.assert_allclose(walls[0], [10.0 * math.exp(-0.1 / 0.2), 0.0], atol=1e-12)


def test_robot_in_others_repels_unless_disabled() -> None:
    ctx = AgentContext(
        bounds=(-100.0, -100.0, 100.0, 100.0),
        others=ExternalAgents(np.array([[0.8, 0.0]]), np.array([[0.0, 0.0]]), np.array([0.2])),
    )
    on = _group([(0.0, 0.0)], [(0.0, 50.0)], walls=False).forces(ctx)["agents"]
    off = _group([(0.0, 0.0)], [(0.0, 50.0)], walls=False, react_to_others=False).forces(ctx)
    assert on[0, 0] < -0.1
    np.testing.assert_array_equal(off["agents"], 0.0)


def test_dense_crowd_10000_steps_stays_finite() -> None:
    """20 agents in a 6 m x 6 m room with 4 obstacles, starting 1e-6 m apart in rows,
    random new goals on arrival: 10,000 steps without NaN/inf, inside the room."""
    rng = np.random.default_rng(5)
    ctx = AgentContext(
        circles=np.array([[1.5, 4.5, 0.4], [4.5, 1.5, 0.3]]),
        rects=np.array([[4.5, 4.5, 0.8, 0.5, 0.4], [1.5, 1.5, 0.6, 0.6, -0.2]]),
        bounds=(0.0, 0.0, 6.0, 6.0),
    )
    r = 0.2
    starts = [
        (0.8 + i * (2 * r + 1e-6), 3.0 + (2 * r + 1e-6) * j) for j in range(2) for i in range(10)
    ]
    specs = [
        AgentSpec(
            start=s,
            waypoints=((3.0, 3.0),),
            model="social_force",
            speed=float(rng.uniform(0.5, 1.2)),
            radius=r,
            on_arrival="new_goal",
        )
        for s in starts
    ]
    g = SocialForceAgents(specs, np.random.default_rng(5))
    for _ in range(10_000):
        g.step(DT, ctx)
    assert np.isfinite(g.positions).all() and np.isfinite(g.velocities).all()
    assert (g.positions > -0.5).all() and (g.positions < 6.5).all()
    assert (np.hypot(*g.velocities.T) <= 1.3 * g.pref_speeds + 1e-12).all()


def test_determinism_same_seed_same_motion() -> None:
    def run(seed: int) -> np.ndarray:
        rng = np.random.default_rng(seed)
        specs = [
            AgentSpec(
                start=tuple(rng.uniform(1, 9, 2)),
                waypoints=(tuple(rng.uniform(1, 9, 2)),),
                model="social_force",
                speed=1.0,
                radius=0.25,
                on_arrival="new_goal",
            )
            for _ in range(12)
        ]
        g = make_agent_groups(specs, np.random.default_rng(seed))[0]
        out = []
        for _ in range(300):
            g.step(DT, AgentContext(circles=np.array([[5.0, 5.0, 1.0]])))
            out.append(g.positions.copy())
        return np.array(out)

    a, b = run(3), run(3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(4))


def test_registered_and_params_validated() -> None:
    assert AGENT_MODELS["social_force"] == "navkit.crowds.social_force:SocialForceAgents"
    with pytest.raises(ConfigError, match="unknown key"):
        _group([(0.0, 0.0)], [(1.0, 0.0)], relaxation=0.5)
    with pytest.raises(ConfigError, match="relaxation_time"):
        SocialForceParams(relaxation_time=0.0)


# -- pysocialforce oracle ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def psf(tmp_path_factory: pytest.TempPathFactory) -> Any:
    numba = pytest.importorskip("numba")
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    cwd = Path.cwd()
    tmp = tmp_path_factory.mktemp("pysf")
    import os

    os.chdir(tmp)  # its file.log lands here
    # Its @njit helpers run as plain Python (same code): compiling them for every array
    # signature costs far more than these small arrays take to evaluate.
    jit = numba.config.DISABLE_JIT
    numba.config.DISABLE_JIT = True
    try:
        try:
            import pysocialforce
        except ImportError:
            pytest.skip("pysocialforce is not installed")
    finally:
        numba.config.DISABLE_JIT = jit
        os.chdir(cwd)
        for h in list(root.handlers):
            if h not in handlers:
                root.removeHandler(h)
                h.close()
        root.setLevel(level)
        for name in list(sys.modules):
            if name.startswith("pysocialforce"):
                lg = logging.getLogger(name)
                lg.handlers.clear()
    return pysocialforce, tmp


def _psf_config(tmp: Path, dt: float, radius: float) -> str:
    path = tmp / f"cfg_{dt}_{radius}.toml"
    path.write_text(
        f"""step_width = {dt}
agent_radius = {radius}
max_speed_multiplier = 1.0
tau = 0.5
[scene]
enable_group = false
resolution = 10
[desired_force]
factor = 1.0
relaxation_time = 0.5
goal_threshold = 0.2
[social_force]
factor = 5.1
lambda_importance = 2.0
gamma = 0.35
n = 2
n_prime = 3
[obstacle_force]
factor = 10.0
sigma = 0.2
threshold = 3.0
[ped_repulsive_force]
factor = 1.0
v0 = 2.1
sigma = 0.3
fov_phi = 100.0
fov_factor = 0.5
"""
    )
    return str(path)


# navkit parameters that reproduce that pysocialforce configuration.
MATCH = dict(agent_strength=5.1, max_speed_factor=1.0, walls=False, arrival_radius=0.0)


def _scene(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 5.0, (n, 2))
    vel = rng.normal(0.0, 0.6, (n, 2))
    goal = pos + rng.uniform(30.0, 40.0, (n, 1)) * rng.normal(0.0, 1.0, (n, 2))
    return pos, vel, goal


def _ours(
    pos: np.ndarray, vel: np.ndarray, goal: np.ndarray, radius: float, **extra: Any
) -> SocialForceAgents:
    g = _group(
        [tuple(p) for p in pos],
        [tuple(q) for q in goal],
        speed=[float(s) for s in np.hypot(*vel.T)],
        radius=radius,
        **{**MATCH, **extra},
    )
    g.velocities = vel.copy()
    return g


def test_oracle_desired_and_obstacle_terms(psf: Any) -> None:
    mod, tmp = psf
    pos, vel, goal = _scene(1, 8)
    # Obstacles: pysocialforce samples a segment at 10 points/m; one of 0.15 m gives one
    # point at its start, the same as a navkit disc of radius 0 there.
    pts = np.array([[2.0, 2.5], [4.0, 1.0], [1.0, 4.0]])
    sim = mod.Simulator(
        np.concatenate((pos, vel, goal), 1),
        obstacles=[(x, x + 0.15, y, y) for x, y in pts],
        config_file=_psf_config(tmp, DT, 0.3),
    )
    names = [type(f).__name__ for f in sim.forces]
    assert names == ["DesiredForce", "SocialForce", "ObstacleForce"]
    ours = _ours(pos, vel, goal, 0.3, obstacle_cutoff=3.0 + 0.3)
    f = ours.forces(
        AgentContext(circles=np.column_stack((pts, np.zeros(3))), bounds=(-1e3, -1e3, 1e3, 1e3))
    )
    np.testing.assert_allclose(f["goal"], sim.forces[0].get_force(), atol=1e-12)
    np.testing.assert_allclose(f["obstacles"], sim.forces[2].get_force(), atol=1e-12)
    assert np.abs(f["obstacles"]).max() > 0.01  # the check is not vacuous


def test_oracle_moussaid_pair_forces_term_by_term(psf: Any) -> None:
    mod, _ = psf
    from pysocialforce.utils import stateutils as su

    prm = SocialForceParams(**MATCH)  # type: ignore[arg-type]
    for seed in range(5):
        pos, vel, _ = _scene(seed, 10)
        # pysocialforce's SocialForce, pair by pair (its own helper functions).
        diff = su.each_diff(pos)  # self - other
        e, d = su.normalize(diff)
        iv = prm.lambda_importance * (-su.each_diff(vel)) + e
        t, tl = su.normalize(iv)
        theta_raw = su.vector_angles(t) - su.vector_angles(e)
        b = prm.gamma * tl

        def pysf_pair(
            theta: np.ndarray, d: np.ndarray = d, b: np.ndarray = b, t: np.ndarray = t
        ) -> np.ndarray:
            fv = np.exp(-d / b - np.square(prm.n_prime * b * theta))
            fa = -np.sign(theta) * np.exp(-d / b - np.square(prm.n * b * theta))
            return 5.1 * (fv[:, None] * t + fa[:, None] * su.left_normal(t))

        theirs = pysf_pair(theta_raw)
        # That pair formula is pysocialforce's SocialForce (summed over partners).
        sim = mod.Simulator(np.concatenate((pos, vel, pos + 30.0), 1))
        n = len(pos)
        np.testing.assert_allclose(
            theirs.reshape(n, n - 1, 2).sum(axis=1), sim.forces[1].get_force(), atol=1e-12
        )
        mask = ~np.eye(n, dtype=bool)
        fx, fy = moussaid_force(pos[:, None] - pos[None], vel[None] - vel[:, None], prm)
        ours = np.stack((fx[mask], fy[mask]), axis=1)
        ok = np.abs(theta_raw) <= math.pi
        assert ok.sum() > 0.5 * len(ok)
        np.testing.assert_allclose(ours[ok], theirs[ok], atol=1e-12)
        # Where pysocialforce's unwrapped angle is off by 2 pi, ours is its formula with
        # the angle wrapped.
        wrapped = (theta_raw + math.pi) % (2 * math.pi) - math.pi
        np.testing.assert_allclose(ours, pysf_pair(wrapped), atol=1e-12)


def _wrapped_social_force(mod: Any) -> Any:
    """pysocialforce's ``SocialForce`` with one line changed: its angle ``theta`` wrapped to
    [-pi, pi) (the body below is pysocialforce 1.1.2's ``SocialForce._get_force``)."""
    su = mod.utils.stateutils

    # Same class name: pysocialforce reads a force's config section from its class name.
    class SocialForce(mod.forces.SocialForce):
        def _get_force(self) -> np.ndarray:
            lambda_importance = self.config("lambda_importance", 2.0)
            gamma = self.config("gamma", 0.35)
            n = self.config("n", 2)
            n_prime = self.config("n_prime", 3)
            pos_diff = su.each_diff(self.peds.pos())
            diff_direction, diff_length = su.normalize(pos_diff)
            vel_diff = -1.0 * su.each_diff(self.peds.vel())
            interaction_vec = lambda_importance * vel_diff + diff_direction
            interaction_direction, interaction_length = su.normalize(interaction_vec)
            theta = su.vector_angles(interaction_direction) - su.vector_angles(diff_direction)
            theta = (theta + np.pi) % (2 * np.pi) - np.pi  # the changed line
            b = gamma * interaction_length
            force_velocity_amount = np.exp(-1.0 * diff_length / b - np.square(n_prime * b * theta))
            force_angle_amount = -np.sign(theta) * np.exp(
                -1.0 * diff_length / b - np.square(n * b * theta)
            )
            force_velocity = force_velocity_amount.reshape(-1, 1) * interaction_direction
            force_angle = force_angle_amount.reshape(-1, 1) * su.left_normal(interaction_direction)
            force = force_velocity + force_angle
            force = np.sum(force.reshape((self.peds.size(), -1, 2)), axis=1)
            return force * self.factor

    return SocialForce


def test_oracle_trajectories_agree_over_4_seconds(psf: Any) -> None:
    """Two crossing groups of 5 and one point obstacle over 4 s (40 steps): positions
    agree to 1e-9 m with pysocialforce's simulator (desired, social and obstacle forces,
    speed cap, integration), its social force carrying only the angle-wrap fix, which the
    run needs (asserted: pairs straddle the angle cut)."""
    mod, tmp = psf
    su = mod.utils.stateutils
    rng = np.random.default_rng(11)
    pos = np.concatenate((rng.uniform([0, 0], [2, 3], (5, 2)), rng.uniform([4, 0], [6, 3], (5, 2))))
    vel = np.concatenate((np.tile([1.0, 0.1], (5, 1)), np.tile([-0.9, -0.1], (5, 1))))
    vel += rng.normal(0.0, 0.05, vel.shape)
    goal = pos + np.concatenate((np.tile([30.0, 3.0], (5, 1)), np.tile([-30.0, -3.0], (5, 1))))
    sim = mod.Simulator(
        np.concatenate((pos, vel, goal), 1),
        obstacles=[(3.0, 3.15, 1.5, 1.5)],
        config_file=_psf_config(tmp, DT, 0.3),
    )
    wrapped = _wrapped_social_force(mod)()
    wrapped.init(sim, sim.config)
    sim.forces[1] = wrapped
    ours = _ours(pos, vel, goal, 0.3, obstacle_cutoff=3.3)
    ctx = AgentContext(circles=np.array([[3.0, 1.5, 0.0]]), bounds=(-1e3, -1e3, 1e3, 1e3))
    max_err = 0.0
    straddles = 0
    for _ in range(40):
        st = sim.peds.state
        e, _ = su.normalize(su.each_diff(st[:, :2]))
        t, _ = su.normalize(2.0 * (-su.each_diff(st[:, 2:4])) + e)
        straddles += int((np.abs(su.vector_angles(t) - su.vector_angles(e)) > math.pi).sum())
        sim.step()
        ours.step(DT, ctx)
        max_err = max(max_err, float(np.abs(sim.peds.state[:, :2] - ours.positions).max()))
    assert straddles > 0
    assert max_err < 1e-9
    assert np.abs(ours.positions - pos).max() > 3.0  # they did move


def test_oracle_helbing_term(psf: Any) -> None:
    """HM95 pair forces against minus the gradient of pysocialforce's ``PedPedPotential``
    (its value function; central differences here, because its own ``grad_r_ab`` fails in
    1.1.2 on the tuple ``desired_directions`` returns) times its ``FieldOfView``."""
    mod, _ = psf
    su = mod.utils.stateutils
    pos, vel, goal = _scene(7, 8)
    pos = pos * 0.5  # closer: larger forces
    state = np.concatenate((pos, vel, goal), 1)
    pot = mod.PedPedPotential(DT, v0=2.1, sigma=0.3)
    r_ab = pot.r_ab(state)
    speeds = su.speeds(state)
    e = su.desired_directions(state)[0]
    h = 1e-6
    grad = np.stack(
        [
            (pot.value_r_ab(r_ab + dv, speeds, e) - pot.value_r_ab(r_ab - dv, speeds, e)) / (2 * h)
            for dv in (np.array([[[h, 0.0]]]), np.array([[[0.0, h]]]))
        ],
        axis=-1,
    )
    f_ab = -grad
    w = mod.fieldofview.FieldOfView(phi=100.0, out_of_view_factor=0.5)(e, -f_ab)[..., None]
    theirs = w * f_ab
    ours = _ours(pos, vel, goal, 0.3, interaction="helbing", helbing_step_time=DT)
    n = len(pos)
    rel = pos[:, None] - pos[None]
    rel[np.arange(n), np.arange(n)] = 1e9
    from navkit.crowds.social_force import helbing_force

    fx, fy = helbing_force(
        rel,
        np.broadcast_to(speeds[None, :], (n, n)),
        np.broadcast_to(e[None, :, :], (n, n, 2)),
        np.broadcast_to(e[:, None, :], (n, n, 2)),
        ours.params,
    )
    mine = np.stack((fx, fy), axis=-1)
    mask = ~np.eye(n, dtype=bool)
    scale = np.abs(theirs[mask]).max()
    assert scale > 0.1
    np.testing.assert_allclose(mine[mask], theirs[mask], atol=1e-6 * scale)
    # The group's summed agent term is the same sum.
    summed = ours.forces(AgentContext(bounds=(-1e3, -1e3, 1e3, 1e3)))["agents"]
    np.testing.assert_allclose(summed, theirs[mask].reshape(n, n - 1, 2).sum(1), atol=1e-6 * scale)
