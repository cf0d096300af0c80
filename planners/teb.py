"""TEB-like local trajectory optimiser in CasADi (planner ids ``teb`` and ``teb_path``).

Algorithm. A timed elastic band (Roesmann et al. 2012, 2017): a sequence of ``N + 1`` poses
with a free time interval between consecutive poses, optimised for total time and
smoothness under the robot's limits, re-solved every control period (receding horizon).
The literal TEB form (poses and intervals as variables, non-holonomic consistency as an
equality between consecutive poses) has a non-unique distribution of the intervals and
converges badly (see ``/work/shared/notes/dependencies.md``); this implementation uses the
equivalent optimal-control form with per-interval controls, as in Roesmann's later OCP
formulation (Roesmann et al. 2015, "Timed-Elastic-Bands for time-optimal point-to-point
nonlinear model predictive control"):

* state per pose ``s_k = (x, y, theta, v_prev, delta_prev, dt_prev, t)``: pose [m, m, rad],
  the previous interval's speed [m/s], steering angle [rad] and duration [s] (carried so
  difference terms stay stage-separable), and the pose's time [s];
* control per interval ``u_k = (v, delta, dt)``: speed and front-wheel angle held for the
  interval, and its duration;
* dynamics: the exact kinematic-bicycle arc of :func:`navkit.robot.integrate`: heading
  change ``phi = v dt tan(delta) / L``, chord ``v dt sinc(phi / 2)`` along
  ``theta + phi / 2`` (sinc by its 5th-order series, error below 1e-5 for ``|phi| <= 1``);
* constraints: ``0 <= v <= v_max`` (``min_speed`` if the robot reverses), ``|delta| <=
  max_steer`` (so curvature ``<= tan(max_steer) / L``), acceleration ``-b dt <= v - v_prev
  <= a dt``, steering rate ``|delta - delta_prev| <= rate dt``, ``dt_min <= dt <= dt_max``;
  the first interval is the control period and starts from the measured speed and
  steering, so its controls are exactly what the robot can execute; clearance: the
  footprint is covered by ``n_discs`` discs along the body (:func:`footprint_discs`) and
  every disc of every pose keeps ``margin`` [m] from static obstacles (boxes are covered by
  discs, :func:`rect_discs`) and from the arena walls, and ``agent_margin`` [m] from agents
  predicted with constant velocity to the pose's time ``t_k`` (a decision variable, so the
  band can wait for or pass ahead of a pedestrian);
* cost: ``w_time sum dt + w_dv sum (v - v_prev)^2 + w_ddelta sum (delta - delta_prev)^2 +
  w_ddt sum (dt - dt_prev)^2`` (the last is TEB's remedy for the interval degeneracy) plus a
  terminal ``w_goal |p_N - g|^2 + w_heading (1 - cos(theta_N - theta_g)) + w_stop v_N^2``
  (``w_stop`` only when the local goal is the final goal).

Each pose gets ``n_slots`` obstacle slots, filled every cycle with the obstacles and agents
nearest to that pose of the initial guess (empty slots are inert); after a solve the band
is re-checked against *all* obstacles, and a miss triggers one re-selection and re-solve.

Solver. The problem is built once per robot configuration (the first ``reset``; copies
share it) as a CasADi ``Opti`` with parameters (robot state, local goal, slot obstacles,
walls) and turned into a function (``Opti.to_function``) that returns what the solver
reached, with the solver's stats. The default solver is fatrop (variables and constraints
created in stage order so ``structure_detection='auto'`` finds the OCP structure);
``solver=ipopt`` selects IPOPT. Every cycle is warm-started from the previous band shifted
by one interval and re-simulated from the measured state, with a small initial barrier
parameter (``warm_mu_init``); fatrop 1.1.8 (casadi 3.8) takes no dual guess, IPOPT gets the
previous multipliers. Time cap: IPOPT stops at ``max_wall_time = time_cap`` (default the
control period); fatrop has no time option (and ignores iteration callbacks), so it is
capped by ``max_iter`` (60, at 0.5-1 ms per iteration here), which keeps results
independent of the machine's speed (deterministic); a solve that ends after the cap is
flagged in ``info["over_time"]``. With ``jit=true`` the problem's functions (constraints,
their Jacobian, the Lagrangian's Hessian: about half of a warm solve) run as machine code
compiled once per problem and machine (:mod:`navkit.planners.casadi_jit`), with the same
results. An initialisation solves up to four cold candidates (see below), so it can take a
few control periods.

Failures. A solve that does not converge, or whose band violates a constraint, is never
passed on: the status is ``TIMEOUT`` (iteration or time limit) or ``SOLVER_FAILED``, the
command comes from the last feasible band at the current time (if it is still
collision-free against the current observation), otherwise the robot brakes (speed 0,
steering held). After ``SOLVER_FAILED`` the next cycle re-initialises; after ``TIMEOUT`` it
continues from the unconverged iterate (never executed), real-time-iteration style, and
re-initialises after three failed cycles in a row. Where the robot is already closer than
the margin to an obstacle or wall (possible at the start: scenarios only guarantee no
contact, and the disc covers over-approximate), that obstacle's clearance requirement is
relaxed to the current distance less 5 mm, so the band may move away or along it but not
closer.

Initialisation and homotopy classes. On a (re)initialisation the band is solved from up to
four initial guesses: the last feasible band shifted, the straight line to the local goal,
and detours left and right of the obstacle that blocks it first (TEB's homotopy-class
exploration, Roesmann et al. 2017); the best converged, feasible band is kept. A candidate
that is infeasible within its first two intervals ends the search (no guess can help).

Global route and local goal. The local goal lies ``lookahead`` [m] ahead of the robot's
projection on a global route: by default (``route=ompl``) an OMPL Dubins path around the
static obstacles seen so far (:mod:`navkit.planners.ompl_planner`), replanned when newly
seen obstacles block it, as move_base's global planner would do (that cycle pays one OMPL
plan, tens of ms); ``route=straight`` uses the segment to the goal (the local goal is then
slid along the route out of obstacles). Under a host route (``Observation.route``: the
host's global planner on the known map, :mod:`navkit.routes`) TEB plans no route of its own:
it places its local goal ``lookahead`` ahead on the host's route, follows the host's re-plans
(a new route array), and takes the route's end as the final goal (``obs.goal`` is then only
the host's sub-goal, which moves every step).

Information. The planner uses what the robot senses: the observation's static obstacles
and agents (positions and velocities) within sensor range; the route planner remembers
every static obstacle seen. ``oracle=true`` gives it the whole map.

Output. ``teb`` (``kind = "command"``) applies the first interval's speed and steering every
control period (replanning at 10 Hz); the band behind it is in ``info["trajectory"]``. With
``hold`` [s] it re-solves only when the band has been followed that long or is no longer
valid: in between it commands the band's control of the current time, while the robot is
within ``hold_tolerance`` of where the band puts it and the band ahead keeps its clearance
to the current observation (``info["held"]``).
``teb_path`` (:class:`TebPathPlanner`, ``kind = "path"``) hands the timed band (poses and
times) to a follower and replans every ``replan_period`` [s] (default 0.2 s). Two ids are
needed because ``Planner.kind`` is a class attribute.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from navkit.planners.global_route import (
    FootprintGrid,
    ObstacleMemory,
    Route,
    footprint_discs,
    rect_discs,
)

from navkit.config import require
from navkit.geometry import EMPTY_CIRCLES, FloatArray, wrap_angle
from navkit.planning import (
    CommandPlan,
    Observation,
    PathPlan,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.robot import RobotConfig

NX = 7  # x, y, theta, v_prev, delta_prev, dt_prev, t
NU = 3  # v, delta, dt
SLOT = 5  # cx, cy, vx, vy, r_eff (obstacle radius + disc radius + margin)
_INERT = 5.0  # an empty slot sits this far [m] from its pose with r_eff = 0
_RELAX = 0.005  # [m] how much closer than now the robot may get where it is inside a margin


@dataclass(frozen=True)
class TebConfig:
    """Options of :class:`TebPlanner` / :class:`TebPathPlanner`."""

    n_intervals: int = 30
    """Number of band intervals N (N + 1 poses)."""
    dt_min: float = 0.05
    """Shortest interval [s] (after the first, which is the control period)."""
    dt_max: float = 0.25
    """Longest interval [s]."""
    lookahead: float = 2.5
    """Distance [m] of the local goal beyond the robot's projection on the route."""
    margin: float = 0.05
    """Clearance [m] of the footprint discs to static obstacles and walls."""
    agent_margin: float = 0.15
    """Clearance [m] of the footprint discs to predicted agents."""
    n_discs: int = 3
    """Discs covering the footprint."""
    n_slots: int = 4
    """Obstacle/agent slots per pose."""
    rect_cell: float = 0.15
    """Cell size [m] of the disc cover of boxes."""
    solver: Literal["fatrop", "ipopt"] = "fatrop"
    """NLP solver."""
    max_iter: int = 60
    """Iteration cap of a warm solve (fatrop's time cap; 0.5-1 ms per iteration here)."""
    max_iter_cold: int = 60
    """Iteration cap of a cold (initialisation) solve."""
    time_cap: float = 0.0
    """Solver wall-time cap [s] (IPOPT); 0 = the control period."""
    tol: float = 1e-6
    """Solver tolerance."""
    warm_mu_init: float = 1e-4
    """Initial barrier parameter of warm solves (a small value keeps the warm start close
    to the central path)."""
    warm_bound_push: float = 1e-2
    """Initial-point push off the bounds of warm solves (fatrop's ``bound_push``)."""
    jit: bool = False
    """Compile the problem's functions to machine code (CasADi's jit through the system C
    compiler, :mod:`navkit.planners.casadi_jit`) and keep them in navkit's disk cache
    (:func:`navkit.io.cache_dir`): the first planner of a problem on a machine compiles for
    about a minute, later ones load the result in about a second. The solves are the same
    to the last bit; ``plan()`` takes about 30 % less CPU time (docs/benchmarks.md, TEB)."""
    homotopy: bool = True
    """On (re)initialisation, also try detours left and right of the blocking obstacle."""
    keep_band: bool = False
    """On (re)initialisation, keep the last feasible band (shifted to now) when its cold
    re-solve succeeds, without solving the other candidates: the current homotopy class is
    kept while it stays feasible (TEB's class hysteresis in its simplest form). Off: every
    candidate is solved and the cheapest feasible one wins."""
    route: Literal["ompl", "straight"] = "ompl"
    """Global route: an OMPL path around seen static obstacles, or the straight segment."""
    w_time: float = 1.0
    w_goal: float = 20.0
    w_heading: float = 0.2
    w_stop: float = 5.0
    w_dv: float = 1.0
    w_ddelta: float = 0.1
    w_ddt: float = 10.0
    replan_period: float = 0.2
    """[s] Replanning period of ``teb_path`` (``teb`` replans every control period unless
    ``hold`` is set)."""
    hold: float = 0.0
    """[s] ``teb`` only: after a successful solve, follow that band for up to this long
    without solving while it stays valid (0: solve every control period). Valid: the robot
    is within ``hold_tolerance`` of where the band puts it now, and the band ahead keeps
    its clearance to the current observation's obstacles and agents (constant-velocity
    prediction from now) and to the walls; otherwise the planner solves at once."""
    hold_tolerance: float = 0.02
    """[m], and [rad] for the heading: how far the robot may be off its band under ``hold``."""
    oracle: bool = False
    """See the whole map instead of the sensed part."""

    def __post_init__(self) -> None:
        require(self.n_intervals >= 3, "n_intervals", "must be >= 3")
        require(0 < self.dt_min <= self.dt_max, "dt_min", "must satisfy 0 < dt_min <= dt_max")
        require(self.lookahead > 0, "lookahead", "must be positive")
        require(self.margin >= 0, "margin", "must be >= 0")
        require(self.agent_margin >= 0, "agent_margin", "must be >= 0")
        require(self.n_discs >= 1, "n_discs", "must be >= 1")
        require(self.n_slots >= 1, "n_slots", "must be >= 1")
        require(self.rect_cell > 0, "rect_cell", "must be positive")
        require(self.max_iter >= 1, "max_iter", "must be >= 1")
        require(self.max_iter_cold >= 1, "max_iter_cold", "must be >= 1")
        require(self.time_cap >= 0, "time_cap", "must be >= 0")
        require(self.tol > 0, "tol", "must be positive")
        require(self.warm_mu_init > 0, "warm_mu_init", "must be positive")
        require(self.warm_bound_push > 0, "warm_bound_push", "must be positive")
        for name in ("w_time", "w_goal", "w_heading", "w_stop", "w_dv", "w_ddelta", "w_ddt"):
            require(getattr(self, name) >= 0, name, "must be >= 0")
        require(self.replan_period > 0, "replan_period", "must be positive")
        require(self.hold >= 0, "hold", "must be >= 0")
        require(self.hold_tolerance > 0, "hold_tolerance", "must be positive")


@dataclass
class Band:
    """A solved (or guessed) band: states ``(N + 1, 7)`` and controls ``(N, 3)``."""

    X: FloatArray
    U: FloatArray
    cost: float = math.inf
    lam: FloatArray | None = None

    def poses(self) -> FloatArray:
        return self.X[:, :3]

    def times(self) -> FloatArray:
        return self.X[:, 6]


@dataclass
class Obstacles:
    """Everything the band must avoid this cycle: discs with velocities and the clearance
    radius ``r_eff`` (obstacle radius + footprint disc radius + margin)."""

    centres: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    velocities: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    r_eff: FloatArray = field(default_factory=lambda: np.zeros(0))
    owner: FloatArray = field(default_factory=lambda: np.zeros(0))
    """Index of the source object of each disc (a box's cover discs share one)."""
    walls: FloatArray = field(default_factory=lambda: np.array([-1e3, -1e3, 1e3, 1e3]))
    """(xmin, ymin, xmax, ymax) [m] for the disc centres (wall shrunk by radius + margin)."""


def _chord(phi: Any) -> Any:
    """sin(phi / 2) / (phi / 2) by its series (|phi| <= 1: error < 1e-5)."""
    p2 = phi * phi
    return 1.0 - p2 / 24.0 + p2 * p2 / 1920.0


class TebOcp:
    """The band's optimal-control problem, built once (module docstring).

    Immutable once built (every solve gets all its inputs), so copies share it: a deep copy
    of a planner (one per robot in self-play) keeps the same compiled functions."""

    def __deepcopy__(self, memo: dict[int, Any]) -> TebOcp:
        return self

    def __init__(
        self,
        robot: RobotConfig,
        cfg: TebConfig,
        offsets: FloatArray,
        solver_options: dict[str, Any] | None = None,
    ) -> None:
        """Build the problem; ``solver_options`` are added to both solvers' options (the
        compile of :func:`_compiled_functions`)."""
        import casadi as ca

        self.robot = robot
        self.cfg = cfg
        self.offsets = np.asarray(offsets, dtype=float)
        N, K = cfg.n_intervals, cfg.n_slots
        L = robot.wheelbase
        self.N, self.K = N, K
        opti = ca.Opti()
        p_state = opti.parameter(5)  # x, y, theta, v, delta
        p_goal = opti.parameter(3)
        p_w = opti.parameter(3)  # w_goal, w_heading, w_stop
        p_slots = opti.parameter(SLOT * K, N)  # column k-1 serves pose k
        p_walls = opti.parameter(4)
        X = [opti.variable(NX)]
        U = []
        cost: Any = 0
        dtc = robot.dt

        outer = {int(np.argmin(self.offsets)), int(np.argmax(self.offsets))}

        def clearance(k: int, x: Any) -> None:
            rows = []
            for i, o in enumerate(self.offsets):
                cx = x[0] + o * ca.cos(x[2])
                cy = x[1] + o * ca.sin(x[2])
                for m in range(K):
                    sl = p_slots[m * SLOT : (m + 1) * SLOT, k - 1]
                    ox = sl[0] + sl[2] * x[6]
                    oy = sl[1] + sl[3] * x[6]
                    rows.append((cx - ox) ** 2 + (cy - oy) ** 2 - sl[4] ** 2)
                if i in outer:  # the walls' box is convex: the inner discs follow
                    opti.subject_to(opti.bounded(p_walls[0], cx, p_walls[2]))
                    opti.subject_to(opti.bounded(p_walls[1], cy, p_walls[3]))
            opti.subject_to(ca.vertcat(*rows) >= 0)

        for k in range(N):
            x = X[k]
            u = opti.variable(NU)
            U.append(u)
            xn = opti.variable(NX)
            X.append(xn)
            v, d, dt = u[0], u[1], u[2]
            ds = v * dt
            phi = ds * ca.tan(d) / L
            ch = ds * _chord(phi)
            f = ca.vertcat(
                x[0] + ch * ca.cos(x[2] + phi / 2),
                x[1] + ch * ca.sin(x[2] + phi / 2),
                x[2] + phi,
                v,
                d,
                dt,
                x[6] + dt,
            )
            opti.subject_to(xn == f)  # gap-closing constraint first (fatrop stage order)
            if k == 0:
                opti.subject_to(x[0:5] == p_state)
                opti.subject_to(x[5] == dtc)
                opti.subject_to(x[6] == 0)
                opti.subject_to(dt == dtc)
            else:
                opti.subject_to(opti.bounded(cfg.dt_min, dt, cfg.dt_max))
                clearance(k, x)
            opti.subject_to(opti.bounded(robot.min_speed, v, robot.max_speed))
            opti.subject_to(opti.bounded(-robot.max_steer, d, robot.max_steer))
            opti.subject_to(opti.bounded(-robot.max_decel * dt, v - x[3], robot.max_accel * dt))
            opti.subject_to(
                opti.bounded(-robot.max_steer_rate * dt, d - x[4], robot.max_steer_rate * dt)
            )
            cost += (
                cfg.w_time * dt
                + cfg.w_dv * (v - x[3]) ** 2
                + cfg.w_ddelta * (d - x[4]) ** 2
                + cfg.w_ddt * (dt - x[5]) ** 2
            )
        xN = X[N]
        clearance(N, xN)
        cost += (
            p_w[0] * ((xN[0] - p_goal[0]) ** 2 + (xN[1] - p_goal[1]) ** 2)
            + p_w[1] * (1 - ca.cos(xN[2] - p_goal[2]))
            + p_w[2] * xN[3] ** 2
        )
        opti.minimize(cost)
        self.time_cap = cfg.time_cap if cfg.time_cap > 0 else robot.dt
        Xm = ca.horzcat(*X)
        Um = ca.horzcat(*U)
        self.n_g = opti.ng
        self._fns: dict[bool, Any] = {}
        extra = solver_options or {}
        for cold in (True, False):
            max_iter = cfg.max_iter_cold if cold else cfg.max_iter
            if cfg.solver == "fatrop":
                fopts: dict[str, Any] = {"print_level": 0, "tol": cfg.tol, "max_iter": max_iter}
                if not cold:
                    fopts.update(mu_init=cfg.warm_mu_init, bound_push=cfg.warm_bound_push)
                opti.solver(
                    "fatrop",
                    {
                        "expand": True,
                        "structure_detection": "auto",
                        "print_time": False,
                        "fatrop": fopts,
                        **extra,
                    },
                )
            else:
                iopts: dict[str, Any] = {
                    "print_level": 0,
                    "sb": "yes",
                    "tol": cfg.tol,
                    "max_iter": max_iter,
                    "max_wall_time": self.time_cap,
                }
                if not cold:
                    iopts.update(
                        warm_start_init_point="yes",
                        mu_init=cfg.warm_mu_init,
                        warm_start_bound_push=cfg.warm_bound_push,
                        warm_start_mult_bound_push=cfg.warm_bound_push,
                    )
                opti.solver("ipopt", {"expand": True, "print_time": False, "ipopt": iopts, **extra})
            self._fns[cold] = opti.to_function(
                "teb",
                [p_state, p_goal, p_w, p_slots, p_walls, Xm, Um, opti.lam_g],
                [Xm, Um, opti.lam_g, opti.f],
            )
        if cfg.jit and solver_options is None:
            from navkit.planners.casadi_jit import compiled_functions

            fns = compiled_functions(
                "teb",
                ("cold", "warm"),
                _problem(robot, cfg, self.offsets),
                "navkit.planners.teb:_compiled_functions",
                (robot, cfg),
            )
            self._fns = {True: fns["cold"], False: fns["warm"]}

    def solve(
        self,
        state: FloatArray,
        goal: FloatArray,
        weights: FloatArray,
        slots: FloatArray,
        walls: FloatArray,
        guess: Band,
        cold: bool,
    ) -> tuple[Band, dict[str, Any]]:
        """One solve from ``guess``; returns the band reached and the solver's stats
        (``success``, ``iter_count``, ``return_status``, ``wall_time`` [s])."""
        max_iter = self.cfg.max_iter_cold if cold else self.cfg.max_iter
        fn = self._fns[cold]
        # fatrop (1.1.8 in casadi 3.8) ignores a dual guess; IPOPT warm-starts from it.
        lam = guess.lam if (guess.lam is not None and not cold) else np.zeros(self.n_g)
        t0 = time.perf_counter()
        Xs, Us, lam_s, f = fn(state, goal, weights, slots, walls, guess.X.T, guess.U.T, lam)
        wall = time.perf_counter() - t0
        st = fn.stats()
        band = Band(np.array(Xs).T.copy(), np.array(Us).T.copy(), float(f), np.array(lam_s).ravel())
        stats = {
            "success": bool(st.get("success", False)),
            "iter_count": int(st.get("iter_count", -1)),
            "return_status": str(st.get("return_status", "")),
            "wall_time": wall,
            "max_iter": max_iter,
        }
        return band, stats


@functools.lru_cache(maxsize=8)
def _built_ocp(robot: RobotConfig, cfg: TebConfig) -> TebOcp:
    """The problem built for ``(robot, cfg)``, shared by every planner in the process.

    The build (Opti graph, ``to_function``; about 1 s) was a third of a static16 episode:
    the harness builds a fresh planner per episode and self-play one per robot. The compiled
    functions are stateless between calls (every input, guess and multiplier included, is
    passed in), so sharing them does not change a result; tests/test_teb.py checks an
    episode is identical after the function has served another episode."""
    offsets, _ = footprint_discs(robot, cfg.n_discs)
    return TebOcp(robot, cfg, offsets)


def _problem(robot: RobotConfig, cfg: TebConfig, offsets: FloatArray) -> str:
    """What the compiled functions' cache key covers: this module's code (its syntax tree
    without docstrings) and the build's inputs (every option but ``jit``, including the ones
    the problem does not use, in the safe direction)."""
    import dataclasses

    from navkit.io import source_digest

    src = source_digest(__file__)
    cfg0 = dataclasses.replace(cfg, jit=False)
    return f"{src}\n{robot!r}\n{cfg0!r}\n{np.asarray(offsets, float).tolist()!r}"


def _compiled_functions(robot: RobotConfig, cfg: TebConfig) -> dict[str, Any]:
    """The problem of ``(robot, cfg)`` with its functions compiled (run by
    :mod:`navkit.planners.casadi_jit` in a child process)."""
    from navkit.planners.casadi_jit import jit_solver_options

    offsets, _ = footprint_discs(robot, cfg.n_discs)
    ocp = TebOcp(robot, cfg, offsets, solver_options=jit_solver_options())
    return {"cold": ocp._fns[True], "warm": ocp._fns[False]}


def _simulate(state: FloatArray, U: FloatArray, robot: RobotConfig) -> FloatArray:
    """States ``(N + 1, 7)`` of the band's model from ``state`` (x, y, theta, v, delta)
    under controls ``U (N, 3)`` (exact arcs)."""
    from navkit.robot import integrate

    X = np.zeros((len(U) + 1, NX))
    X[0] = [state[0], state[1], state[2], state[3], state[4], robot.dt, 0.0]
    for k, (v, d, dt) in enumerate(U):
        x, y, th = integrate(X[k, 0], X[k, 1], X[k, 2], v, d, robot.wheelbase, dt)
        X[k + 1] = [x, y, th, v, d, dt, X[k, 6] + dt]
    return X


class TebPlanner(Planner):
    """TEB-like optimiser that outputs a speed and steering command every control period
    (module docstring)."""

    kind: ClassVar[Literal["path", "command"]] = "command"
    Config = TebConfig
    config: TebConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.oracle = self.config.oracle
        self._ocp: TebOcp | None = None

    # -- episode -------------------------------------------------------------------------
    def _reset(self, ctx: PlannerContext) -> None:
        robot = ctx.robot
        cfg = self.config
        self.robot = robot
        self.offsets, self.disc_r = footprint_discs(robot, cfg.n_discs)
        self._ocp = _built_ocp(robot, cfg)  # the build: once per robot/config/process
        self.walls = bool(ctx.scenario.walls)
        self.memory = ObstacleMemory()
        self.route: Route | None = None
        self._route_version = -1
        self._route_goal: FloatArray | None = None
        self._band: Band | None = None  # warm start (last solution, converged)
        self._feasible: Band | None = None  # last feasible band
        self._age = 0  # control periods since _feasible was computed
        self._need_init = True
        self._fails = 0  # consecutive failed cycles
        self._seed = int(ctx.seed) * 1_000_003 + int(ctx.robot_index)
        self._n_route = 0  # OMPL route plans (none under a host route)
        self._host_poses: FloatArray | None = None  # the host route array last seen
        self._held_n = 0  # control periods the last solved band was held (``hold``)

    # -- obstacles and route -------------------------------------------------------------
    def _obstacles(self, obs: Observation) -> Obstacles:
        cfg = self.config
        r_b = self.disc_r
        circles = obs.circles.reshape(-1, 3)
        covers = [rect_discs(r[None], cfg.rect_cell) for r in obs.rects.reshape(-1, 5)]
        discs = [circles, *covers]
        static = np.concatenate(discs) if any(len(d) for d in discs) else EMPTY_CIRCLES
        ag = obs.agents
        owner = np.concatenate(
            [np.arange(len(circles))]
            + [np.full(len(c), len(circles) + i) for i, c in enumerate(covers)]
            + [len(circles) + len(covers) + np.arange(len(ag.positions))]
        ).astype(float)
        centres = np.concatenate((static[:, :2], ag.positions.reshape(-1, 2)))
        vel = np.concatenate((np.zeros((len(static), 2)), ag.velocities.reshape(-1, 2)))
        r_eff = np.concatenate((static[:, 2] + r_b + cfg.margin, ag.radii + r_b + cfg.agent_margin))
        if self.walls:
            xmin, ymin, xmax, ymax = obs.bounds
            e = r_b + cfg.margin
            walls = np.array([xmin + e, ymin + e, xmax - e, ymax - e])
        else:
            walls = np.array([-1e3, -1e3, 1e3, 1e3])
        # Where the robot is already closer than the margin (the scenario only guarantees a
        # collision-free start; the disc covers over-approximate), require only that it does
        # not get closer: otherwise the first poses, which cannot move far, are infeasible.
        st = obs.state
        here = self._disc_centres(np.array([[st.x, st.y, st.theta]]))[0]  # (D, 2)
        if len(centres):
            d0 = np.hypot(
                here[:, None, 0] - centres[None, :, 0], here[:, None, 1] - centres[None, :, 1]
            ).min(axis=0)
            r_eff = np.minimum(r_eff, np.maximum(d0 - _RELAX, 0.0))
        walls = np.array(
            [
                min(walls[0], here[:, 0].min() - _RELAX),
                min(walls[1], here[:, 1].min() - _RELAX),
                max(walls[2], here[:, 0].max() + _RELAX),
                max(walls[3], here[:, 1].max() + _RELAX),
            ]
        )
        return Obstacles(centres, vel, r_eff, owner, walls)

    def _update_route(self, obs: Observation) -> Route:
        cfg = self.config
        st = obs.state
        if obs.route is not None:
            return self._host_route(obs)
        changed = self.memory.add(obs.circles, obs.rects)
        goal = np.asarray(obs.goal, dtype=float)
        new_goal = self._route_goal is None or not np.allclose(goal, self._route_goal)
        if self.route is None or new_goal:
            self.route = Route.straight(np.array([st.x, st.y]), goal)
            self._route_goal = goal.copy()
            self._route_version = -1
        if cfg.route == "ompl" and (changed or self._route_version < 0):
            self._plan_route(obs)
        self.route.update(st.x, st.y)
        if self.route.distance_from(st.x, st.y) > 1.0:  # far off the route: start afresh
            self.route = Route.straight(np.array([st.x, st.y]), goal)
            if cfg.route == "ompl":
                self._plan_route(obs, force=True)
            self.route.update(st.x, st.y)
        return self.route

    def _host_route(self, obs: Observation) -> Route:
        """The host's global route (``obs.route``), taken as it is: TEB plans no route of its
        own under a host route. A new route array (the host re-planned) restarts the
        progress on it."""
        assert obs.route is not None
        st = obs.state
        if self._host_poses is not obs.route:
            self._host_poses = obs.route
            self.route = Route(obs.route)
            self._route_goal = np.asarray(obs.route[-1], dtype=float).copy()
        assert self.route is not None
        self.route.update(st.x, st.y)
        return self.route

    def _plan_route(self, obs: Observation, force: bool = False) -> None:
        from navkit.planners.ompl_planner import OmplConfig, planning_radius, solve

        assert self.route is not None
        ocfg = OmplConfig(margin=self.config.margin)
        grid = FootprintGrid(
            obs.bounds,
            self.memory.circles,
            self.memory.rects,
            self.offsets,
            self.disc_r,
            ocfg.margin,
            ocfg.resolution,
            walls=self.walls,
        )
        self._route_version = self.memory.version
        if not force and self._route_version >= 0 and self._n_route > 0:
            # Keep the current route while its remaining part stays valid.
            s0 = self.route.progress
            ahead = self.route.poses
            track_s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(ahead[:, :2], axis=0).T))))
            rest = ahead[track_s >= s0]
            if len(rest) and grid.valid_poses(rest, tight=True).all() and len(ahead) > 2:
                return
        st = obs.state
        res = solve(
            grid,
            np.array([st.x, st.y, st.theta]),
            np.asarray(obs.goal[:2], dtype=float),
            planning_radius(ocfg, self.robot),
            ocfg,
            seed=self._seed * 7_919 + self._n_route,
        )
        self._n_route += 1
        if res.poses is not None:
            self.route = Route(res.poses)

    def _local_goal(self, obs: Observation, route: Route, ob: Obstacles) -> tuple[FloatArray, bool]:
        goal, final = route.local_goal(self.config.lookahead)
        end = self._final_goal(obs)
        if final:
            g = end
            return np.array([g[0], g[1], goal[2]]), True
        # Slide a local goal that lies in an obstacle along the route until it is free.
        static = ob.velocities[:, 0] == 0
        static &= ob.velocities[:, 1] == 0
        c, r = ob.centres[static], ob.r_eff[static]
        for extra in np.arange(0.0, 2.0, 0.1):
            g, fin = route.local_goal(self.config.lookahead + extra)
            if fin:
                return np.array([end[0], end[1], g[2]]), True
            if len(c) == 0 or (np.hypot(*(c - g[:2]).T) > r).all():
                return g, False
        return goal, False

    @staticmethod
    def _final_goal(obs: Observation) -> FloatArray:
        """The episode's goal: the end of the host's route, else the observation's goal (under
        a host route ``obs.goal`` is only the host's sub-goal)."""
        if obs.route is not None:
            return np.asarray(obs.route[-1], dtype=float)
        return np.asarray(obs.goal, dtype=float)

    # -- initial guesses -----------------------------------------------------------------
    def _guess_through(self, state: FloatArray, waypoints: list[FloatArray]) -> Band:
        """A band along the polyline ``state -> waypoints`` at a cruise speed."""
        cfg, robot = self.config, self.robot
        N = cfg.n_intervals
        pts = np.vstack([state[None, :2]] + [w[None, :2] for w in waypoints])
        seg = np.hypot(*np.diff(pts, axis=0).T)
        s = np.concatenate(([0.0], np.cumsum(seg)))
        total = float(s[-1])
        v = 0.8 * robot.max_speed
        dt = np.full(N, min(max((total / v) / N, cfg.dt_min), cfg.dt_max))
        dt[0] = robot.dt
        t = np.concatenate(([0.0], np.cumsum(dt)))
        sk = np.minimum(t / max(t[-1], 1e-9) * total, total)
        x = np.interp(sk, s, pts[:, 0])
        y = np.interp(sk, s, pts[:, 1])
        seg_i = np.clip(np.searchsorted(s, sk, side="right") - 1, 0, len(seg) - 1)
        d = np.diff(pts, axis=0)
        heading = np.arctan2(d[:, 1], d[:, 0])[seg_i]
        heading = state[2] + np.array([wrap_angle(h - state[2]) for h in heading])
        heading[0] = state[2]
        vv = np.full(N, min(total / max(t[-1], 1e-9), robot.max_speed))
        X = np.zeros((N + 1, NX))
        X[:, 0], X[:, 1], X[:, 2] = x, y, heading
        X[0, 3], X[0, 4], X[0, 5], X[:, 6] = state[3], state[4], robot.dt, t
        X[1:, 3] = vv
        X[1:, 5] = dt
        U = np.column_stack((vv, np.zeros(N), dt))
        return Band(X, U)

    def _candidates(self, state: FloatArray, goal: FloatArray, ob: Obstacles) -> list[Band]:
        cands = [self._guess_through(state, [goal])]
        if not self.config.homotopy or len(ob.centres) == 0:
            return cands
        p0, p1 = state[:2], goal[:2]
        d = p1 - p0
        length = float(np.hypot(*d))
        if length < 1e-6:
            return cands
        u = d / length
        rel = ob.centres - p0
        along = rel @ u
        lateral = rel @ np.array([-u[1], u[0]])
        blocking = (along > 0) & (along < length) & (np.abs(lateral) < ob.r_eff)
        if not blocking.any():
            return cands
        idx = np.flatnonzero(blocking)
        j = int(idx[np.argmin(along[idx])])
        nrm = np.array([-u[1], u[0]])
        for side in (1.0, -1.0):
            w = ob.centres[j] + side * nrm * (ob.r_eff[j] + 0.15)
            cands.append(self._guess_through(state, [w, goal]))
        return cands

    def _shifted(self, band: Band, state: FloatArray, periods: int = 1) -> Band:
        """The band shifted forward in time by ``periods`` control periods (one interval for
        one period: the first interval is the control period), re-simulated from the
        measured state (so the guess is dynamically consistent)."""
        k = 1
        if periods > 1:
            t = band.X[:, 6]
            k = int(np.searchsorted(t, periods * self.robot.dt + 1e-6, side="right")) - 1
            k = min(max(k, 1), len(band.U) - 1)
        U = np.vstack((band.U[k:], np.repeat(band.U[-1:], k, axis=0)))
        U[0, 2] = self.robot.dt
        X = _simulate(state, U, self.robot)
        lam = band.lam
        return Band(X, U, band.cost, lam)

    # -- slots and checks ----------------------------------------------------------------
    def _disc_centres(self, X: FloatArray) -> FloatArray:
        """``(N + 1, n_discs, 2)`` disc centres of the band's poses."""
        c, s = np.cos(X[:, 2]), np.sin(X[:, 2])
        return np.stack(
            [np.column_stack((X[:, 0] + o * c, X[:, 1] + o * s)) for o in self.offsets], axis=1
        )

    def _margins(self, X: FloatArray, ob: Obstacles) -> FloatArray:
        """``(N + 1, M)`` min over discs of distance minus ``r_eff`` to every obstacle,
        with agents predicted to each pose's time."""
        cen = self._disc_centres(X)  # (P, D, 2)
        if len(ob.centres) == 0:
            return np.full((len(X), 0), np.inf)
        pos = ob.centres[None] + ob.velocities[None] * X[:, 6, None, None]  # (P, M, 2)
        d = np.hypot(
            cen[:, :, None, 0] - pos[:, None, :, 0], cen[:, :, None, 1] - pos[:, None, :, 1]
        )
        return d.min(axis=1) - ob.r_eff[None]

    def _slots(self, X: FloatArray, ob: Obstacles) -> FloatArray:
        N, K = self.config.n_intervals, self.config.n_slots
        slots = np.zeros((SLOT * K, N))
        # Inert slots: 5 m to the side of the pose, r_eff 0 (the constraint always holds).
        for m in range(K):
            slots[m * SLOT] = X[1:, 0] + _INERT
            slots[m * SLOT + 1] = X[1:, 1]
        if len(ob.centres) == 0:
            return slots
        marg = self._margins(X, ob)[1:]  # (N, M)
        order = np.argsort(marg, axis=1)[:, : 4 * K]
        per_owner = 2  # at most two discs of one box per pose: room for the other obstacles
        for k in range(N):
            used: dict[float, int] = {}
            m = 0
            for j in order[k]:
                if m >= K or marg[k, j] > 1.5:  # too far to matter within one re-solve
                    break
                o = float(ob.owner[j])
                if used.get(o, 0) >= per_owner:
                    continue
                used[o] = used.get(o, 0) + 1
                m += 1
                slots[(m - 1) * SLOT : m * SLOT, k] = (
                    ob.centres[j, 0],
                    ob.centres[j, 1],
                    ob.velocities[j, 0],
                    ob.velocities[j, 1],
                    ob.r_eff[j],
                )
        return slots

    def _violation(self, band: Band, state: FloatArray, ob: Obstacles) -> float:
        """Largest constraint violation [m or model units] of ``band`` against all
        obstacles, walls, limits and the model (0 for a feasible band)."""
        r = self.robot
        X, U = band.X, band.U
        viol = 0.0
        marg = self._margins(X, ob)[1:]
        if marg.size:
            viol = max(viol, float(-marg.min()))
        cen = self._disc_centres(X[1:]).reshape(-1, 2)
        w = ob.walls
        viol = max(
            viol,
            float(w[0] - cen[:, 0].min()),
            float(w[1] - cen[:, 1].min()),
            float(cen[:, 0].max() - w[2]),
            float(cen[:, 1].max() - w[3]),
        )
        v, d, dt = U[:, 0], U[:, 1], U[:, 2]
        vp = np.concatenate(([state[3]], v[:-1]))
        dp = np.concatenate(([state[4]], d[:-1]))
        viol = max(
            viol,
            float((v - r.max_speed).max()),
            float((r.min_speed - v).max()),
            float((np.abs(d) - r.max_steer).max()),
            float((v - vp - r.max_accel * dt).max()),
            float((vp - v - r.max_decel * dt).max()),
            float((np.abs(d - dp) - r.max_steer_rate * dt).max()),
            float(abs(dt[0] - r.dt)),
        )
        sim = _simulate(state, U, r)
        viol = max(viol, float(np.abs(sim[:, :2] - X[:, :2]).max()))
        return max(viol, 0.0)

    def _first_collision(self, band: Band, ob: Obstacles, tol: float = 1e-3) -> int:
        """Index of the first pose of ``band`` that violates a clearance or wall constraint
        by more than ``tol`` [m]; ``len(band.X)`` if none does."""
        X = band.X
        bad = np.zeros(len(X), dtype=bool)
        marg = self._margins(X, ob)
        if marg.size:
            bad |= marg.min(axis=1) < -tol
        cen = self._disc_centres(X)
        w = ob.walls
        bad |= (cen[:, :, 0] < w[0] - tol).any(1) | (cen[:, :, 1] < w[1] - tol).any(1)
        bad |= (cen[:, :, 0] > w[2] + tol).any(1) | (cen[:, :, 1] > w[3] + tol).any(1)
        bad[0] = False  # the measured pose is not constrained
        idx = np.flatnonzero(bad)
        return int(idx[0]) if len(idx) else len(X)

    # -- solving -------------------------------------------------------------------------
    def _solve_from(
        self,
        guess: Band,
        state: FloatArray,
        goal: FloatArray,
        weights: FloatArray,
        ob: Obstacles,
        cold: bool,
    ) -> tuple[Band, dict[str, Any], bool]:
        """Solve (and once re-solve with re-selected slots if the band hits an obstacle
        outside its slots); returns (band, stats, ok)."""
        assert self._ocp is not None
        slots = self._slots(guess.X, ob)
        band, stats = self._ocp.solve(state, goal, weights, slots, ob.walls, guess, cold)
        stats["violation"] = self._violation(band, state, ob)
        stats["resolved"] = 0
        tol = 1e-3
        for _ in range(2):  # slots re-selected around the band actually found
            if not (stats["success"] and stats["violation"] > tol):
                break
            slots = self._slots(band.X, ob)
            band2, stats2 = self._ocp.solve(state, goal, weights, slots, ob.walls, band, False)
            stats2["violation"] = self._violation(band2, state, ob)
            stats2["resolved"] = stats["resolved"] + 1
            stats2["iter_count"] += stats["iter_count"]
            stats2["wall_time"] += stats["wall_time"]
            band, stats = band2, stats2
        ok = bool(stats["success"]) and stats["violation"] <= tol
        if not ok:
            stats["first_collision"] = self._first_collision(band, ob)
        return band, stats, ok

    def _optimise(self, obs: Observation) -> tuple[PlanStatus, Band | None, dict[str, Any]]:
        """One planning cycle: the new band (None on failure) and the status."""
        cfg = self.config
        st = obs.state
        state = np.array([st.x, st.y, st.theta, st.v, st.delta])
        ob = self._obstacles(obs)
        route = self._update_route(obs)
        goal, final = self._local_goal(obs, route, ob)
        goal = np.array([goal[0], goal[1], state[2] + wrap_angle(goal[2] - state[2])])
        weights = np.array(
            [cfg.w_goal, cfg.w_heading if not final else 0.0, cfg.w_stop if final else 0.0]
        )
        assert self._ocp is not None
        t0 = time.perf_counter()
        info: dict[str, Any] = {"local_goal": goal.tolist(), "final_goal": final}
        best: tuple[Band, dict[str, Any]] | None = None
        last_stats: dict[str, Any] = {}
        last_band: Band | None = None
        if not self._need_init and self._band is not None:
            guess = self._shifted(self._band, state, 1 + self._held_n)
            band, stats, ok = self._solve_from(guess, state, goal, weights, ob, False)
            last_band, last_stats = band, stats
            if ok:
                best = (band, stats)
            info["warm"] = True
        else:
            info["warm"] = False
            cands = self._candidates(state, goal, ob)
            feasible = self._feasible if self._age < cfg.n_intervals - 1 else None
            if feasible is not None:
                cands.insert(0, self._shifted(feasible, state))
            info["n_candidates"] = len(cands)
            # Every candidate is solved (no wall-clock cut-off: the result must not depend on
            # the machine's speed), so an initialisation may take several capped solves;
            # with keep_band the last feasible band (the first candidate) ends it if it solves.
            kept = cfg.keep_band and feasible is not None
            for i, guess in enumerate(cands):
                band, stats, ok = self._solve_from(guess, state, goal, weights, ob, True)
                if ok and (best is None or band.cost < best[0].cost):
                    best = (band, stats)
                if ok and kept and i == 0:
                    info["candidates_skipped"] = len(cands) - 1
                    break
                if not ok and (last_band is None or stats["violation"] < last_stats["violation"]):
                    last_band, last_stats = band, stats
                if not ok and stats["first_collision"] <= 2:
                    # Infeasible within the first two intervals: so close to the robot (and
                    # so constrained by its limits) that another initial guess will not help.
                    info["candidates_skipped"] = len(cands) - i - 1
                    break
        info["solve_time"] = time.perf_counter() - t0
        info["over_time"] = info["solve_time"] > self._ocp.time_cap
        if best is not None:
            band, stats = best
            info.update(
                iterations=stats["iter_count"],
                cost=band.cost,
                violation=stats["violation"],
                resolved=stats["resolved"],
            )
            self._band = band
            self._feasible = band
            self._age = 0
            self._need_init = False
            self._fails = 0
            return PlanStatus.OK, band, info
        info.update(
            iterations=last_stats.get("iter_count"),
            solver_status=last_stats.get("return_status"),
            violation=last_stats.get("violation"),
        )
        hit_limit = last_stats.get("iter_count", 0) >= last_stats.get("max_iter", 1 << 30) or (
            "Time" in str(last_stats.get("return_status", ""))
            or "Iterations" in str(last_stats.get("return_status", ""))
        )
        self._fails += 1
        if (
            hit_limit
            and last_band is not None
            and np.isfinite(last_band.X).all()
            and (self._fails < 3)
        ):
            # Out of iterations or time: the iterate is not used, but the next cycle goes
            # on from it (real-time iteration style) instead of starting cold again.
            self._band = last_band
            self._need_init = False
        else:
            self._band = None
            self._need_init = True
        status = PlanStatus.TIMEOUT if hit_limit else PlanStatus.SOLVER_FAILED
        return status, None, info

    def _fallback_band(self, obs: Observation) -> Band | None:
        """The last feasible band from ``_age`` control periods after it was computed
        (the part still ahead in time), if it is still collision-free; None otherwise."""
        if self._feasible is None:
            return None
        band = self._feasible
        tau = self._age * self.robot.dt
        t = band.X[:, 6]
        k = int(np.searchsorted(t, tau + 1e-9, side="right")) - 1
        if k >= len(band.U) - 1:
            return None
        X = band.X[k:].copy()
        X[:, 6] = np.maximum(X[:, 6] - tau, 0.0)
        shifted = Band(X, band.U[k:].copy())
        marg = self._margins(X[1:], self._obstacles(obs))
        if marg.size and marg.min() < -1e-3:
            return None
        return shifted

    def _held(self, obs: Observation) -> PlanResult | None:
        """Under ``hold``: the command of the band last solved, if it is still valid (see
        :class:`TebConfig`); None when the planner must solve."""
        cfg = self.config
        band = self._feasible
        if cfg.hold <= 0 or band is None or band is not self._band or self._need_init:
            return None
        tau = self._age * self.robot.dt
        if tau >= cfg.hold - 1e-9 or (obs.route is not None and obs.route is not self._host_poses):
            return None
        t = band.X[:, 6]
        k = int(np.searchsorted(t, tau + 1e-6, side="right")) - 1  # t[1] = dt to 1e-6
        if k >= len(band.U) - 1:
            return None
        from navkit.robot import integrate

        v, d = float(band.U[k, 0]), float(band.U[k, 1])
        x, y, th = integrate(
            band.X[k, 0], band.X[k, 1], band.X[k, 2], v, d, self.robot.wheelbase, tau - t[k]
        )
        st = obs.state
        tol = cfg.hold_tolerance
        if math.hypot(st.x - x, st.y - y) > tol or abs(wrap_angle(st.theta - th)) > tol:
            return None
        # The band from now: the pose it predicts, then its poses ahead (times from now).
        now = band.X[k].copy()
        now[0], now[1], now[2], now[6] = x, y, th, tau
        X = np.vstack((now[None], band.X[k + 1 :]))
        X[:, 6] -= tau
        if self._first_collision(Band(X, band.U[k:]), self._obstacles(obs)) < len(X):
            return None
        self._held_n += 1
        self._age += 1
        return PlanResult(PlanStatus.OK, CommandPlan(v, d), {"held": True, "band_age": tau})

    def _plan(self, obs: Observation) -> PlanResult:
        held = self._held(obs)
        if held is not None:
            return held
        status, band, info = self._optimise(obs)
        self._held_n = 0
        if band is not None:
            self._age = 1
            info["trajectory"] = band.poses().copy()  # for plots: the band behind the command
            return PlanResult(status, CommandPlan(float(band.U[0, 0]), float(band.U[0, 1])), info)
        fb = self._fallback_band(obs)
        self._age += 1
        if fb is not None:
            info["fallback"] = "previous_band"
            return PlanResult(status, CommandPlan(float(fb.U[0, 0]), float(fb.U[0, 1])), info)
        info["fallback"] = "brake"
        return PlanResult(status, CommandPlan(0.0, obs.state.delta), info)


class TebPathPlanner(TebPlanner):
    """The same optimiser handing its timed band to a follower (``teb_path``)."""

    kind = "path"

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.replan_period = self.config.replan_period
        self._plan_time = 0.0

    def _plan(self, obs: Observation) -> PlanResult:
        status, band, info = self._optimise(obs)
        if band is not None:
            self._age = 0
            self._plan_time = obs.time
        else:
            # Control periods since the last feasible band was computed.
            self._age = round((obs.time - self._plan_time) / self.robot.dt)
            band = self._fallback_band(obs)
            info["fallback"] = "previous_band" if band is not None else "none"
            if band is None:
                return PlanResult(status, None, info)
        return PlanResult(status, PathPlan(band.poses().copy(), band.times().copy()), info)
