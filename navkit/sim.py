"""Closed-loop simulation: planner -> follower -> robot -> world.

:class:`Simulation` is the stepping core (also used by the gymnasium environments):
``reset`` builds the world and robots of a scenario, ``observe(i)`` gives robot ``i``'s
:class:`~navkit.planning.Observation`, ``step(commands)`` applies one control period to every
active robot, moves the agents and checks collisions and arrivals.

:func:`run_episode` drives every robot of a scenario with a planner (copies of it, one per
robot, so stateful planners do not share state; no communication between robots) and a
follower, until each robot reaches its goal, collides or times out. It returns one
:class:`Episode` per robot. Robots whose planners share a
:meth:`~navkit.planning.Planner.batch_key` and plan at the same step are planned in one
:meth:`~navkit.planning.Planner.plan_batch` call (one policy forward for the learned
planners), with the same results as one call per robot.

Collision rules: a robot collides when its footprint touches a static obstacle or wall
(``collision_static``), a pedestrian disc (``collision_pedestrian``) or another robot's
footprint (``collision_robot``; robots are approximated by their footprint boxes for the
laser and by discs of their bounding radius for the reactive agents). By default the episode
of a robot ends at its first collision; with ``stop_on_collision=False`` (the paper's long
routes) collisions are counted as events (a new event when contact starts) and it goes on.
Robots that have finished are removed from the world.

Global routes (:mod:`navkit.routes`): in a scene with ``route: auto`` or waypoints (or with
``route="auto"`` given to :func:`run_episode`), each robot has a route on the known static
world, and every observation's ``goal`` and ``relative_goal`` are its sub-goal on that route,
chosen by the one rule of :class:`navkit.routes.SubgoalTracker`; ``Observation.route`` holds
the route. Success is still the scene's goal. A robot for which the global planner finds no
route ends at once with the outcome ``no_route`` (plan status ``route_no_path``).
"""

from __future__ import annotations

import copy
import enum
import math
import traceback
from collections.abc import Hashable
from dataclasses import dataclass, field

import numpy as np

from navkit._kernels import box_clearance, laser_scan, laser_scan_discs, nearest_disc_clearance
from navkit.agents import ExternalAgents
from navkit.config import ConfigError
from navkit.geometry import EMPTY_CIRCLES, FloatArray, wrap_angle
from navkit.paths import TrackedPath
from navkit.planning import (
    AgentObservation,
    CommandPlan,
    Follower,
    Observation,
    PathPlan,
    Planner,
    PlannerContext,
    PlanResult,
    PlanStatus,
)
from navkit.robot import AckermannRobot, RobotState
from navkit.routes import (
    NO_ROUTE_STATUS,
    ROUTE_MODES,
    ClearanceGrid,
    SubgoalTracker,
    clearance_grid,
    plan_route,
    waypoint_route,
)
from navkit.scenarios import Scenario
from navkit.sensing import CostmapRenderer, Laser, SensorConfig, relative_goal
from navkit.world import World, discs_in_range


class Outcome(enum.Enum):
    """How a robot's episode ended."""

    SUCCESS = "success"
    COLLISION_STATIC = "collision_static"
    COLLISION_PEDESTRIAN = "collision_pedestrian"
    COLLISION_ROBOT = "collision_robot"
    TIMEOUT = "timeout"
    INVALID_COMMAND = "invalid_command"
    """The follower or planner produced a non-finite command."""
    PLANNER_ERROR = "planner_error"
    """The planner or follower raised an exception (recorded in ``Episode.error``)."""
    NO_ROUTE = "no_route"
    """The global planner found no route from the start to the goal (routed scenes only)."""

    @property
    def is_collision(self) -> bool:
        return self.value.startswith("collision")


@dataclass
class StepReport:
    """What happened to each robot during one :meth:`Simulation.step`."""

    collision: list[str | None]
    """Per robot: None, or "static" / "pedestrian" / "robot"."""
    reached: list[bool]
    clearance: list[float]
    """Per robot: distance [m] from its footprint to the nearest obstacle, agent or robot."""


@dataclass
class SceneLog:
    """Trajectories of the moving agents, shared by the episodes of one run (for plots)."""

    times: list[float] = field(default_factory=list)
    agent_positions: list[FloatArray] = field(default_factory=list)
    agent_radii: FloatArray = field(default_factory=lambda: np.zeros(0))
    agent_kinds: tuple[str, ...] = ()
    robot_poses: list[FloatArray] = field(default_factory=list)
    """Per step, ``(R, 3)`` poses of all robots (NaN rows once finished)."""


@dataclass
class Episode:
    """The record of one robot's run."""

    scenario: str
    family: str
    seed: int
    robot_index: int
    planner: str
    follower: str | None
    outcome: Outcome
    dt: float
    states: FloatArray
    """``(T+1, 5)``: x, y, theta, v, delta per control step [m, m, rad, m/s, rad]."""
    commands: FloatArray
    """``(T, 2)`` applied (v, delta) [m/s, rad] after actuator limits."""
    clearance: FloatArray
    """``(T,)`` footprint clearance [m] after each step."""
    plans: list[tuple[float, FloatArray]] = field(default_factory=list)
    """(time [s], poses (N, 3)) of every path handed to the follower."""
    plan_latencies: list[float] = field(default_factory=list)
    """Wall time [s] of each planning call."""
    plan_statuses: dict[str, int] = field(default_factory=dict)
    n_collisions: int = 0
    error: str | None = None
    goal: FloatArray = field(default_factory=lambda: np.zeros(3))
    scene: SceneLog | None = None
    route: FloatArray | None = None
    """``(N, 3)`` the robot's first global route (routed scenes), else None."""

    @property
    def success(self) -> bool:
        return self.outcome is Outcome.SUCCESS

    @property
    def duration(self) -> float:
        """Episode time [s]."""
        return len(self.commands) * self.dt


_CLEARANCE_CACHE: dict[tuple[object, ...], ClearanceGrid] = {}
"""Clearance grids of routed scenes, keyed by the static world (shared by its episodes)."""


class Simulation:
    """World + robots + sensors of one scenario, stepped one control period at a time."""

    def __init__(
        self,
        scenario: Scenario,
        sensor: SensorConfig | None = None,
        seed: int | None = None,
        route: str | None = None,
    ) -> None:
        """``route`` (``"auto"`` / ``"none"``) overrides the scenario's ``route``."""
        if route is not None and route not in ROUTE_MODES:
            raise ValueError(f"route must be one of {list(ROUTE_MODES)}, got {route!r}")
        self.route_mode = scenario.route if route is None else route
        self.scenario = scenario
        self.sensor = sensor or SensorConfig()
        self.robot_config = scenario.robot
        self.laser = Laser(self.sensor)
        self.costmap_renderer = CostmapRenderer(self.sensor, self.robot_config)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """Rebuild the world and robots (agents' random choices seeded by ``seed``, default
        the scenario's seed)."""
        sc = self.scenario
        self.seed = sc.seed if seed is None else seed
        self.rng = np.random.default_rng(self.seed)
        self.world = World.from_scenario(sc, self.rng)
        self.robots = [
            AckermannRobot(
                self.robot_config, RobotState(r.start[0], r.start[1], wrap_angle(r.start[2]))
            )
            for r in sc.robots
        ]
        self.goals = [np.array(r.goal, dtype=float) for r in sc.robots]
        self.active = [True] * len(self.robots)
        self.time = 0.0
        self.steps = 0
        self._in_contact = [False] * len(self.robots)
        self._table_step = -1
        self._table: tuple[FloatArray, FloatArray] = (np.zeros((0, 5)), np.zeros((0, 2)))
        self._robot_radii = np.full(len(self.robots), self.robot_config.bounding_radius)
        self.trackers: list[SubgoalTracker | None] = [None] * len(self.robots)
        self.route_failed = [False] * len(self.robots)
        if self.route_mode != "none":
            self._make_routes()

    def _clearance_grid(self) -> ClearanceGrid:
        """The static world's clearance grid, shared by the episodes of one scene."""
        sc = self.scenario
        grid = self.world.grid
        key = (
            sc.arena,
            sc.circles,
            sc.rects,
            sc.route_config.resolution,
            None if grid is None else grid.fingerprint(),
        )
        cg = _CLEARANCE_CACHE.get(key)
        if cg is None:
            if len(_CLEARANCE_CACHE) > 8:
                _CLEARANCE_CACHE.clear()
            cg = clearance_grid(sc, grid, sc.route_config)
            _CLEARANCE_CACHE[key] = cg
        return cg

    def _make_routes(self) -> None:
        sc = self.scenario
        cfg = sc.route_config
        cg = self._clearance_grid()
        for i, r in enumerate(sc.robots):
            start = np.array(r.start, dtype=float)
            goal = self.goals[i]
            if isinstance(self.route_mode, str):
                route = plan_route(cg, start, goal, cfg)
            else:
                route = waypoint_route(start, np.array(self.route_mode, dtype=float), goal)
            self.route_failed[i] = route is None
            self.trackers[i] = SubgoalTracker(cg, goal, cfg, route)

    # -- observations --------------------------------------------------------------------
    def sensor_pose(self, i: int) -> tuple[float, float, float]:
        """Laser pose (footprint centre, heading) of robot ``i``."""
        s = self.robots[i].state
        off = self.robot_config.center_offset
        return s.x + off * math.cos(s.theta), s.y + off * math.sin(s.theta), s.theta

    def _robot_table(self) -> tuple[FloatArray, FloatArray]:
        """Footprint boxes ``(R, 5)`` and velocities ``(R, 2)`` [m/s] of all robots, computed
        once per step (every robot's observation needs the others')."""
        if self._table_step != self.steps:
            cfg = self.robot_config
            centres, vel = self._centres_and_velocities()
            rows = [
                (cx, cy, cfg.length, cfg.width, r.state.theta)
                for (cx, cy), r in zip(centres, self.robots, strict=True)
            ]
            self._table = (
                np.array(rows, dtype=float).reshape(-1, 5),
                np.array(vel, dtype=float).reshape(-1, 2),
            )
            self._table_step = self.steps
        return self._table

    def _centres_and_velocities(
        self,
    ) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
        """Footprint centres [m] (``robot.footprint_box``'s) and velocities [m/s] of all robots."""
        off = self.robot_config.center_offset
        centres = []
        vel = []
        for r in self.robots:
            s = r.state
            c, sn = math.cos(s.theta), math.sin(s.theta)
            centres.append((s.x + off * c, s.y + off * sn))
            vel.append((s.v * c, s.v * sn))
        return centres, vel

    def _others(self, i: int) -> np.ndarray:
        mask = np.array(self.active)
        mask[i] = False
        return mask

    def _other_robot_boxes(self, i: int) -> FloatArray:
        return self._robot_table()[0][self._others(i)]

    def scan(self, i: int) -> FloatArray:
        """Laser ranges [m] of robot ``i`` against obstacles, walls, agents and other robots."""
        x, y, th = self.sensor_pose(i)
        w = self.world
        circles = w.circles
        pos, _, rad, _ = w.agent_discs()
        rects = w.rects
        if len(self.robots) > 1:
            boxes = self._other_robot_boxes(i)
            if len(boxes):
                rects = np.concatenate((rects, boxes))
        grid = w.grid
        if grid is not None and not (len(circles) or len(pos) or len(rects)):
            ranges = np.full(len(self.laser.angles), self.sensor.max_range)
        elif len(pos):
            # The agents as discs after the static ones, in the same kernel call.
            ranges = laser_scan_discs(
                x,
                y,
                th,
                self.laser.angles,
                circles,
                np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2),
                np.ascontiguousarray(rad, dtype=np.float64).reshape(-1),
                rects,
                w.width,
                w.height,
                w.walls and grid is None,
                self.sensor.max_range,
            )
        else:
            # On a map the map kernel sees its cells and its edge (the arena's walls); the
            # analytic kernel only runs for what lies on top of the map.
            ranges = laser_scan(
                x,
                y,
                th,
                self.laser.angles,
                circles,
                rects,
                w.width,
                w.height,
                w.walls and grid is None,
                self.sensor.max_range,
            )
        if grid is not None:
            grid.scan_into(
                ranges,
                x,
                y,
                th,
                self.laser.cos_angles,
                self.laser.sin_angles,
                self.sensor.max_range,
            )
        return ranges

    def goal_for(self, i: int) -> FloatArray:
        """The goal robot ``i``'s planner is given: its sub-goal on the route in a routed
        scene, else the scene's goal."""
        tr = self.trackers[i]
        if tr is None:
            return self.goals[i]
        st = self.robots[i].state
        return tr.subgoal(st.x, st.y, self.time)

    def observe(
        self, i: int, costmap: bool = False, oracle: bool = False, path: TrackedPath | None = None
    ) -> Observation:
        """Observation of robot ``i``; renders the costmap only if ``costmap``."""
        st = self.robots[i].state
        ranges = self.scan(i)
        x, y, _th = self.sensor_pose(i)
        w = self.world
        pos, vel, rad, kinds = w.agent_discs()
        # Other robots are agents too (discs of their bounding radius, with velocity).
        if len(self.robots) > 1:
            mask = self._others(i)
            if mask.any():
                boxes, bvel = self._robot_table()
                pos = np.concatenate((pos, boxes[mask, :2]))
                vel = np.concatenate((vel, bvel[mask]))
                n_o = int(mask.sum())
                rad = np.concatenate((rad, np.full(n_o, self.robot_config.bounding_radius)))
                kinds = kinds + ("robot",) * n_o
        circles, rects = w.circles, w.rects
        if not oracle:
            rng = self.sensor.sensor_range
            if len(circles):
                circles = circles[
                    np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2] < rng
                ]
            if len(rects):
                rects = rects[np.hypot(rects[:, 0] - x, rects[:, 1] - y) - w.rect_radius < rng]
            if len(pos):
                n_all = len(pos)
                pos, vel, rad, mask = discs_in_range(pos, vel, rad, x, y, rng)
                if len(pos) < n_all:  # else every agent is in range: the kinds as they are
                    kinds = tuple(k for k, s in zip(kinds, mask.tolist(), strict=True) if s)
        if w.grid is not None:
            mr = w.grid.rects if oracle else w.grid.rects_near(x, y, self.sensor.sensor_range)
            rects = np.concatenate((rects, mr)) if len(rects) else mr
        goal = self.goal_for(i)
        tr = self.trackers[i]
        return Observation(
            time=self.time,
            state=st.copy(),
            goal=goal,
            relative_goal=relative_goal(st.x, st.y, st.theta, goal),
            laser=ranges,
            laser_angles=self.laser.angles,
            costmap=self.costmap_renderer.render(ranges) if costmap else None,
            circles=circles,
            rects=rects,
            agents=AgentObservation(pos, vel, rad, kinds),
            bounds=w.bounds,
            path=path,
            robot_index=i,
            route=None if tr is None or tr.route is None else tr.route.poses,
        )

    # -- stepping ------------------------------------------------------------------------
    def robots_as_agents(self) -> ExternalAgents:
        """Active robots as discs (bounding radius) with velocities, for reactive agents."""
        act = self.active
        if not self.scenario.agents_see_robots or not any(act):
            return ExternalAgents()
        if all(act):
            if self._table_step != self.steps:  # the centres and velocities alone
                pos, vel = self._centres_and_velocities()
                return ExternalAgents(
                    np.array(pos, dtype=float), np.array(vel, dtype=float), self._robot_radii.copy()
                )
            boxes, bvel = self._table
            return ExternalAgents(boxes[:, :2].copy(), bvel.copy(), self._robot_radii.copy())
        boxes, bvel = self._robot_table()
        mask = np.array(act)
        return ExternalAgents(boxes[mask, :2], bvel[mask], self._robot_radii[mask])

    def step(self, commands: list[tuple[float, float] | None]) -> StepReport:
        """Apply ``commands[i] = (v, delta)`` to each active robot (None for inactive
        robots), move the agents one period, then check collisions and arrivals."""
        dt = self.robot_config.dt
        # Only reactive agents need the robots as discs; skip the work in static scenes.
        robots_ext = self.robots_as_agents() if self.world.groups else None
        for i, cmd in enumerate(commands):
            if self.active[i] and cmd is not None:
                self.robots[i].step(cmd[0], cmd[1])
        self.world.step_agents(dt, robots_ext)
        self.time += dt
        self.steps += 1
        n = len(self.robots)
        collision: list[str | None] = [None] * n
        reached = [False] * n
        clearance = [math.inf] * n
        pos, _, rad, kinds = self.world.agent_discs()
        if len(pos):
            pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 2)
            rad = np.ascontiguousarray(rad, dtype=np.float64).reshape(-1)
        boxes = self._robot_table()[0]
        w = self.world
        for i in range(n):
            if not self.active[i]:
                continue
            box = boxes[i]
            c = w.static_clearance(box)
            kind: str | None = "static" if c <= 0.0 else None
            if len(pos):
                ca, j = nearest_disc_clearance(box, pos, rad)
                if ca <= 0.0 and kind is None:
                    kind = "robot" if kinds[j] == "robot" else "pedestrian"
                c = min(c, ca)
            if n > 1:
                others = boxes[self._others(i)]
                if len(others):
                    cr = box_clearance(box, EMPTY_CIRCLES, others, 0.0, 0.0, False)
                    if cr <= 0.0 and kind is None:
                        kind = "robot"
                    c = min(c, cr)
            collision[i] = kind
            clearance[i] = c
            st = self.robots[i].state
            g = self.goals[i]
            reached[i] = math.hypot(st.x - g[0], st.y - g[1]) <= self.scenario.goal_tolerance
        return StepReport(collision, reached, clearance)


PLAN_LOG_EVERY = 10
"""Command planners' trajectories (``info["trajectory"]``) are kept every this many calls."""


def _brake(state: RobotState) -> tuple[float, float]:
    return 0.0, state.delta


@dataclass
class StepResult:
    """What one :func:`advance` did to each robot."""

    report: StepReport
    """The simulator's collisions, arrivals and clearances of the step."""
    stepped: list[bool]
    """Per robot: it was active and commanded, so it moved this step."""
    new_contact: list[bool]
    """Per robot: a collision began this step (one event per contact)."""
    ended: list[Outcome | None]
    """Per robot: the outcome its episode ended with this step (a collision, when collisions
    end episodes, or success), else None. Ended robots are no longer active."""


def advance(
    sim: Simulation, commands: list[tuple[float, float] | None], stop_on_collision: bool = True
) -> StepResult:
    """One control period of an episode: :meth:`Simulation.step` with ``commands`` (None for
    a robot that is inactive or not commanded), then the episode rules for every robot that
    moved: a collision starts a contact event and, with ``stop_on_collision``, ends the robot
    with ``collision_<kind>``; a robot at its goal ends with ``success``. The one step rule of
    :func:`run_episode` and the learning environments; time limits are the caller's."""
    n = len(sim.robots)
    stepped = [sim.active[i] and commands[i] is not None for i in range(n)]
    rep = sim.step(commands)
    new_contact = [False] * n
    ended: list[Outcome | None] = [None] * n
    for i in range(n):
        if not stepped[i]:
            continue
        kind = rep.collision[i]
        if kind is not None:
            new_contact[i] = not sim._in_contact[i]
            sim._in_contact[i] = True
            if stop_on_collision:
                ended[i] = Outcome("collision_" + kind)
                sim.active[i] = False
                continue
        else:
            sim._in_contact[i] = False
        if rep.reached[i]:
            ended[i] = Outcome.SUCCESS
            sim.active[i] = False
    return StepResult(rep, stepped, new_contact, ended)


def run_episode(
    scenario: Scenario,
    planner: Planner,
    follower: Follower | None = None,
    seed: int | None = None,
    sensor: SensorConfig | None = None,
    stop_on_collision: bool = True,
    planner_id: str | None = None,
    follower_id: str | None = None,
    record_scene: bool = True,
    max_steps: int | None = None,
    route: str | None = None,
    batch_planning: bool = True,
) -> list[Episode]:
    """Run every robot of ``scenario`` to its end; one :class:`Episode` per robot.

    Each robot gets its own deep copy of ``planner`` (and of ``follower``), reset with the
    same ``seed`` (default: the scenario's) and its robot index. A path planner is driven by
    the caller's ``follower`` (:func:`navkit.registry.follower_for` makes the one ``navkit
    run`` uses; a path planner without one is refused); a command planner takes none.
    ``follower_id`` labels the episodes (default: the follower's registry spec, else its class
    name). ``route`` (``"auto"`` / ``"none"``)
    overrides the scene's ``route`` setting.

    Every control step runs in three phases: (1) for each active robot, whether it plans
    now and its observation (:meth:`RobotHost.plan_request`: no path, path finished, replan period,
    ``wants_replan``); (2) the robots that plan now and whose planners share a
    :meth:`~navkit.planning.Planner.batch_key` get one
    :meth:`~navkit.planning.Planner.plan_batch` call per key (with ``batch_planning``, the
    default, in scenes of several robots); (3) in robot order, the other planners' ``plan``
    calls, then each robot's result and follower (:meth:`RobotHost.apply_plan`; a robot
    whose path is used up mid-step plans again at once, alone). Batching changes no number: batched
    planners return what their own calls would (the learned planners' forwards are
    bit-identical per robot); only ``Episode.plan_latencies`` differ, a batched call giving
    each of its robots the call's wall time divided by their number. A batched call that
    raises ends every robot of its group with ``planner_error``.
    """
    if planner.kind == "path" and follower is None:
        raise ConfigError(
            f"{type(planner).__name__} outputs paths and needs a follower: pass one "
            "(navkit.registry.follower_for(planner) gives the one navkit run uses)"
        )
    seed = scenario.seed if seed is None else seed
    sim = Simulation(scenario, sensor, seed, route)
    n = len(sim.robots)
    dt = scenario.robot.dt
    hosts = [
        RobotHost(
            planner if i == 0 else copy.deepcopy(planner),
            None if follower is None else (follower if i == 0 else copy.deepcopy(follower)),
        )
        for i in range(n)
    ]
    planners = [h.planner for h in hosts]
    pid = planner_id or type(planner).__name__
    fid = (
        None
        if planner.kind == "command" or follower is None
        else (follower_id or getattr(follower, "spec", None) or type(follower).__name__)
    )
    states: list[list[list[float]]] = [[] for _ in range(n)]
    commands: list[list[tuple[float, float]]] = [[] for _ in range(n)]
    clearances: list[list[float]] = [[] for _ in range(n)]
    outcome: list[Outcome | None] = [None] * n
    errors: list[str | None] = [None] * n
    n_coll = [0] * n
    scene = SceneLog()
    _pos, _, rad, kinds = sim.world.agent_discs()
    scene.agent_radii = rad.copy()
    scene.agent_kinds = kinds

    def log_scene() -> None:
        if record_scene:
            scene.times.append(sim.time)
            scene.agent_positions.append(sim.world.agent_discs()[0].copy())
            scene.robot_poses.append(
                np.array(
                    [
                        r.state.pose if sim.active[j] else np.full(3, np.nan)
                        for j, r in enumerate(sim.robots)
                    ]
                )
            )

    def end(i: int, why: Outcome, error: str | None = None) -> None:
        """Robot ``i`` stops here with outcome ``why`` (``error``: default the traceback
        of the exception being handled)."""
        outcome[i] = why
        errors[i] = traceback.format_exc(limit=5) if error is None else error
        sim.active[i] = False

    batch_keys: list[Hashable | None] = [None] * n
    for i in range(n):
        s = sim.robots[i].state
        states[i].append([s.x, s.y, s.theta, s.v, s.delta])
        try:
            planners[i].reset(PlannerContext(scenario, scenario.robot, i, seed))
            f = hosts[i].follower
            if f is not None:
                f.reset(scenario.robot)
            if batch_planning and n > 1:
                batch_keys[i] = planners[i].batch_key()
        except Exception:
            end(i, Outcome.PLANNER_ERROR)
        if sim.route_failed[i] and outcome[i] is None:
            # A result, not an error: the same scene gives the same outcome every time.
            outcome[i] = Outcome.NO_ROUTE
            hosts[i].statuses[NO_ROUTE_STATUS] = 1
            sim.active[i] = False
    first_routes = [
        None if t is None or t.route is None else t.route.poses.copy() for t in sim.trackers
    ]
    log_scene()
    limit = round(scenario.time_limit / dt)
    if max_steps is not None:
        limit = min(limit, max_steps)
    for _ in range(limit):
        if not any(sim.active):
            break
        cmds: list[tuple[float, float] | None] = [None] * n
        # Phase 1: who plans this step, and from what observation.
        wanted: dict[int, Observation] = {}
        for i in range(n):
            if not sim.active[i]:
                continue
            try:
                obs = hosts[i].plan_request(sim, i)
            except Exception:
                end(i, Outcome.PLANNER_ERROR)
                continue
            if obs is not None:
                wanted[i] = obs
        # Phase 2: one plan_batch call per group of planners sharing a batch key.
        batched, batch_errors = _plan_groups(planners, batch_keys, wanted)
        # Phase 3: the other planners one by one, then every robot's follower.
        for i in range(n):
            if not sim.active[i]:
                continue
            p = planners[i]
            st = sim.robots[i].state
            if i in batch_errors:
                end(i, Outcome.PLANNER_ERROR, batch_errors[i])
                continue
            try:
                plan = batched.get(i)
                if plan is None and i in wanted:
                    plan = p.plan(wanted[i])
                cmd = hosts[i].apply_plan(sim, i, plan)
            except Exception:
                end(i, Outcome.PLANNER_ERROR)
                continue
            if cmd is None:
                cmd = _brake(st)
            if not (math.isfinite(cmd[0]) and math.isfinite(cmd[1])):
                end(i, Outcome.INVALID_COMMAND, f"non-finite command {cmd}")
                continue
            cmds[i] = cmd
        res = advance(sim, cmds, stop_on_collision)
        for i in range(n):
            if not res.stepped[i]:
                continue
            s = sim.robots[i].state
            states[i].append([s.x, s.y, s.theta, s.v, s.delta])
            commands[i].append((s.v, s.delta))
            clearances[i].append(res.report.clearance[i])
            n_coll[i] += res.new_contact[i]
            if res.ended[i] is not None:
                outcome[i] = res.ended[i]
        log_scene()
    episodes = []
    for i in range(n):
        planners[i].close()
        tr = sim.trackers[i]
        if tr is not None:
            for k, v in tr.statuses.items():
                hosts[i].statuses[k] = hosts[i].statuses.get(k, 0) + v
        episodes.append(
            Episode(
                scenario=scenario.name,
                family=scenario.family,
                seed=seed,
                robot_index=i,
                planner=pid,
                follower=fid,
                outcome=outcome[i] or Outcome.TIMEOUT,
                dt=dt,
                states=np.array(states[i], dtype=float).reshape(-1, 5),
                commands=np.array(commands[i], dtype=float).reshape(-1, 2),
                clearance=np.array(clearances[i], dtype=float),
                plans=hosts[i].plans,
                plan_latencies=hosts[i].latencies,
                plan_statuses=hosts[i].statuses,
                n_collisions=n_coll[i],
                error=errors[i],
                goal=sim.goals[i].copy(),
                scene=scene if record_scene else None,
                route=first_routes[i],
            )
        )
    return episodes


@dataclass
class RobotHost:
    """What the host keeps for one robot between control steps, and its per-step logic
    (Nav2's split: the planner plans, the host decides when, tracks the path and drives the
    follower). :func:`run_episode` keeps one per robot; the ROS 2 node keeps one for its
    robot."""

    planner: Planner
    follower: Follower | None
    tracked: TrackedPath | None = None
    """The path being followed (path planners), None before the first or after a used-up one."""
    last_plan_time: float = -math.inf
    """[s] Simulation time of the last plan."""
    plans: list[tuple[float, FloatArray]] = field(default_factory=list)
    """(time [s], poses) of every path, and of every ``PLAN_LOG_EVERY``-th trajectory."""
    latencies: list[float] = field(default_factory=list)
    """[s] Wall time of every plan call."""
    statuses: dict[str, int] = field(default_factory=dict)
    """Count of every plan status and follower status."""

    def decide(self, sim: Simulation, i: int) -> tuple[float, float] | None:
        """Robot ``i``'s command for this step (plans if due, then follows):
        :meth:`plan_request`, ``planner.plan``, :meth:`apply_plan`."""
        obs = self.plan_request(sim, i)
        res = None if obs is None else self.planner.plan(obs)
        return self.apply_plan(sim, i, res)

    def plan_request(self, sim: Simulation, i: int) -> Observation | None:
        """Robot ``i``'s observation to plan from when it plans this step, else None (the
        robot's progress on its path is updated first). Command planners plan every step;
        path planners when there is no path, the path is finished, the replan period is up
        or ``wants_replan`` says so."""
        planner = self.planner
        st = sim.robots[i].state
        tp = self.tracked
        if tp is not None:
            tp.update(st.x, st.y)
        if planner.kind == "command":
            return sim.observe(i, planner.needs_costmap, planner.oracle)
        assert self.follower is not None
        due = tp is None or tp.remaining <= follower_end_tolerance(self.follower)
        if planner.replan_period is not None:
            due = due or sim.time - self.last_plan_time >= planner.replan_period - 1e-9
        obs: Observation | None = None
        if not due:
            obs = sim.observe(i, planner.needs_costmap, planner.oracle, tp)
            due = planner.wants_replan(obs)
        if not due:
            return None
        if obs is None:
            obs = sim.observe(i, planner.needs_costmap, planner.oracle, tp)
        return obs

    def apply_plan(
        self, sim: Simulation, i: int, res: PlanResult | None
    ) -> tuple[float, float] | None:
        """Record robot ``i``'s plan result ``res`` (None: it did not plan this step), hand a
        new path to the follower, and return the command (None: brake)."""
        st = sim.robots[i].state
        statuses = self.statuses
        if self.planner.kind == "command":
            assert res is not None
            self.latencies.append(res.latency)
            statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
            traj = res.info.get("trajectory")
            if traj is not None and len(self.latencies) % PLAN_LOG_EVERY == 1:
                # Command planners that optimise a trajectory (TEB) expose it for plots.
                self.plans.append((sim.time, np.asarray(traj, dtype=float)[:, :3].copy()))
            if isinstance(res.plan, CommandPlan):
                return res.plan.v, res.plan.delta
            return None
        follower = self.follower
        assert follower is not None
        tp = self.tracked
        if res is not None:
            self.latencies.append(res.latency)
            statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
            self.last_plan_time = sim.time
            if isinstance(res.plan, PathPlan):
                tp = TrackedPath(res.plan)
                tp.update(st.x, st.y)
                self.tracked = tp
                follower.new_path(tp)
                self.plans.append((sim.time, tp.poses.copy()))
            elif res.status is not PlanStatus.OK and tp is None:
                return None
        if tp is None:
            return None
        goal = sim.goals[i]
        end = tp.xy[-1]
        at_goal = math.hypot(end[0] - goal[0], end[1] - goal[1]) <= sim.scenario.goal_tolerance
        fc = follower.command(st, tp, at_goal)
        if fc.status is not None:
            key = f"follower_{fc.status}"
            statuses[key] = statuses.get(key, 0) + 1
        if fc.done and not at_goal:
            # The path is used up: plan again right away rather than idle for a step.
            self.tracked = None
            return (
                self.decide(sim, i)
                if self.planner.kind == "path" and not _replanned_now(sim, self.last_plan_time)
                else (fc.v, fc.delta)
            )
        return fc.v, fc.delta


def _plan_groups(
    planners: list[Planner], keys: list[Hashable | None], wanted: dict[int, Observation]
) -> tuple[dict[int, PlanResult], dict[int, str]]:
    """One :meth:`Planner.plan_batch` call per group of two or more robots in ``wanted``
    whose planners have one class and one non-None batch key (the group's first robot's
    planner does the work). Returns the results, and the traceback of each robot of a group
    whose call raised."""
    groups: dict[tuple[type, Hashable], list[int]] = {}
    for i in wanted:
        k = keys[i]
        if k is not None:
            groups.setdefault((type(planners[i]), k), []).append(i)
    results: dict[int, PlanResult] = {}
    failed: dict[int, str] = {}
    for members in groups.values():
        if len(members) < 2:
            continue
        try:
            out = planners[members[0]].plan_batch(
                [planners[i] for i in members], [wanted[i] for i in members]
            )
        except Exception:
            tb = traceback.format_exc(limit=5)
            failed.update(dict.fromkeys(members, tb))
            continue
        results.update(zip(members, out, strict=True))
    return results, failed


def follower_end_tolerance(follower: Follower) -> float:
    """Arc length [m] below which a path counts as finished for ``follower``."""
    return float(getattr(follower.config, "end_tolerance", 0.02))


def _replanned_now(sim: Simulation, t: float) -> bool:
    return abs(sim.time - t) < 1e-12
