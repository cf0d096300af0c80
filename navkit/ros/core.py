"""The ROS node's logic without ROS: sensor data in, one command per control period out.

:class:`NavCore` holds the latest laser scan and odometry, the goal (and optionally a route),
a planner and, for path planners, a follower. :meth:`NavCore.step` builds navkit's planner
:class:`~navkit.planning.Observation` from them and runs one control step through the
simulator's own host logic (:class:`navkit.sim.RobotHost`: when to plan, the tracked path, the
follower, re-planning when a path is used up), so a planner behaves on a robot as it does in
``navkit run``.

What the observation holds, and how it differs from the simulator's:

* ``state``: the odometry pose of ``base_link`` (navkit's reference point, the rear-axle
  centre), its speed, and the front-wheel angle estimated from the yaw rate,
  ``delta = atan(omega * wheelbase / v)`` (held at its last value below 1 mm/s, since a
  standing car's yaw rate says nothing about its steering);
* ``laser``/``laser_angles``: the scan's ranges, NaN, infinite and out-of-range returns set to
  ``max_range``; beam angles snapped to navkit's own (``SensorConfig.beam_angles``) when the
  scan has the same beams (to 1e-5 rad), so the costmap is bit-identical to the simulator's
  for a navkit-shaped scan;
* ``costmap``: rendered as the simulator renders it (laser returns and the robot's footprint,
  :class:`navkit.sensing.CostmapRenderer` cell rule), from the returns shifted by the laser's
  mounting offset to the footprint centre. A scan with other beams (a 270-degree or 360-beam
  laser) is rendered from its own beam angles;
* ``circles``: the obstacles classical planners and PathRL's safety check read are the laser
  returns, in the odometry frame: one disc of ``obstacle_radius`` (default 0) at the centre
  of each occupied cell of an ``obstacle_cell`` grid (default 5 cm) fixed in that frame.
  The simulator gives the true shapes of the obstacles within sensor range, including those
  behind the robot that a 180-degree laser does not see; there is no ``rects`` and no arena
  wall (the context's scenario has ``walls=False``);
* ``agents``: empty (no people tracker); PSD's pedestrian map is blank;
* ``bounds``: a box around the start and the goal of the current goal, widened by
  ``max_range`` (the region OMPL and TEB search);
* ``time``: seconds since the first step of the current goal (the step's clock: the scan's
  stamp with ``trigger=scan``, the node's clock with ``trigger=timer``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from navkit.config import NavkitError, require
from navkit.geometry import EMPTY_CIRCLES, FloatArray, wrap_angle
from navkit.paths import TrackedPath
from navkit.planning import AgentObservation, Observation, PlannerContext
from navkit.robot import RobotConfig, RobotState
from navkit.sensing import CostmapRenderer, SensorConfig, relative_goal

if TYPE_CHECKING:
    from navkit.planning import Follower, Planner
    from navkit.sim import RobotHost, Simulation


def _robot_host(planner: Planner, follower: Follower | None) -> RobotHost:
    """A fresh :class:`navkit.sim.RobotHost` (the simulator is imported on first use)."""
    from navkit.sim import RobotHost

    return RobotHost(planner, follower)


ANGLE_SNAP = 1e-5
"""[rad] A scan whose beams all lie this close to navkit's own uses navkit's exact angles."""

STANDSTILL = 1e-3
"""[m/s] Below this speed the steering estimate from the yaw rate is held."""

MAX_ARENA = 500.0
"""[m] Largest side of the region around start and goal (navkit's largest arena)."""


@dataclass(frozen=True)
class NodeConfig:
    """Everything the node is set up with (its ROS parameters; docs/ros2.md lists them)."""

    planner: str = "straight"
    """Planner spec, ``id[:key=value,...]`` (any planner ``navkit list`` shows)."""
    follower: str = ""
    """Follower spec of path planners; '' = the planner's own, else ``pure_pursuit``."""
    control_rate: float = 10.0
    """Commands per second [Hz]; the control period ``1 / control_rate`` [s] is the robot's
    ``dt`` the planners and followers are given (learned planners were trained at 10 Hz)."""
    trigger: Literal["timer", "scan"] = "timer"
    """``timer``: one command every control period on the node's clock; ``scan``: one command
    for each scan received (a simulator stepping in lockstep)."""
    command_type: Literal["twist", "steering"] = "twist"
    """``twist``: geometry_msgs/Twist, linear.x speed [m/s], angular.z yaw rate
    ``v tan(delta) / wheelbase`` [rad/s]; ``steering``: geometry_msgs/TwistStamped, linear.x
    speed [m/s], angular.z front-wheel angle [rad]."""
    goal_tolerance: float = 0.2
    """Goal reached when base_link is within this distance [m] of the goal."""
    route_lookahead: float = 2.0
    """[m] With a route, the planner's goal is the route's point this far beyond the robot's
    projection on it (navkit's one sub-goal rule, :class:`navkit.routes.SubgoalTracker`;
    ``RouteConfig.lookahead``), and the route's last pose at its end."""
    scan_timeout: float = 0.5
    """[s] With ``trigger=timer``, brake when the newest scan or odometry is older."""
    laser_x: float = 0.0
    """[m] Laser position ahead of the footprint centre (navkit's laser sits at the centre)."""
    laser_y: float = 0.0
    """[m] Laser position left of the footprint centre."""
    laser_yaw: float = 0.0
    """[rad] Laser heading relative to the robot's."""
    max_range: float = 4.0
    """[m] Returns at or beyond this count as no return (the learned planners' training)."""
    obstacle_cell: float = 0.05
    """[m] Laser returns become obstacles (``obs.circles``) as the occupied cells of a grid of
    this size fixed in the odometry frame, one disc at each cell's centre."""
    obstacle_radius: float = 0.0
    """[m] Radius of those discs (``obstacle_cell / sqrt(2)`` covers the whole cell)."""
    costmap_size: int = 84
    costmap_resolution: float = 0.05
    costmap_rows_behind: int = 21
    seed: int = 0
    """Seed of the planner (sampling planners)."""
    robot_length: float = RobotConfig.length
    robot_width: float = RobotConfig.width
    robot_wheelbase: float = RobotConfig.wheelbase
    robot_rear_overhang: float = RobotConfig.rear_overhang
    robot_min_speed: float = RobotConfig.min_speed
    robot_max_speed: float = RobotConfig.max_speed
    robot_max_steer: float = RobotConfig.max_steer
    robot_max_accel: float = RobotConfig.max_accel
    robot_max_decel: float = RobotConfig.max_decel
    robot_max_steer_rate: float = RobotConfig.max_steer_rate

    def __post_init__(self) -> None:
        require(self.control_rate > 0, "control_rate", "must be positive [Hz]")
        require(self.trigger in ("timer", "scan"), "trigger", "must be 'timer' or 'scan'")
        require(
            self.command_type in ("twist", "steering"),
            "command_type",
            "must be 'twist' or 'steering'",
        )
        require(self.goal_tolerance > 0, "goal_tolerance", "must be positive [m]")
        require(self.route_lookahead > 0, "route_lookahead", "must be positive [m]")
        require(self.scan_timeout > 0, "scan_timeout", "must be positive [s]")
        require(self.obstacle_cell > 0, "obstacle_cell", "must be positive [m]")
        require(self.obstacle_radius >= 0, "obstacle_radius", "must be >= 0 [m]")
        require(self.seed >= 0, "seed", "must be >= 0")
        self.robot_config()
        self.sensor_config()

    def robot_config(self) -> RobotConfig:
        """The robot's geometry and limits, with ``dt = 1 / control_rate``."""
        kw = {f.name[6:]: getattr(self, f.name) for f in fields(self) if f.name[:6] == "robot_"}
        return RobotConfig(dt=1.0 / self.control_rate, **kw)

    def sensor_config(self) -> SensorConfig:
        """The costmap's layout and the laser's range (beams: navkit's default 180 over pi)."""
        return SensorConfig(
            max_range=self.max_range,
            costmap_size=self.costmap_size,
            costmap_resolution=self.costmap_resolution,
            costmap_rows_behind=self.costmap_rows_behind,
            sensor_range=self.max_range,
        )


TOPICS: dict[str, str] = {
    "scan_topic": "scan",
    "odom_topic": "odom",
    "goal_topic": "goal_pose",
    "route_topic": "route",
    "cmd_topic": "",
    "path_topic": "local_plan",
}
"""Topic parameters and their defaults (``cmd_topic`` '' = ``cmd_vel`` for ``twist``,
``cmd_ackermann`` for ``steering``)."""

FRAMES: dict[str, str] = {"odom_frame": "odom", "base_frame": "base_link"}
"""Frame parameters: the odometry frame (goals, routes and paths are in it) and the robot's."""


class ParameterError(NavkitError):
    """A ROS parameter of the wrong type or value (one line)."""


def param_name(field_name: str) -> str:
    """ROS parameter of a :class:`NodeConfig` field: ``robot_max_speed`` -> ``robot.max_speed``."""
    return "robot." + field_name[6:] if field_name.startswith("robot_") else field_name


def parameter_defaults() -> dict[str, Any]:
    """Every parameter of the node and its default value (its type is the default's)."""
    d = NodeConfig()
    out: dict[str, Any] = {param_name(f.name): getattr(d, f.name) for f in fields(NodeConfig)}
    out.update(TOPICS)
    out.update(FRAMES)
    return out


_TYPE_NAMES = {str: "a string", float: "a number (double)", int: "an integer"}


def coerce_parameter(name: str, value: Any, default: Any) -> Any:
    """``value`` as the type of ``default``, or :class:`ParameterError` naming the parameter:
    a double accepts an integer (``-p control_rate:=10``); nothing else is converted."""
    tp = type(default)
    if tp is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is str and isinstance(value, str):
        return value
    got = "not set" if value is None else f"{type(value).__name__} {value!r}"
    raise ParameterError(f"ROS parameter {name!r}: expected {_TYPE_NAMES[tp]}, got {got}")


@dataclass
class Scan:
    """One laser scan: ranges [m] at ``angle_min + i * angle_increment`` [rad] (laser frame)."""

    ranges: FloatArray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamp: float
    """[s]"""


@dataclass
class StepOutput:
    """What one control step produced."""

    v: float
    """Commanded speed [m/s] (before the robot's actuator limits)."""
    delta: float
    """Commanded front-wheel angle [rad]."""
    status: str
    """``drive``, ``brake`` (no plan yet, a planning failure or stale data), ``reached``
    (goal reached: the stop command) or ``error`` (the planner raised: brake)."""
    path: FloatArray | None = None
    """Poses (N, 3) of a path handed to the follower in this step (to publish), else None."""
    plan_time: float = 0.0
    """Wall time [s] of the planning calls in this step."""
    info: dict[str, Any] = field(default_factory=dict)


def _no_map_grid() -> Any:
    from navkit.routes import ClearanceGrid

    class NoMap(ClearanceGrid):
        """No map: every segment is clear (the sub-goal rule's sight test always passes)."""

        def __init__(self) -> None:
            super().__init__(np.full((1, 1), math.inf), 1.0)

        def segment_clearance(self, a: FloatArray, b: FloatArray) -> float:
            return math.inf

    return NoMap()


class _RobotView:
    def __init__(self, state: RobotState) -> None:
        self.state = state


class _ScenarioView:
    def __init__(self, goal_tolerance: float) -> None:
        self.goal_tolerance = goal_tolerance


class _Host:
    """What :meth:`navkit.sim.RobotHost.decide` reads of a Simulation, from the node's data."""

    def __init__(self, core: NavCore) -> None:
        self.core = core
        self.robots = [_RobotView(core.state)]
        self.goals = [core.goal_array]
        self.scenario = _ScenarioView(core.config.goal_tolerance)
        self.time = 0.0

    def observe(
        self, i: int, costmap: bool = False, oracle: bool = False, path: TrackedPath | None = None
    ) -> Observation:
        return self.core.observe(self.time, costmap, path)


class NavCore:
    """The node's state and its control step (no ROS types: plain numbers and arrays)."""

    def __init__(self, config: NodeConfig) -> None:
        from navkit.registry import follower_spec_for, make_follower, make_planner

        self.config = config
        self.robot = config.robot_config()
        self.sensor = config.sensor_config()
        self.planner: Planner = make_planner(config.planner)
        fspec = follower_spec_for(self.planner, config.follower or None)
        self.follower_spec = fspec
        self.follower: Follower | None = None if fspec == "none" else make_follower(fspec)
        self.renderer = CostmapRenderer(self.sensor, self.robot)
        n = self.sensor.n_beams
        self._blank = self.renderer.render(np.full(n, self.sensor.max_range))
        self._row0 = self.sensor.costmap_size - self.sensor.costmap_rows_behind
        self._col0 = self.sensor.costmap_size // 2
        self._nav_angles = self.sensor.beam_angles
        self.state = RobotState(0.0, 0.0, 0.0)
        self.odom_stamp: float | None = None
        self.scan: Scan | None = None
        self._scan_cache: dict[str, Any] = {}
        self._beam_cache: tuple[Any, ...] | None = None
        self.goal: FloatArray | None = None
        self.route: FloatArray | None = None
        """Route poses (N, 3) of the current goal, None without one."""
        self.subgoals: Any = None
        """The goal's :class:`navkit.routes.SubgoalTracker` (None without a route)."""
        self.goal_array = np.zeros(3)
        """The planner's goal at this step: the sub-goal on the route, else the goal."""
        self.active = False
        self._pending_reset = False
        self._t0 = 0.0
        self._bounds = (0.0, 0.0, 10.0, 10.0)
        self._robot = _robot_host(self.planner, self.follower)
        """The host's per-robot state and logic, as in :func:`navkit.sim.run_episode`."""
        self._host = _Host(self)

    # -- inputs ----------------------------------------------------------------------------
    def set_odom(
        self, x: float, y: float, theta: float, v: float, yaw_rate: float, stamp: float
    ) -> None:
        """Odometry of base_link in the odometry frame: pose [m, m, rad], speed [m/s], yaw rate
        [rad/s], time [s]."""
        delta = self.state.delta
        if abs(v) >= STANDSTILL:
            lim = self.robot.max_steer
            delta = min(max(math.atan(yaw_rate * self.robot.wheelbase / v), -lim), lim)
        self.state = RobotState(float(x), float(y), wrap_angle(float(theta)), float(v), delta)
        self._host.robots[0].state = self.state
        self.odom_stamp = stamp

    def set_scan(self, scan: Scan) -> None:
        """The newest laser scan."""
        self.scan = scan
        self._scan_cache = {}

    def set_goal(self, pose: FloatArray, route: FloatArray | None = None) -> None:
        """A new goal pose (x, y, theta) in the odometry frame [m, m, rad], optionally with a
        route to it (poses (N, 3) before the goal; the robot's pose is prepended when the
        route starts elsewhere): the next step starts a new episode (planner and follower
        reset)."""
        self.goal = np.asarray(pose, dtype=float).copy()
        r = None if route is None else np.asarray(route, dtype=float).reshape(-1, 3)
        self.route = r if r is not None and len(r) else None
        self.active = True
        self._pending_reset = True

    def cancel(self) -> None:
        """Drop the goal: no more commands until the next one."""
        self.active = False
        self.goal = None

    # -- observation -----------------------------------------------------------------------
    def _beams(self, n: int, angle_min: float, angle_increment: float) -> tuple[Any, ...]:
        """Beam angles of a scan's geometry (snapped to navkit's own when within
        ``ANGLE_SNAP``) with their cosines and sines; cached, as a laser keeps its geometry."""
        key = (n, angle_min, angle_increment)
        beams = self._beam_cache
        if beams is None or beams[0] != key:
            angles: FloatArray = angle_min + angle_increment * np.arange(n, dtype=float)
            nav = self._nav_angles
            if n == len(nav) and np.abs(angles - nav).max() <= ANGLE_SNAP:
                angles = nav
            beams = (key, angles, np.cos(angles), np.sin(angles))
            self._beam_cache = beams
        return beams[1:]

    def _points(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Clean ranges, beam angles, and the returns' (forward, left) [m] from the footprint
        centre, for the current scan (cached per scan)."""
        c = self._scan_cache
        if "fwd" in c:
            return c["ranges"], c["angles"], c["fwd"], c["left"]
        sc = self.scan
        assert sc is not None
        mr = self.sensor.max_range
        r = np.asarray(sc.ranges, dtype=float)
        angles, cos_all, sin_all = self._beams(len(r), sc.angle_min, sc.angle_increment)
        lo = max(sc.range_min, 0.0)
        hi = min(sc.range_max, mr) if sc.range_max > 0 else mr
        # a return: within [lo, hi) (NaN and infinite ranges compare False: no return)
        ok = (r >= lo) & (r < hi)
        ranges: FloatArray = np.where(ok, r, mr)
        cfg = self.config
        ca: FloatArray = cos_all[ok]
        sa: FloatArray = sin_all[ok]
        rh: FloatArray = r[ok]
        if cfg.laser_yaw == 0.0:
            fwd = rh * ca + cfg.laser_x
            left = rh * sa + cfg.laser_y
        else:
            cy, sy = math.cos(cfg.laser_yaw), math.sin(cfg.laser_yaw)
            lx, ly = rh * ca, rh * sa
            fwd = cy * lx - sy * ly + cfg.laser_x
            left = sy * lx + cy * ly + cfg.laser_y
        c.update(ranges=ranges, angles=angles, fwd=fwd, left=left)
        return ranges, angles, fwd, left

    def costmap(self) -> np.ndarray:
        """The egocentric costmap of the current scan (navkit's layout and cell rule)."""
        c = self._scan_cache
        if "costmap" not in c:
            _, _, fwd, left = self._points()
            img = self._blank.copy()
            res = self.sensor.costmap_resolution
            n = self.sensor.costmap_size
            rows = np.floor(self._row0 - fwd / res).astype(np.intp)
            cols = np.floor(self._col0 - left / res).astype(np.intp)
            ok = (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
            img[rows[ok], cols[ok]] = 255
            c["costmap"] = img
        out: np.ndarray = c["costmap"]
        return out

    def obstacle_points(self) -> FloatArray:
        """The returns as discs (M, 3) in the odometry frame, placed with the current pose:
        one at the centre of each occupied ``obstacle_cell``, of ``obstacle_radius``."""
        c = self._scan_cache
        key = (self.state.x, self.state.y, self.state.theta)
        if c.get("circles_pose") == key:
            cached: FloatArray = c["circles"]
            return cached
        _, _, fwd, left = self._points()
        if len(fwd) == 0:
            return EMPTY_CIRCLES
        s = self.state
        off = self.robot.center_offset
        co, si = math.cos(s.theta), math.sin(s.theta)
        x = s.x + off * co + co * fwd - si * left
        y = s.y + off * si + si * fwd + co * left
        cell = self.config.obstacle_cell
        # one point per occupied cell of a grid fixed in the odometry frame, at the cell's
        # centre: a wall seen again from elsewhere gives the same points (planners that
        # remember obstacles, TEB and OMPL, keep a bounded set)
        kx = np.floor(x / cell).astype(np.int64)
        ky = np.floor(y / cell).astype(np.int64)
        keys = np.sort((kx << 32) + (ky & 0xFFFFFFFF))
        first = np.empty(len(keys), dtype=bool)
        first[0] = True
        np.not_equal(keys[1:], keys[:-1], out=first[1:])
        cells = keys[first]  # np.unique's result, without its checks
        out = np.zeros((len(cells), 3))
        out[:, 0] = ((cells >> 32) + 0.5) * cell
        out[:, 1] = (((cells & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000 + 0.5) * cell
        out[:, 2] = self.config.obstacle_radius
        c["circles_pose"] = key
        c["circles"] = out
        return out

    def observe(self, t: float, costmap: bool, path: TrackedPath | None) -> Observation:
        """The planner observation at episode time ``t`` [s]."""
        ranges, angles, _, _ = self._points()
        st = self.state
        goal = self.goal_array
        return Observation(
            time=t,
            state=st.copy(),
            goal=goal,
            relative_goal=relative_goal(st.x, st.y, st.theta, goal),
            laser=ranges,
            laser_angles=angles,
            costmap=self.costmap() if costmap else None,
            circles=self.obstacle_points(),
            agents=AgentObservation(),
            bounds=self._bounds,
            path=path,
            robot_index=0,
            route=None if self.subgoals is None else self.subgoals.route.poses,
        )

    # -- control step ----------------------------------------------------------------------
    def _reset_episode(self, now: float) -> None:
        from navkit.scenarios import RobotSpec, Scenario

        assert self.goal is not None
        st = self.state
        m = self.sensor.max_range
        route = self.route if self.route is not None else np.zeros((0, 3))
        pts = np.vstack(([st.x, st.y], self.goal[:2], route[:, :2]))
        lo = pts.min(axis=0) - m
        hi = pts.max(axis=0) + m
        self._bounds = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        w, h = float(hi[0] - lo[0]), float(hi[1] - lo[1])
        if max(w, h) > MAX_ARENA:
            self.cancel()
            raise NavkitError(
                f"goal {tuple(self.goal)} is {max(w, h) - 2 * m:.0f} m away; at most "
                f"{MAX_ARENA - 2 * m:.0f} m"
            )
        # A stand-in scenario for the planner's context: the robot, no arena walls (the
        # laser sees the real ones); start and goal shifted into its arena.
        shift = np.array([lo[0], lo[1], 0.0])
        scenario = Scenario(
            robots=(
                RobotSpec(
                    tuple(st.pose - shift),
                    tuple(self.goal - shift),
                ),
            ),
            arena=(w, h),
            walls=False,
            goal_tolerance=self.config.goal_tolerance,
            robot=self.robot,
            name="ros",
            family="ros",
            seed=self.config.seed,
        )
        self.subgoals = self._tracker() if self.route is not None else None
        self.planner.reset(PlannerContext(scenario, self.robot, 0, self.config.seed))
        if self.follower is not None:
            self.follower.reset(self.robot)
        self._t0 = now
        self._robot = _robot_host(self.planner, self.follower)
        self._pending_reset = False

    def _tracker(self) -> Any:
        """The sub-goal rule on the route from where the robot is (prepended when the route
        starts elsewhere), without a map: every sub-goal counts as in sight and the route is
        never re-planned (the node has no map; the route's sender re-plans)."""
        from navkit.routes import Route, RouteConfig, SubgoalTracker

        assert self.goal is not None and self.route is not None
        st = self.state
        poses = np.vstack((self.route, self.goal[None]))
        if math.hypot(poses[0, 0] - st.x, poses[0, 1] - st.y) > 1e-3:
            head = math.atan2(poses[0, 1] - st.y, poses[0, 0] - st.x)
            poses = np.vstack(([st.x, st.y, head], poses))
        keep = np.concatenate(([True], np.hypot(*np.diff(poses[:, :2], axis=0).T) > 1e-9))
        poses = poses[keep]
        if len(poses) < 2:
            return None
        cfg = RouteConfig(lookahead=self.config.route_lookahead)
        return SubgoalTracker(_no_map_grid(), self.goal, cfg, Route(poses), replannable=False)

    @property
    def statuses(self) -> dict[str, int]:
        """Count of every plan and follower status since the current goal began."""
        return self._robot.statuses

    def ready(self) -> bool:
        """A goal is active and a scan and odometry have arrived."""
        return self.active and self.scan is not None and self.odom_stamp is not None

    def step(self, now: float) -> StepOutput | None:
        """One control step at time ``now`` [s]; None when there is nothing to command (no goal,
        or no scan or odometry yet)."""
        from navkit.sim import PLAN_LOG_EVERY

        if not self.ready():
            return None
        assert self.goal is not None
        if self._pending_reset:
            self._reset_episode(now)
        st = self.state
        if math.hypot(st.x - self.goal[0], st.y - self.goal[1]) <= self.config.goal_tolerance:
            self.cancel()
            return StepOutput(0.0, st.delta, "reached")
        if self.config.trigger == "timer":
            assert self.scan is not None and self.odom_stamp is not None
            age = now - min(self.scan.stamp, self.odom_stamp)
            if age > self.config.scan_timeout:
                return StepOutput(0.0, st.delta, "brake", info={"stale": age})
        self.goal_array = (
            self.goal
            if self.subgoals is None
            else self.subgoals.subgoal(st.x, st.y, now - self._t0)
        )
        host = self._host
        host.goals[0] = self.goal  # the follower stops at the goal, not at sub-goals
        host.time = now - self._t0
        robot = self._robot
        n_plans = len(robot.plans)
        n_lat = len(robot.latencies)
        try:
            cmd = robot.decide(cast("Simulation", host), 0)
        except Exception as exc:
            why = f"{type(exc).__name__}: {exc}"
            return StepOutput(0.0, st.delta, "error", info={"error": why})
        plan_time = float(sum(robot.latencies[n_lat:]))
        path = robot.plans[-1][1] if len(robot.plans) > n_plans else None
        # bounded memory; whole blocks of PLAN_LOG_EVERY keep the host's trajectory cadence
        if len(robot.plans) > 64:
            del robot.plans[:-1]
        if len(robot.latencies) > 64 * PLAN_LOG_EVERY:
            del robot.latencies[: 63 * PLAN_LOG_EVERY]
        if cmd is None or not (math.isfinite(cmd[0]) and math.isfinite(cmd[1])):
            return StepOutput(0.0, st.delta, "brake", path, plan_time)
        return StepOutput(float(cmd[0]), float(cmd[1]), "drive", path, plan_time)

    def close(self) -> None:
        self.planner.close()
