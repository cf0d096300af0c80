"""OMPL sampling planner for the car-like robot (planner id ``ompl``).

Algorithm. The robot's configuration space SE(2) with the forward-only Dubins metric
(Dubins 1957; ``ob.DubinsStateSpace``) or the Reeds-Shepp metric (Reeds and Shepp 1990;
``ob.ReedsSheppStateSpace``, only for robots that reverse, ``min_speed < 0``), searched by an
asymptotically optimal sampling planner minimising path length: RRT* (Karaman and Frazzoli
2011), Informed RRT* (Gammell et al. 2014) or BIT* (Gammell et al. 2015, the default). Every
Dubins/Reeds-Shepp segment between two states is made of arcs of the planning turning radius
and straight lines, so the path's curvature never exceeds ``1 / turning_radius``.

Turning radius. The robot's minimum turning radius is ``L / tan(max_steer)`` = 0.2 m by
default. Planning at exactly that radius leaves a follower no authority to correct errors
(and the steering-rate limit forbids jumping to full lock), so the planner uses
``radius_factor x`` the minimum (1.5 x: 0.3 m) unless ``turning_radius`` sets it directly.

Validity. The footprint is covered by three discs (:func:`footprint_discs`); a state is
valid when the discs keep ``margin`` [m] from every static obstacle and wall and
``agent_margin`` [m] from every agent, looked up in a precomputed grid
(:class:`~navkit.planners.global_route.FootprintGrid`; exact distances at the nodes,
threshold raised by the lookup error, so lookups are conservative). Within
``relax_radius`` of the start and of the goal the margin is dropped (the robot may already
be closer than the margin to something and must still plan away). Motions are checked
every ``motion_step`` [m] of the space's metric; between two checked states a disc centre
moves at most ``motion_step / 2 (1 + o / R)`` (0.017 m by default, ``o`` the largest disc
offset), the most the clearance can dip below the margin between checks.

Information. The planner uses what the robot senses: the static obstacles of each
observation (within sensor range) are accumulated in a map (:class:`ObstacleMemory`); the
agents are those in the current observation, at their current positions; with
``agent_horizon`` > 0 each agent also blocks its constant-velocity track over that many
seconds (discs along ``p + v t``, ``0 <= t <= agent_horizon``, at most one radius apart), a
swept region rather than a time-indexed one: the planner is geometric, so it keeps out of
where an agent will be at any time within the horizon. With ``oracle=true`` the observation
carries the whole map from the start.

Replanning. The host asks for a new path when the current one is finished, every
``replan_period`` [s] (default 2 s; 0 turns the period off), and when :meth:`wants_replan`
says so: the next ``check_distance`` [m] of the current path collides with a newly seen
static obstacle or agent (checked every control step, at most one such replan per
``min_replan_interval`` [s]). A periodic replan keeps the remaining old path unless the new
path is shorter than ``keep_ratio`` x its length (no dithering between equivalent routes).
No solution within the budget gives ``PlanStatus.NO_PATH`` (the host keeps the old path, if
any); an invalid start or goal gives ``NO_PATH`` at once, with the reason in ``info``.

Termination and determinism. With ``termination="iterations"`` (the default) the planner
stops ``improve_iterations`` termination-condition polls after the first solution, or after
``max_iterations`` polls; ``time_budget`` [s] is a hard wall-clock cap on top
(``info["budget_hit"]`` says when it, not the count, stopped the search: only then is the
result timing-dependent). ``termination="time"`` stops ``improve_time`` [s] after the first
solution instead. OMPL seeds every random generator from one process-wide seed generator
(``ompl.util.RNG.setSeed``); re-seeding it after generators exist logs an error but does
re-seed it, and every plan creates a fresh planner, so the planner re-seeds immediately
before each plan with a seed derived from (episode seed, robot index, plan number,
``seed`` option): the same episode gives the same paths in any process, in any order.
Nothing else in the process may create OMPL generators concurrently (no threads).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from navkit.planners.global_route import FootprintGrid, ObstacleMemory, footprint_discs

from navkit.config import ConfigError, require
from navkit.geometry import FloatArray, wrap_angle
from navkit.planning import (
    Observation,
    PathPlan,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.robot import RobotConfig

PlannerName = Literal["rrtstar", "informed_rrtstar", "bitstar"]
SpaceName = Literal["dubins", "reeds_shepp"]


@dataclass(frozen=True)
class OmplConfig:
    """Options of :class:`OmplPlanner` (and of :func:`solve`)."""

    planner: PlannerName = "bitstar"
    """Sampling planner: ``rrtstar``, ``informed_rrtstar`` or ``bitstar``."""
    space: SpaceName = "dubins"
    """``dubins`` (forward only) or ``reeds_shepp`` (needs a reversing robot)."""
    turning_radius: float = 0.0
    """Planning turning radius [m]; 0 uses ``radius_factor`` x the robot's minimum."""
    radius_factor: float = 1.5
    """Planning radius as a multiple of the robot's minimum turning radius (>= 1)."""
    margin: float = 0.05
    """Clearance [m] of the footprint discs to static obstacles and walls."""
    agent_margin: float = 0.15
    """Clearance [m] of the footprint discs to agents (at their current positions)."""
    relax_radius: float = 0.3
    """Within this distance [m] of the start and goal the margins are dropped."""
    resolution: float = 0.02
    """Footprint grid spacing [m]."""
    motion_step: float = 0.02
    """Motion validation step [m] (along the space's metric)."""
    time_budget: float = 0.5
    """Hard wall-clock cap of one plan [s]."""
    termination: Literal["iterations", "time"] = "iterations"
    """``iterations``: deterministic poll counts; ``time``: wall-clock improvement time."""
    max_iterations: int = 20000
    """Termination-condition polls without a solution before giving up."""
    improve_iterations: int = 100
    """Polls after the first solution (path improvement), ``iterations`` mode."""
    improve_time: float = 0.05
    """Improvement time [s] after the first solution, ``time`` mode."""
    replan_period: float = 2.0
    """[s] Replan at least this often (0: only when the path is done or invalid)."""
    check_distance: float = 2.5
    """Path length [m] ahead checked against new obstacles and agents every step."""
    min_replan_interval: float = 0.5
    """[s] At most one invalid-path replan per this interval."""
    keep_ratio: float = 0.9
    """A periodic replan replaces a still-valid path only if shorter than this fraction."""
    path_step: float = 0.05
    """Spacing [m] of the output poses."""
    use_agents: bool = True
    """Add the observed agents to the validity checker when planning."""
    agent_horizon: float = 1.0
    """[s] Block each agent's constant-velocity track over this horizon, not only its
    current disc (0: current positions only; module docstring, Information). 1 s: among 8
    robots SUCC 0.217 -> 0.642 against 0 on 100 paired scenes, at longer paths
    (docs/NOTES.md, OMPL among moving agents)."""
    oracle: bool = False
    """See the whole map (static obstacles and agents) instead of the sensed part."""
    seed: int = 0
    """Added to the per-plan seed (see the module docstring)."""

    def __post_init__(self) -> None:
        require(self.turning_radius >= 0, "turning_radius", "must be >= 0")
        require(self.radius_factor >= 1.0, "radius_factor", "must be >= 1")
        require(self.margin >= 0, "margin", "must be >= 0")
        require(self.agent_margin >= 0, "agent_margin", "must be >= 0")
        require(self.relax_radius >= 0, "relax_radius", "must be >= 0")
        require(self.resolution > 0, "resolution", "must be positive")
        require(self.motion_step > 0, "motion_step", "must be positive")
        require(self.time_budget > 0, "time_budget", "must be positive")
        require(self.max_iterations > 0, "max_iterations", "must be positive")
        require(self.improve_iterations >= 0, "improve_iterations", "must be >= 0")
        require(self.improve_time >= 0, "improve_time", "must be >= 0")
        require(self.replan_period >= 0, "replan_period", "must be >= 0")
        require(self.check_distance >= 0, "check_distance", "must be >= 0")
        require(self.min_replan_interval >= 0, "min_replan_interval", "must be >= 0")
        require(0 < self.keep_ratio <= 1, "keep_ratio", "must be in (0, 1]")
        require(self.path_step > 0, "path_step", "must be positive")
        require(
            math.isfinite(self.agent_horizon) and self.agent_horizon >= 0,
            "agent_horizon",
            "must be a finite number >= 0",
        )


@dataclass
class SolveResult:
    """Outcome of :func:`solve`."""

    status: PlanStatus
    poses: FloatArray | None
    """``(N, 3)`` poses [m, m, rad] from the start to the goal, or None."""
    info: dict[str, Any]


def planning_radius(cfg: OmplConfig, robot: RobotConfig) -> float:
    """The turning radius [m] the planner uses (module docstring)."""
    r = (
        cfg.turning_radius
        if cfg.turning_radius > 0
        else cfg.radius_factor * (robot.min_turning_radius)
    )
    if r < robot.min_turning_radius - 1e-12:
        raise ConfigError(
            f"turning_radius: {r} m is below the robot's minimum {robot.min_turning_radius:.4f} m"
        )
    return r


def seed_ompl(seed: int) -> None:
    """Re-seed OMPL's process-wide seed generator (silencing the error it logs when
    generators already exist; the re-seed takes effect regardless)."""
    from ompl import util as ou

    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) % (2**31 - 1) + 1)  # OMPL ignores 0
    finally:
        ou.setLogLevel(level)


def solve(
    grid: FootprintGrid,
    start: FloatArray,
    goal_xy: FloatArray,
    radius: float,
    cfg: OmplConfig,
    seed: int,
    goal_headings: int = 8,
) -> SolveResult:
    """Plan from ``start`` (x, y, theta) to any heading at ``goal_xy`` (x, y).

    The goal is a set of ``goal_headings`` states at the goal position (headings evenly
    spaced), the valid ones kept, so the planner may arrive from any side. Returns
    ``NO_PATH`` (never raises) when the start or every goal state is invalid or nothing is
    found within the budget.
    """
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    t0 = time.perf_counter()
    ou.setLogLevel(ou.LogLevel.LOG_ERROR)
    xmin, ymin, xmax, ymax = grid.bounds
    space: Any = (
        ob.DubinsStateSpace(radius, False)
        if cfg.space == "dubins"
        else ob.ReedsSheppStateSpace(radius)
    )
    b = ob.RealVectorBounds(2)
    b.setLow(0, xmin)
    b.setLow(1, ymin)
    b.setHigh(0, xmax)
    b.setHigh(1, ymax)
    space.setBounds(b)
    ss = og.SimpleSetup(space)
    si = ss.getSpaceInformation()
    checker = grid.checker(
        relax=[(float(start[0]), float(start[1])), (float(goal_xy[0]), float(goal_xy[1]))],
        relax_radius=cfg.relax_radius,
    )
    ss.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(min(cfg.motion_step / space.getMaximumExtent(), 1.0))
    s0 = space.allocState()
    s0.setX(float(start[0]))
    s0.setY(float(start[1]))
    s0.setYaw(wrap_angle(float(start[2])))  # SO(2) bounds are [-pi, pi)
    info: dict[str, Any] = {"planner": cfg.planner, "radius": radius}
    if not checker(s0):
        info["reason"] = "invalid_start"
        return SolveResult(PlanStatus.NO_PATH, None, info)
    goal = ob.GoalStates(si)
    n_goals = 0
    for k in range(goal_headings):
        g = space.allocState()
        g.setX(float(goal_xy[0]))
        g.setY(float(goal_xy[1]))
        g.setYaw(-math.pi + 2 * math.pi * k / goal_headings)
        if checker(g):
            goal.addState(g)
            n_goals += 1
    if n_goals == 0:
        info["reason"] = "invalid_goal"
        return SolveResult(PlanStatus.NO_PATH, None, info)
    seed_ompl(seed)
    planner: Any
    if cfg.planner == "rrtstar":
        planner = og.RRTstar(si)
    elif cfg.planner == "informed_rrtstar":
        planner = og.InformedRRTstar(si)
    else:
        planner = og.BITstar(si)
    ss.setStartState(s0)
    ss.setGoal(goal)
    ss.setPlanner(planner)  # start, goal and planner set: setup() is safe (no SIGSEGV)
    ss.setup()
    polls = [0, -1]  # total polls, poll index of the first solution
    first_time = [math.inf]
    budget_hit = [False]
    t_start = time.perf_counter()
    deadline = t_start + cfg.time_budget
    by_iter = cfg.termination == "iterations"

    def stop() -> bool:
        polls[0] += 1
        now = time.perf_counter()
        if now >= deadline:
            budget_hit[0] = True
            return True
        if polls[1] < 0:
            if math.isfinite(planner.bestCost().value()):
                polls[1] = polls[0]
                first_time[0] = now - t_start
            elif by_iter and polls[0] >= cfg.max_iterations:
                return True
            return False
        if by_iter:
            return polls[0] - polls[1] >= cfg.improve_iterations
        return now - t_start - first_time[0] >= cfg.improve_time

    status = ss.solve(ob.PlannerTerminationCondition(stop))
    exact = status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION
    info.update(
        polls=polls[0],
        first_solution_time=first_time[0],
        solve_time=time.perf_counter() - t_start,
        budget_hit=budget_hit[0],
        ompl_status=status.getStatus().name,
    )
    if not exact:
        info["reason"] = "no_solution"
        info["total_time"] = time.perf_counter() - t0
        return SolveResult(PlanStatus.NO_PATH, None, info)
    path = ss.getSolutionPath()
    length = path.length()
    path.interpolate(max(math.ceil(length / cfg.path_step) + 1, 2))
    states = path.getStates()
    poses = np.array([[s.getX(), s.getY(), s.getYaw()] for s in states], dtype=float)
    info["length"] = length
    info["total_time"] = time.perf_counter() - t0
    return SolveResult(PlanStatus.OK, poses, info)


def path_length(poses: FloatArray) -> float:
    """Polyline length [m] of poses ``(N, 3)``."""
    return float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()) if len(poses) > 1 else 0.0


class OmplPlanner(Planner):
    """OMPL Dubins/Reeds-Shepp planner producing paths for a follower (module docstring)."""

    kind = "path"
    Config = OmplConfig
    config: OmplConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self.oracle = self.config.oracle
        self.replan_period = self.config.replan_period or None

    def _reset(self, ctx: PlannerContext) -> None:
        cfg = self.config
        robot = ctx.robot
        if cfg.space == "reeds_shepp" and robot.min_speed >= 0:
            raise ConfigError(
                "space: reeds_shepp plans reversing motions but the robot is forward-only "
                f"(min_speed = {robot.min_speed}); use space=dubins"
            )
        self.robot = robot
        self.radius = planning_radius(cfg, robot)
        self.offsets, self.disc_r = footprint_discs(robot, 3)
        self.walls = bool(ctx.scenario.walls)
        self.memory = ObstacleMemory()
        self.grid: FootprintGrid | None = None
        self._grid_version = -1
        self._seed_base = int(ctx.seed) * 1_000_003 + int(ctx.robot_index) * 7_919 + cfg.seed
        self._n_plans = 0
        self._path: FloatArray | None = None
        self._last_invalid_replan = -math.inf

    # -- helpers -------------------------------------------------------------------------
    def _update_grid(self, obs: Observation) -> FootprintGrid:
        self.memory.add(obs.circles, obs.rects)
        if self.grid is None or self._grid_version != self.memory.version:
            self.grid = FootprintGrid(
                obs.bounds,
                self.memory.circles,
                self.memory.rects,
                self.offsets,
                self.disc_r,
                self.config.margin,
                self.config.resolution,
                walls=self.walls,
            )
            self._grid_version = self.memory.version
        return self.grid

    def _remaining_path(self, obs: Observation) -> FloatArray | None:
        tp = obs.path
        if tp is None or tp.length <= 0:
            return None
        i = int(np.searchsorted(tp.s, tp.progress, side="right"))
        head = tp.point_at(tp.progress)
        rest = tp.poses[i:]
        poses = np.vstack((head[None], rest)) if len(rest) else np.vstack((head, head))[:2]
        return poses if len(poses) >= 2 else None

    def _collides(self, obs: Observation, poses: FloatArray) -> bool:
        """Whether the first ``check_distance`` of ``poses`` hits the known static map
        (margin dropped) or an observed agent (agent margin)."""
        if len(poses) == 0:
            return False
        seg = np.hypot(*np.diff(poses[:, :2], axis=0).T)
        s = np.concatenate(([0.0], np.cumsum(seg)))
        ahead = poses[s <= self.config.check_distance]
        grid = self._update_grid(obs)
        if not grid.valid_poses(ahead, tight=True, static_only=True).all():
            return True
        ag = obs.agents
        if not self.config.use_agents or len(ag.positions) == 0:
            return False
        # Skip the part within relax_radius of the robot (the start exemption of planning).
        far = s[: len(ahead)] > self.config.relax_radius
        ahead = ahead[far]
        if len(ahead) == 0:
            return False
        positions, radii = self._agent_discs(obs)
        c, sn = np.cos(ahead[:, 2]), np.sin(ahead[:, 2])
        centres = np.concatenate(
            [np.column_stack((ahead[:, 0] + o * c, ahead[:, 1] + o * sn)) for o in self.offsets]
        )
        d = np.hypot(
            centres[:, None, 0] - positions[None, :, 0],
            centres[:, None, 1] - positions[None, :, 1],
        )
        need = radii[None, :] + self.disc_r + self.config.agent_margin
        return bool((d < need).any())

    def _agent_discs(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        """The observed agents as discs (centres ``(M, 2)`` [m], radii ``(M,)`` [m]): their
        current discs, and with ``agent_horizon`` their constant-velocity tracks sampled at
        most one radius (and 0.25 s) apart."""
        ag = obs.agents
        horizon = self.config.agent_horizon
        if horizon <= 0 or len(ag.positions) == 0:
            return ag.positions, ag.radii
        reach = np.hypot(ag.velocities[:, 0], ag.velocities[:, 1]) * horizon
        spacing = np.maximum(ag.radii, 1e-3)
        n = int(max(np.max(np.ceil(reach / spacing)), math.ceil(horizon / 0.25)))
        t = np.linspace(0.0, horizon, n + 1)[:, None, None]
        track = ag.positions[None] + ag.velocities[None] * t  # (n + 1, M, 2), t = 0 first
        return track.reshape(-1, 2), np.tile(ag.radii, n + 1)

    # -- interface -----------------------------------------------------------------------
    def wants_replan(self, obs: Observation) -> bool:
        if obs.time - self._last_invalid_replan < self.config.min_replan_interval:
            return False
        rest = self._remaining_path(obs)
        if rest is None:
            return False
        if self._collides(obs, rest):
            self._last_invalid_replan = obs.time
            return True
        return False

    def _plan(self, obs: Observation) -> PlanResult:
        cfg = self.config
        grid = self._update_grid(obs)
        ag = obs.agents
        if cfg.use_agents and len(ag.positions):
            grid.set_agents(*self._agent_discs(obs), cfg.agent_margin - cfg.margin)
        else:
            grid.set_agents(np.zeros((0, 2)), np.zeros(0))
        st = obs.state
        seed = self._seed_base * 10_007 + self._n_plans
        self._n_plans += 1
        res = solve(grid, np.array([st.x, st.y, st.theta]), obs.goal[:2], self.radius, cfg, seed)
        info = dict(res.info)
        info["seed"] = seed
        old = self._remaining_path(obs)
        if res.poses is None:
            return PlanResult(res.status, None, info)
        if old is not None and path_length(old) > cfg.relax_radius and not self._collides(obs, old):
            # Keep the old path unless the new one is clearly shorter (no dithering).
            end_gap = float(np.hypot(*(old[-1, :2] - obs.goal[:2])))
            if end_gap < 1e-6 and path_length(res.poses) > cfg.keep_ratio * path_length(old):
                info["kept_previous"] = True
                self._path = old
                return PlanResult(PlanStatus.OK, PathPlan(old.copy()), info)
        self._path = res.poses
        return PlanResult(PlanStatus.OK, PathPlan(res.poses), info)
