"""MPC follower: tracking error bounds on analytic paths, input bounds, fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit.config import ConfigError
from navkit.followers.mpc import MpcFollower, lqr_terminal_weight
from navkit.paths import TrackedPath
from navkit.planning import PathPlan
from navkit.robot import AckermannRobot, RobotConfig, RobotState

pytest.importorskip("casadi")

ROBOT = RobotConfig()


@pytest.fixture(scope="module")
def mpc() -> MpcFollower:
    f = MpcFollower()
    f.reset(ROBOT)
    return f


def _cross_track(xy: np.ndarray, x: float, y: float) -> float:
    """Distance [m] from (x, y) to the polyline ``xy``."""
    a, b = xy[:-1], xy[1:]
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / (ab**2).sum(1), 0, 1)
    px, py = a[:, 0] + t * ab[:, 0], a[:, 1] + t * ab[:, 1]
    return float(np.hypot(px - x, py - y).min())


def _drive(
    f: MpcFollower,
    poses: np.ndarray,
    start: RobotState,
    steps: int,
    goal_end: bool = True,
    times: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Closed loop on the simulator's robot; checks every command against the limits."""
    f.reset(ROBOT)
    tp = TrackedPath(PathPlan(poses, times))
    f.new_path(tp)
    robot = AckermannRobot(ROBOT, start)
    xte, states, t = [], [], []
    dt = ROBOT.dt
    for k in range(steps):
        tp.update(robot.state.x, robot.state.y)
        st = robot.state
        cmd = f.command(st, tp, goal_end)
        if cmd.done:
            break
        # Every command is executable: within range, acceleration and steering-rate limits.
        assert ROBOT.min_speed - 1e-6 <= cmd.v <= ROBOT.max_speed + 1e-6
        assert abs(cmd.delta) <= ROBOT.max_steer + 1e-6
        assert -ROBOT.max_decel * dt - 1e-6 <= cmd.v - st.v <= ROBOT.max_accel * dt + 1e-6
        assert abs(cmd.delta - st.delta) <= ROBOT.max_steer_rate * dt + 1e-6
        v, d = robot.step(cmd.v, cmd.delta)
        assert v == pytest.approx(cmd.v, abs=1e-6) and d == pytest.approx(cmd.delta, abs=1e-6)
        xte.append(_cross_track(tp.xy, robot.state.x, robot.state.y))
        states.append(robot.state.pose)
        t.append((k + 1) * dt)
    return {"xte": np.array(xte), "states": np.array(states), "t": np.array(t)}


def test_lqr_terminal_weight_solves_the_riccati_equation() -> None:
    from scipy.linalg import solve_discrete_are

    f = MpcFollower()
    P = lqr_terminal_weight(ROBOT, f.config)
    assert np.allclose(P, P.T)
    assert (np.linalg.eigvalsh(P) > 0).all()
    import control

    v = 0.5 * ROBOT.max_speed
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, v], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, v / ROBOT.wheelbase]])
    d = control.c2d(control.ss(A, B, np.eye(3), np.zeros((3, 2))), ROBOT.dt)
    c = f.config
    Q = np.diag([c.w_lon, c.w_lat, 0.5 * c.w_heading])
    R = np.diag([c.w_v, c.w_delta])
    assert np.allclose(P, solve_discrete_are(d.A, d.B, Q, R), rtol=1e-6)


def test_straight_line_from_an_offset(mpc: MpcFollower) -> None:
    poses = np.column_stack((np.linspace(0, 5, 101), np.zeros(101), np.zeros(101)))
    out = _drive(mpc, poses, RobotState(0.0, 0.1, 0.0), 200)
    xte = out["xte"]
    assert xte[out["t"] >= 2.0].max() < 0.03
    assert xte[out["t"] >= 4.0].max() < 0.005
    # Stops at the end of a goal path.
    end = out["states"][-1]
    assert math.hypot(end[0] - 5.0, end[1]) < 0.05
    assert mpc.stats["failures"] == 0


def test_circle_of_radius_one(mpc: MpcFollower) -> None:
    a = np.linspace(0.0, 2 * math.pi, 400)
    poses = np.column_stack((np.sin(a), 1.0 - np.cos(a), a))  # starts at origin heading +x
    out = _drive(mpc, poses, RobotState(0.0, 0.0, 0.0), 300)
    assert out["xte"].max() < 0.03
    assert len(out["xte"]) > 80  # went (nearly) all the way round
    assert mpc.stats["failures"] == 0


def test_lane_change(mpc: MpcFollower) -> None:
    x = np.linspace(0.0, 6.0, 241)
    y = np.where(x < 2.0, 0.0, np.where(x > 3.5, 0.5, 0.25 * (1 - np.cos(math.pi * (x - 2) / 1.5))))
    th = np.arctan2(np.gradient(y), np.gradient(x))
    out = _drive(mpc, np.column_stack((x, y, th)), RobotState(0.0, 0.0, 0.0), 250)
    assert out["xte"].max() < 0.05
    assert out["states"][-1][0] > 5.8


def test_timed_trajectory_is_tracked_in_time(mpc: MpcFollower) -> None:
    """A trajectory at 0.3 m/s: the robot follows it in time, not at full speed."""
    n = 101
    x = np.linspace(0.0, 3.0, n)
    times = x / 0.3
    poses = np.column_stack((x, np.zeros(n), np.zeros(n)))
    out = _drive(mpc, poses, RobotState(0.0, 0.0, 0.0), 60, times=times)
    t, xs = out["t"], out["states"][:, 0]
    late = t >= 2.0
    assert np.abs(xs[late] - 0.3 * t[late]).max() < 0.05


def test_solver_options_track_too() -> None:
    poses = np.column_stack((np.linspace(0, 4, 81), np.zeros(81), np.zeros(81)))
    for solver in ("sqp", "ipopt"):
        f = MpcFollower(solver=solver, horizon=10)
        out = _drive(f, poses, RobotState(0.0, 0.1, 0.0), 120)
        assert out["xte"][out["t"] >= 3.0].max() < 0.03, solver
        assert f.stats["failures"] == 0, solver


def test_failed_solves_fall_back_and_are_counted() -> None:
    """With a one-iteration cap the interior-point solver never converges: every command
    then comes from the previous solution or a brake, and every failure is counted."""
    f = MpcFollower(max_iter=1, horizon=10)
    poses = np.column_stack((np.linspace(0, 4, 81), np.zeros(81), np.zeros(81)))
    out = _drive(f, poses, RobotState(0.0, 0.0, 0.0), 20)
    assert f.stats["failures"] == f.stats["solves"] == len(out["t"])
    assert f.stats["brakes"] == f.stats["failures"]  # no converged solution to fall back on
    assert f.last_info["fallback"] == "brake"
    assert np.allclose(out["states"][:, :2], 0.0)  # braking from rest: never moved


def test_bad_options_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="horizon"):
        MpcFollower(horizon=1)
    with pytest.raises(ConfigError, match="solver"):
        MpcFollower(solver="osqp")


def test_contract_checker() -> None:
    from navkit.check import check_follower

    check_follower(MpcFollower())
