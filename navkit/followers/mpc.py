"""Kinematic-bicycle model predictive control path follower (follower id ``mpc``).

Model. The state is ``(x, y, theta, v_prev, delta_prev)`` (pose [m, m, rad] and the
previously applied speed [m/s] and steering [rad]), the control ``(v, delta)`` held for one
control period ``dt``; the prediction is the exact arc of :func:`navkit.robot.integrate`
(heading change ``phi = v dt tan(delta) / L``, chord ``v dt sinc(phi / 2)``, sinc by its
series). Constraints: the robot's speed range, ``|delta| <= max_steer``, the acceleration
and braking limits ``-b dt <= v - v_prev <= a dt`` and the steering-rate limit
``|delta - delta_prev| <= rate dt``, the first step starting from the measured speed and
steering, so every planned input is one the actuators can execute (Rajamani 2012, ch. 2;
Kong et al. 2015 for the kinematic model in MPC).

Reference. Path mode: from the robot's projection on the path (the host updates
:class:`~navkit.paths.TrackedPath`), reference points are laid along the path at a speed
profile under the robot's cruise speed for the path (its own speed, capped by the robot's
maximum), a lateral-acceleration limit on curves ``v <= sqrt(a_lat / kappa)``, the stop at
the goal ``v <= sqrt(2 b s_left)`` and the acceleration limit from the current speed; beyond
the end of an intermediate path the reference continues as the plan's ``extension`` says
(straight along its final heading by default, or along its end curvature). Timed mode
(``timed=auto`` and the plan has ``times``): the reference is the plan's pose at the time
since the plan was handed over plus ``k dt`` (a timed trajectory, e.g. TEB's band).

Cost. Per step, the position error expressed in the reference's frame, ``w_lon e_lon^2 +
w_lat e_lat^2``, plus ``w_heading (1 - cos e_theta)``, speed tracking ``w_v (v - v_ref)^2``,
steering against the path's feed-forward ``w_delta (delta - delta_ref)^2`` and input rates
``w_dv dv^2 + w_ddelta ddelta^2``. The terminal cost is the LQR cost-to-go ``e^T P e`` of the
error dynamics linearised about straight driving at ``lqr_speed`` (``e = (e_lon, e_lat,
e_theta)``, inputs speed and steering deviations), discretised with ``control.c2d`` (zero-
order hold) and solved with ``control.dlqr`` (python-control), so a short horizon behaves
like an infinite one near the path.

Solver. Built once per robot in CasADi (``Opti``, stage-ordered for fatrop's structure
detection) and turned into a function that returns what the solver reached; each call is
warm-started from the previous solution shifted by one step. ``solver``: ``fatrop``
(default; interior point, about 8 iterations a step), ``sqp`` (CasADi's SQP method with OSQP
on the Hessian made convex by eigenvalue reflection, about 2 iterations a step) or
``ipopt``. A solve that fails never drives the robot: the command comes from the previous
solution shifted by one step (while one is left), otherwise the robot brakes; failures are
counted in :attr:`MpcFollower.stats` and the last solve's details are in
:attr:`MpcFollower.last_info`; failed solves also set ``FollowerCommand.status``,
which the host counts in the episode.
"""

from __future__ import annotations

import bisect
import functools
import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from navkit.config import require
from navkit.geometry import FloatArray, wrap_angle
from navkit.paths import TrackedPath
from navkit.planning import Follower, FollowerCommand
from navkit.robot import RobotConfig, RobotState, integrate

NX = 5  # x, y, theta, v_prev, delta_prev
NU = 2  # v, delta
NR = 5  # reference per step: x, y, theta, v_ref, delta_ref


@dataclass(frozen=True)
class MpcConfig:
    """Options of :class:`MpcFollower`."""

    horizon: int = 15
    """Prediction steps (of the control period)."""
    solver: Literal["fatrop", "sqp", "ipopt"] = "fatrop"
    """NLP solver."""
    max_iter: int = 30
    """Iteration cap per solve."""
    mu_init: float = 1e-3
    """Initial barrier parameter of fatrop/IPOPT (small: solves start warm)."""
    w_lon: float = 2.0
    """Along-track error weight [1/m^2]."""
    w_lat: float = 30.0
    """Cross-track error weight [1/m^2]."""
    w_heading: float = 2.0
    """Heading error weight (on 1 - cos)."""
    w_v: float = 1.0
    """Speed tracking weight [s^2/m^2]."""
    w_delta: float = 0.05
    """Steering deviation from the path's feed-forward [1/rad^2]."""
    w_dv: float = 1.0
    """Speed change per step [s^2/m^2]."""
    w_ddelta: float = 0.5
    """Steering change per step [1/rad^2]."""
    lqr_terminal: bool = True
    """Use the LQR cost-to-go (python-control) as terminal cost; else the stage weights."""
    lqr_speed: float = 0.0
    """Speed [m/s] of the LQR linearisation; 0 uses half the robot's maximum."""
    max_lateral_accel: float = 0.8
    """Lateral acceleration limit of the speed profile [m/s^2]."""
    stop_decel: float = 0.8
    """Deceleration [m/s^2] planned for the stop at the goal."""
    creep_speed: float = 0.05
    """Smallest reference speed [m/s] until the end of the path is reached."""
    end_tolerance: float = 0.02
    """A path is done when less than this arc length [m] remains."""
    timed: Literal["auto", "never"] = "auto"
    """``auto``: track a plan's ``times`` when it has them; ``never``: always the path."""

    def __post_init__(self) -> None:
        require(self.horizon >= 2, "horizon", "must be >= 2")
        require(self.max_iter >= 1, "max_iter", "must be >= 1")
        require(self.mu_init > 0, "mu_init", "must be positive")
        for name in ("w_lon", "w_lat", "w_heading", "w_v", "w_delta", "w_dv", "w_ddelta"):
            require(getattr(self, name) >= 0, name, "must be >= 0")
        require(self.lqr_speed >= 0, "lqr_speed", "must be >= 0")
        require(self.max_lateral_accel > 0, "max_lateral_accel", "must be positive")
        require(self.stop_decel > 0, "stop_decel", "must be positive")
        require(self.creep_speed >= 0, "creep_speed", "must be >= 0")
        require(self.end_tolerance >= 0, "end_tolerance", "must be >= 0")


def _chord(phi: Any) -> Any:
    """sin(phi / 2) / (phi / 2) by its series (|phi| <= 1: error < 1e-5)."""
    p2 = phi * phi
    return 1.0 - p2 / 24.0 + p2 * p2 / 1920.0


def lqr_terminal_weight(robot: RobotConfig, cfg: MpcConfig) -> FloatArray:
    """The 3x3 LQR cost-to-go ``P`` of the path-error dynamics (module docstring)."""
    import control

    v = cfg.lqr_speed if cfg.lqr_speed > 0 else 0.5 * robot.max_speed
    L = robot.wheelbase
    # e = (e_lon, e_lat, e_theta); u = (v - v_ref, delta - delta_ref), about straight driving.
    A = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, v], [0.0, 0.0, 0.0]])
    B = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, v / L]])
    sysd = control.c2d(control.ss(A, B, np.eye(3), np.zeros((3, 2))), robot.dt, method="zoh")
    # w_heading multiplies (1 - cos e) ~ e^2 / 2.
    Q = np.diag([cfg.w_lon, cfg.w_lat, 0.5 * cfg.w_heading])
    R = np.diag([max(cfg.w_v, 1e-6), max(cfg.w_delta, 1e-6)])
    _K, P, _E = control.dlqr(sysd, Q, R)
    return np.asarray(P, dtype=float)


class MpcProblem:
    """The tracking OCP, built once per robot (module docstring).

    Immutable once built (every solve gets all its inputs), so copies share it: a deep copy
    of a follower (one per robot in self-play) keeps the same compiled function."""

    def __deepcopy__(self, memo: dict[int, Any]) -> MpcProblem:
        return self

    def __init__(self, robot: RobotConfig, cfg: MpcConfig, P: FloatArray | None) -> None:
        import casadi as ca

        N = cfg.horizon
        L, dt = robot.wheelbase, robot.dt
        self.N = N
        opti = ca.Opti()
        p_x0 = opti.parameter(NX)
        p_ref = opti.parameter(NR, N)  # column k-1 is the reference of state k
        X = [opti.variable(NX)]
        U = []
        cost: Any = 0

        def err(x: Any, r: Any) -> tuple[Any, Any, Any]:
            c, s = ca.cos(r[2]), ca.sin(r[2])
            dx, dy = x[0] - r[0], x[1] - r[1]
            return c * dx + s * dy, -s * dx + c * dy, x[2] - r[2]

        for k in range(N):
            x = X[k]
            u = opti.variable(NU)
            U.append(u)
            xn = opti.variable(NX)
            X.append(xn)
            v, d = u[0], u[1]
            ds = v * dt
            phi = ds * ca.tan(d) / L
            ch = ds * _chord(phi)
            opti.subject_to(
                xn
                == ca.vertcat(
                    x[0] + ch * ca.cos(x[2] + phi / 2),
                    x[1] + ch * ca.sin(x[2] + phi / 2),
                    x[2] + phi,
                    v,
                    d,
                )
            )
            if k == 0:
                opti.subject_to(x == p_x0)
            opti.subject_to(opti.bounded(robot.min_speed, v, robot.max_speed))
            opti.subject_to(opti.bounded(-robot.max_steer, d, robot.max_steer))
            opti.subject_to(opti.bounded(-robot.max_decel * dt, v - x[3], robot.max_accel * dt))
            opti.subject_to(
                opti.bounded(-robot.max_steer_rate * dt, d - x[4], robot.max_steer_rate * dt)
            )
            r = p_ref[:, k]
            cost += (
                cfg.w_v * (v - r[3]) ** 2
                + cfg.w_delta * (d - r[4]) ** 2
                + cfg.w_dv * (v - x[3]) ** 2
                + cfg.w_ddelta * (d - x[4]) ** 2
            )
            if k >= 1:  # state k's tracking error, reference column k - 1
                e_lon, e_lat, e_th = err(x, p_ref[:, k - 1])
                cost += (
                    cfg.w_lon * e_lon**2 + cfg.w_lat * e_lat**2 + cfg.w_heading * (1 - ca.cos(e_th))
                )
        e_lon, e_lat, e_th = err(X[N], p_ref[:, N - 1])
        if P is not None:
            e = ca.vertcat(e_lon, e_lat, ca.sin(e_th))
            cost += ca.mtimes([e.T, ca.DM(P), e])
        else:
            cost += cfg.w_lon * e_lon**2 + cfg.w_lat * e_lat**2 + cfg.w_heading * (1 - ca.cos(e_th))
        opti.minimize(cost)
        if cfg.solver == "fatrop":
            opti.solver(
                "fatrop",
                {
                    "expand": True,
                    "structure_detection": "auto",
                    "print_time": False,
                    "fatrop": {
                        "print_level": 0,
                        "tol": 1e-6,
                        "max_iter": cfg.max_iter,
                        "mu_init": cfg.mu_init,
                    },
                },
            )
        elif cfg.solver == "sqp":
            opti.solver(
                "sqpmethod",
                {
                    "expand": True,
                    "qpsol": "osqp",
                    "qpsol_options": {
                        "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6},
                        "error_on_fail": False,
                    },
                    "print_header": False,
                    "print_iteration": False,
                    "print_status": False,
                    "print_time": False,
                    "max_iter": cfg.max_iter,
                    "error_on_fail": False,
                    # The Lagrangian Hessian is indefinite away from the path; OSQP needs a
                    # convex QP.
                    "convexify_strategy": "eigen-reflect",
                },
            )
        else:
            opti.solver(
                "ipopt",
                {
                    "expand": True,
                    "print_time": False,
                    "ipopt": {
                        "print_level": 0,
                        "sb": "yes",
                        "max_iter": cfg.max_iter,
                        "mu_init": cfg.mu_init,
                        "warm_start_init_point": "yes",
                    },
                },
            )
        Xm, Um = ca.horzcat(*X), ca.horzcat(*U)
        self.n_g = opti.ng
        self._fn = opti.to_function(
            "mpc", [p_x0, p_ref, Xm, Um, opti.lam_g], [Xm, Um, opti.lam_g, opti.f]
        )

    def solve(
        self, x0: FloatArray, ref: FloatArray, X: FloatArray, U: FloatArray, lam: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, dict[str, Any]]:
        """One solve; returns states ``(N+1, 5)``, controls ``(N, 2)``, multipliers and
        stats (``success``, ``iter_count``, ``return_status``, ``wall_time`` [s])."""
        t0 = time.perf_counter()
        try:
            Xs, Us, lam_s, _f = self._fn(x0, ref.T, X.T, U.T, lam)
        except RuntimeError as e:  # a QP solver that errors out (OSQP) is a failed solve
            nan = np.full((self.N + 1, NX), np.nan)
            return (
                nan,
                np.full((self.N, NU), np.nan),
                lam,
                {
                    "success": False,
                    "iter_count": -1,
                    "return_status": f"error: {str(e).splitlines()[-1][:200]}",
                    "wall_time": time.perf_counter() - t0,
                },
            )
        wall = time.perf_counter() - t0
        st = self._fn.stats()
        return (
            np.array(Xs).T.copy(),
            np.array(Us).T.copy(),
            np.array(lam_s).ravel(),
            {
                "success": bool(st.get("success", False)),
                "iter_count": int(st.get("iter_count", -1)),
                "return_status": str(st.get("return_status", "")),
                "wall_time": wall,
            },
        )


@functools.lru_cache(maxsize=8)
def _built_problem(robot: RobotConfig, cfg: MpcConfig) -> MpcProblem:
    """The OCP built for ``(robot, cfg)``, shared by every follower in the process (the
    harness builds a fresh follower per episode; :class:`MpcProblem` is immutable)."""
    P = lqr_terminal_weight(robot, cfg) if cfg.lqr_terminal else None
    return MpcProblem(robot, cfg, P)


class MpcFollower(Follower):
    """Kinematic-bicycle MPC that tracks a path or a timed trajectory (module docstring)."""

    Config = MpcConfig
    config: MpcConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._problem: MpcProblem | None = None
        self.stats: dict[str, int] = {"solves": 0, "failures": 0, "brakes": 0}
        self.last_info: dict[str, Any] = {}

    def _reset(self, robot: RobotConfig) -> None:
        self._problem = _built_problem(robot, self.config)  # once per robot/config/process
        self.stats = {"solves": 0, "failures": 0, "brakes": 0}
        self.last_info = {}
        self._sol: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._sol_age = 0
        self._path_id: int | None = None
        self._steps_on_path = 0
        self._kappa: FloatArray = np.zeros(0)
        self._kappa_signed: FloatArray = np.zeros(0)
        self._vcap: FloatArray = np.zeros(0)

    def new_path(self, path: TrackedPath) -> None:
        self._path_id = id(path)
        self._steps_on_path = 0
        self._kappa_signed = _vertex_curvature(path)
        self._kappa = np.abs(self._kappa_signed)
        self._vcap = self._speed_caps(path)
        d = np.diff(path.xy, axis=0)
        heading = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(1)
        self._lists = (
            path.s.tolist(),
            path.xy[:, 0].tolist(),
            path.xy[:, 1].tolist(),
            np.append(heading, heading[-1]).tolist(),
            self._vcap.tolist(),
            self._kappa_signed.tolist(),
        )

    # -- reference -----------------------------------------------------------------------
    def _speed_caps(self, path: TrackedPath) -> FloatArray:
        """Speed cap [m/s] at each path vertex: the robot's cruise speed for the path,
        the lateral-acceleration limit, and a backward pass so the reference can brake
        (at ``stop_decel``) in time for every later cap."""
        cfg, robot = self.config, self.robot
        v0 = robot.cruise_speed(path.plan.speed)
        with np.errstate(divide="ignore"):
            cap = np.minimum(v0, np.sqrt(cfg.max_lateral_accel / np.maximum(self._kappa, 1e-9)))
        ds = np.diff(path.s)
        for i in range(len(cap) - 2, -1, -1):
            cap[i] = min(cap[i], math.sqrt(cap[i + 1] ** 2 + 2.0 * cfg.stop_decel * ds[i]))
        return cap

    def _path_reference(self, state: RobotState, path: TrackedPath, goal_end: bool) -> FloatArray:
        cfg, robot = self.config, self.robot
        N, dt, L = cfg.horizon, robot.dt, robot.wheelbase
        ref = np.zeros((N, NR))
        sl, xs, ys, hs, caps, kaps = self._lists
        n = len(sl)
        length = path.length
        k_end = path.end_curvature() if path.plan.extension == "arc" else 0.0
        s = path.progress
        v = state.v
        creep = robot.cruise_speed(cfg.creep_speed)
        for k in range(N):
            i = min(max(bisect.bisect_right(sl, s) - 1, 0), n - 2)
            seg = sl[i + 1] - sl[i]
            t = 0.0 if seg <= 0 else min(max((s - sl[i]) / seg, 0.0), 1.0)
            cap = caps[i] + t * (caps[i + 1] - caps[i])
            if goal_end:
                left = max(length - s, 0.0)
                cap = min(cap, math.sqrt(2.0 * cfg.stop_decel * left))
                if left > cfg.end_tolerance:
                    cap = max(cap, creep)
            v = max(min(cap, v + robot.max_accel * dt), v - robot.max_decel * dt, 0.0)
            s += v * dt
            if s <= length or goal_end:
                sc = min(s, length)
                i = min(max(bisect.bisect_right(sl, sc) - 1, 0), n - 2)
                seg = sl[i + 1] - sl[i]
                t = 0.0 if seg <= 0 else (sc - sl[i]) / seg
                px = xs[i] + t * (xs[i + 1] - xs[i])
                py = ys[i] + t * (ys[i + 1] - ys[i])
                ph = hs[i]
                kap = kaps[i + 1] if s <= length else 0.0
            else:  # beyond an intermediate path's end: continue as the plan's extension says
                px, py, ph = path.extended_point(s, robot.max_curvature)
                kap = 0.0
                if path.plan.extension == "arc":
                    kap = max(-robot.max_curvature, min(robot.max_curvature, k_end))
            ref[k] = (px, py, ph, v, math.atan(L * kap))
        return ref

    def _timed_reference(self, path: TrackedPath) -> FloatArray:
        assert path.times is not None
        N, dt = self.config.horizon, self.robot.dt
        t = path.times
        tau = self._steps_on_path * dt + dt * np.arange(1, N + 1)
        x = np.interp(tau, t, path.poses[:, 0])
        y = np.interp(tau, t, path.poses[:, 1])
        th = np.unwrap(path.poses[:, 2])
        h = np.interp(tau, t, th)
        tau0 = np.concatenate(([self._steps_on_path * dt], tau))
        px = np.interp(tau0, t, path.poses[:, 0])
        py = np.interp(tau0, t, path.poses[:, 1])
        v = np.minimum(np.hypot(np.diff(px), np.diff(py)) / dt, self.robot.max_speed)
        dh = np.diff(np.interp(tau0, t, th))
        with np.errstate(divide="ignore", invalid="ignore"):
            kap = np.where(v * dt > 1e-6, dh / (v * dt), 0.0)
        delta = np.arctan(self.robot.wheelbase * kap)
        return np.column_stack((x, y, h, v, delta))

    # -- command -------------------------------------------------------------------------
    def command(
        self, state: RobotState, path: TrackedPath, goal_is_path_end: bool
    ) -> FollowerCommand:
        cfg, robot = self.config, self.robot
        if self._path_id != id(path):
            self.new_path(path)
        if path.remaining <= cfg.end_tolerance:
            self._steps_on_path += 1
            return FollowerCommand(0.0 if goal_is_path_end else state.v, state.delta, True)
        timed = cfg.timed == "auto" and path.times is not None
        ref = (
            self._timed_reference(path)
            if timed
            else self._path_reference(state, path, goal_is_path_end)
        )
        # Heading references continuous with the robot's heading (no 2 pi jumps).
        ref[:, 2] = (
            state.theta
            + np.unwrap(np.concatenate(([0.0], [wrap_angle(a - state.theta) for a in ref[:, 2]])))[
                1:
            ]
        )
        x0 = np.array([state.x, state.y, state.theta, state.v, state.delta])
        X, U, lam = self._guess(x0, ref)
        assert self._problem is not None
        Xs, Us, lam_s, info = self._problem.solve(x0, ref, X, U, lam)
        self._steps_on_path += 1
        self.stats["solves"] += 1
        info["timed"] = timed
        ok = info["success"] and np.isfinite(Us).all() and _feasible(Us, x0, robot)
        if ok:
            self._sol = (Xs, Us, lam_s)
            self._sol_age = 0
            self.last_info = info
            return FollowerCommand(float(Us[0, 0]), float(Us[0, 1]), False)
        self.stats["failures"] += 1
        self._sol_age += 1
        info["fallback"] = "previous"
        if self._sol is not None and self._sol_age < len(self._sol[1]):
            u = self._sol[1][self._sol_age]
            self.last_info = info
            return FollowerCommand(float(u[0]), float(u[1]), False, status="solver_failed")
        self._sol = None
        self.stats["brakes"] += 1
        info["fallback"] = "brake"
        self.last_info = info
        return FollowerCommand(0.0, state.delta, False, status="solver_failed")

    def _guess(self, x0: FloatArray, ref: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        assert self._problem is not None
        N = self.config.horizon
        if self._sol is not None and self._sol_age == 0:
            _Xp, Up, lam = self._sol
            U = np.vstack((Up[1:], Up[-1:]))
        else:
            U = np.column_stack((ref[:, 3], ref[:, 4]))
            lam = np.zeros(self._problem.n_g)
        X = np.zeros((N + 1, NX))
        X[0] = x0
        for k in range(N):
            x, y, th = integrate(
                X[k, 0], X[k, 1], X[k, 2], U[k, 0], U[k, 1], self.robot.wheelbase, self.robot.dt
            )
            X[k + 1] = (x, y, th, U[k, 0], U[k, 1])
        return X, U, lam


def _feasible(U: FloatArray, x0: FloatArray, robot: RobotConfig, tol: float = 1e-5) -> bool:
    """Whether controls ``U`` respect the robot's limits from state ``x0``."""
    dt = robot.dt
    v, d = U[:, 0], U[:, 1]
    vp = np.concatenate(([x0[3]], v[:-1]))
    dp = np.concatenate(([x0[4]], d[:-1]))
    return bool(
        (v <= robot.max_speed + tol).all()
        and (v >= robot.min_speed - tol).all()
        and (np.abs(d) <= robot.max_steer + tol).all()
        and (v - vp <= robot.max_accel * dt + tol).all()
        and (vp - v <= robot.max_decel * dt + tol).all()
        and (np.abs(d - dp) <= robot.max_steer_rate * dt + tol).all()
    )


def _vertex_curvature(path: TrackedPath) -> FloatArray:
    """Signed curvature [1/m] at each vertex of the path (heading change over the mean
    adjacent segment length; 0 at the ends)."""
    xy = path.xy
    k = np.zeros(len(xy))
    if len(xy) >= 3:
        d = np.diff(xy, axis=0)
        h = np.arctan2(d[:, 1], d[:, 0])
        dh = (np.diff(h) + np.pi) % (2 * np.pi) - np.pi
        ds = 0.5 * (np.hypot(d[:-1, 0], d[:-1, 1]) + np.hypot(d[1:, 0], d[1:, 1]))
        k[1:-1] = dh / np.maximum(ds, 1e-9)
    return k
