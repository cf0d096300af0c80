"""The one planner interface and the follower interface.

A *planner* turns an :class:`Observation` into a :class:`PlanResult`. The plan is either a
:class:`PathPlan` (poses, optionally timed, in the world frame) that a *follower* executes,
or a :class:`CommandPlan` (speed and steering) applied directly. Failures are typed
:class:`PlanStatus` values the harness counts; a planner never needs to raise for them.

Like stable-baselines3's public/private split, the public methods :meth:`Planner.reset` and
:meth:`Planner.plan` wrap the private hooks ``_reset`` and ``_plan`` that subclasses
implement: the public methods time the call, validate the output (shapes, finiteness) and
turn an invalid output into ``INVALID_OUTPUT`` instead of letting it reach the robot.

When the host calls :meth:`Planner.plan`:

* ``kind == "command"`` planners: every control step.
* ``kind == "path"`` planners: when there is no current path, when the follower has finished
  the current one, and every ``replan_period`` [s] if that is not ``None``; also when the
  planner's :meth:`Planner.wants_replan` hook says so (e.g. PathRL's safety interruption).

Batched planning: in a multi-robot episode every robot has its own copy of the planner. A
planner whose copies compute their plans with one shared model (the learned planners: one
policy forward) returns a non-``None`` :meth:`Planner.batch_key`; the host then hands all the
robots of equal key that plan at the same step to one :meth:`Planner.plan_batch` call
(``_plan_batch`` does the work; by default one ``_plan`` per robot). A planner whose key is
``None`` (the default) is always called one robot at a time.
"""

from __future__ import annotations

import enum
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from navkit.config import from_mapping
from navkit.geometry import EMPTY_CIRCLES, EMPTY_RECTS, FloatArray
from navkit.robot import RobotConfig, RobotState

if TYPE_CHECKING:
    from navkit.paths import TrackedPath
    from navkit.scenarios import Scenario


class PlanStatus(enum.Enum):
    """Outcome of one planning call."""

    OK = "ok"
    NO_PATH = "no_path"
    """The planner found no path (e.g. a sampling planner within its budget)."""
    SOLVER_FAILED = "solver_failed"
    """An optimiser did not converge; the plan, if any, is a fallback."""
    TIMEOUT = "timeout"
    """The planner ran out of its time budget."""
    INVALID_OUTPUT = "invalid_output"
    """The planner returned something malformed or non-finite; it was discarded."""


PATH_EXTENSIONS: tuple[str, ...] = ("straight", "arc")
"""How a :class:`PathPlan` may continue beyond its last pose (see ``PathPlan.extension``)."""


@dataclass
class PathPlan:
    """A path in the world frame for a follower.

    ``poses`` is ``(N, 3)`` [m, m, rad], N >= 2. ``times`` [s from now], if given, makes it a
    timed trajectory (the MPC follower can track it in time). ``speed`` [m/s], if given, is
    the speed the follower should drive it at (PathRL's fixed linear velocity); ``None`` lets
    the follower choose up to the robot's maximum. ``extension`` says how the path continues
    beyond its last pose, for a follower whose look-ahead reaches past the end of an
    intermediate path: ``"straight"`` along the final heading (the default), or ``"arc"``
    along a circle of the path's end curvature (so a sequence of short paths of the same
    curvature is followed at constant steering; PathRL checkpoints trained with it).
    """

    poses: FloatArray
    times: FloatArray | None = None
    speed: float | None = None
    extension: Literal["straight", "arc"] = "straight"


@dataclass
class CommandPlan:
    """A direct command: speed [m/s] and front-wheel angle [rad]."""

    v: float
    delta: float


@dataclass
class PlanResult:
    """What a planning call returns. ``plan`` may be ``None`` on failure (the host brakes)
    or a fallback plan alongside a failure status."""

    status: PlanStatus
    plan: PathPlan | CommandPlan | None = None
    info: dict[str, Any] = field(default_factory=dict)
    latency: float = 0.0
    """Wall time of the call [s], filled by :meth:`Planner.plan`."""


@dataclass
class AgentObservation:
    """Agents the robot perceives: discs with velocities (world frame)."""

    positions: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    velocities: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: FloatArray = field(default_factory=lambda: np.zeros(0))
    kinds: tuple[str, ...] = ()


@dataclass
class Observation:
    """Everything a planner may use at one control step.

    ``laser`` ranges [m] (NaN-free, max range where nothing is hit) and ``costmap`` (uint8,
    egocentric, only rendered when the planner sets ``needs_costmap``) are the robot's
    sensors. ``circles``/``rects`` are the static obstacles and ``agents`` the moving ones
    *within sensor range* (the whole map if the planner sets ``oracle``).
    """

    time: float
    """Simulation time [s]."""
    state: RobotState
    goal: FloatArray
    """Goal pose (x, y, theta) in the world frame."""
    relative_goal: FloatArray
    """Goal (x, y, alpha) in the robot frame [m, m, rad]."""
    laser: FloatArray
    laser_angles: FloatArray
    """Beam angles [rad] in the robot frame."""
    costmap: np.ndarray | None = None
    circles: FloatArray = field(default_factory=lambda: EMPTY_CIRCLES)
    rects: FloatArray = field(default_factory=lambda: EMPTY_RECTS)
    agents: AgentObservation = field(default_factory=AgentObservation)
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 10.0, 10.0)
    path: TrackedPath | None = None
    """The path being followed (for path planners), with the robot's progress on it."""
    robot_index: int = 0
    """Which robot this is, in multi-robot scenes."""
    route: FloatArray | None = None
    """The global route ``(N, 3)`` when the host runs one (:mod:`navkit.routes`); ``goal`` and
    ``relative_goal`` are then the sub-goal on it."""


@dataclass
class PlannerContext:
    """Given to :meth:`Planner.reset` at the start of an episode."""

    scenario: Scenario
    robot: RobotConfig
    robot_index: int = 0
    seed: int = 0


@dataclass(frozen=True)
class NoOptions:
    """Options of a planner that has none."""


class Configurable:
    """Options in a frozen dataclass :attr:`Config`: ``Cls(config)`` takes a config object,
    ``Cls(key=value, ...)`` builds one with unknown keys rejected and values coerced to the
    field types (:func:`navkit.config.from_mapping`), never both."""

    Config: ClassVar[type] = NoOptions

    def __init__(self, config: Any = None, **options: Any) -> None:
        if config is not None and options:
            raise TypeError("pass either a config object or keyword options, not both")
        self.config = (
            config
            if config is not None
            else from_mapping(self.Config, options, where=type(self).__name__)
        )


class Planner(Configurable, ABC):
    """Base class of every planner. Subclasses implement ``_reset`` and ``_plan``."""

    kind: ClassVar[Literal["path", "command"]] = "path"
    needs_costmap: ClassVar[bool] = False
    """Set True if ``_plan`` reads ``obs.costmap`` (rendering it costs time)."""
    replan_period: float | None = None
    """[s] For path planners: replan at least this often; None replans only when done."""
    oracle: bool = False
    """If True the observation carries the whole map, not just what is in sensor range."""
    preferred_follower: str | None = None
    """For path planners: the follower spec (``"id[:key=value,...]"``) its paths are made for,
    e.g. the one a learned planner was trained with. The host uses it when no follower is
    named; None = the host's default (``pure_pursuit``)."""

    Config: ClassVar[type] = NoOptions
    """Frozen dataclass of the planner's options; ``make_planner("id:key=value")`` fills it
    with unknown keys rejected and values coerced to the field types."""

    def reset(self, ctx: PlannerContext) -> None:
        """Prepare for a new episode (scenario, robot, seed)."""
        self._ctx = ctx
        self._reset(ctx)

    def plan(self, obs: Observation) -> PlanResult:
        """Plan from ``obs``; times the call and validates the output."""
        t0 = time.perf_counter()
        try:
            result = self._plan(obs)
        finally:
            latency = time.perf_counter() - t0
        result = validate_result(result, self.kind)
        result.latency = latency
        return result

    def wants_replan(self, obs: Observation) -> bool:
        """Hook: return True to be asked for a new path now (path planners only)."""
        return False

    @classmethod
    def seed_options(cls, options: Mapping[str, str]) -> list[dict[str, str]]:
        """Hook: the options of the further training seeds (seeds 1, 2, ...) of the trained
        model that ``options`` (this planner's spec options) name, each a full option set;
        ``[]`` (the default) for a planner with no trained model or no further seeds. The
        report runs every seed and gives their mean (``navkit.registry.seed_specs``)."""
        return []

    def batch_key(self) -> Hashable | None:
        """Hook: a key shared by copies of this planner that can plan together.

        Planners of one class with equal non-``None`` keys must give, through
        :meth:`plan_batch` of any one of them, the results their own :meth:`plan` calls would
        give (the learned planners: copies of one loaded policy, whose batched forward is
        bit-identical to one forward per robot). The host asks once per episode, after
        :meth:`reset`. ``None`` (the default): this planner is planned one robot at a time."""
        return None

    def plan_batch(
        self, planners: Sequence[Planner], observations: Sequence[Observation]
    ) -> list[PlanResult]:
        """Plan for every ``planners[k]`` from ``observations[k]`` in one call (``self`` does
        the shared work; every planner must have ``self``'s :meth:`batch_key`).

        Times the call and validates each result as :meth:`plan` does. Latency: every
        result's ``latency`` is the call's wall time divided by the number of planners (the
        mean cost per robot; each robot waited the whole wall time), and ``info["batch_size"]``
        is that number. Raises ``ValueError`` on mismatched inputs or a result list of the
        wrong length."""
        planners, observations = list(planners), list(observations)
        if len(planners) != len(observations):
            raise ValueError(
                f"plan_batch: {len(planners)} planners but {len(observations)} observations"
            )
        key = self.batch_key()
        if key is None or any(type(p) is not type(self) or p.batch_key() != key for p in planners):
            raise ValueError(
                f"plan_batch: every planner must be a {type(self).__name__} with this "
                "planner's non-None batch_key()"
            )
        t0 = time.perf_counter()
        try:
            results = self._plan_batch(planners, observations)
        finally:
            wall = time.perf_counter() - t0
        if not isinstance(results, list) or len(results) != len(planners):
            got = len(results) if isinstance(results, list) else type(results).__name__
            raise ValueError(f"_plan_batch returned {got} results for {len(planners)} planners")
        out = []
        for r in results:
            r = validate_result(r, self.kind)
            r.latency = wall / len(planners)
            r.info["batch_size"] = len(planners)
            out.append(r)
        return out

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        """Hook: one result per planner; the default calls each planner's ``_plan``."""
        return [p._plan(o) for p, o in zip(planners, observations, strict=True)]

    @abstractmethod
    def _reset(self, ctx: PlannerContext) -> None: ...

    @abstractmethod
    def _plan(self, obs: Observation) -> PlanResult: ...

    def close(self) -> None:
        """Release resources (solvers, processes)."""


def validate_result(result: Any, kind: str) -> PlanResult:
    """Turn a malformed planner output into ``INVALID_OUTPUT`` with the reason in ``info``."""

    def invalid(why: str) -> PlanResult:
        return PlanResult(PlanStatus.INVALID_OUTPUT, None, {"error": why})

    if not isinstance(result, PlanResult):
        return invalid(f"planner returned {type(result).__name__}, not PlanResult")
    plan = result.plan
    if plan is None:
        if result.status is PlanStatus.OK:
            return invalid("status OK but no plan")
        return result
    if isinstance(plan, CommandPlan):
        if kind != "command":
            return invalid("a path planner returned a CommandPlan")
        if not (math.isfinite(plan.v) and math.isfinite(plan.delta)):
            return invalid(f"non-finite command v={plan.v}, delta={plan.delta}")
        return result
    if isinstance(plan, PathPlan):
        if kind != "path":
            return invalid("a command planner returned a PathPlan")
        p = np.asarray(plan.poses, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
            return invalid(f"path poses must be (N>=2, 3), got shape {p.shape}")
        if not np.isfinite(p).all():
            return invalid("path contains non-finite poses")
        if plan.times is not None:
            t = np.asarray(plan.times, dtype=float)
            if t.shape != (len(p),) or not np.isfinite(t).all() or (np.diff(t) < 0).any():
                return invalid("path times must be finite, non-decreasing, one per pose")
        if plan.speed is not None and not (math.isfinite(plan.speed) and plan.speed >= 0):
            return invalid(f"path speed must be finite and >= 0, got {plan.speed}")
        if plan.extension not in PATH_EXTENSIONS:
            return invalid(
                f"path extension {plan.extension!r} unknown; known: {list(PATH_EXTENSIONS)}"
            )
        plan.poses = p
        return result
    return invalid(f"plan has unknown type {type(plan).__name__}")


@dataclass
class FollowerCommand:
    """One follower output: speed [m/s], steering [rad], and whether the path is done."""

    v: float
    delta: float
    done: bool = False
    status: str | None = None
    """A follower failure (e.g. ``"solver_failed"``), counted in the episode; None when fine."""


class Follower(Configurable, ABC):
    """Executes a :class:`PathPlan`. The host tracks progress along the path (pruning) in a
    :class:`navkit.paths.TrackedPath`, so followers only turn (state, path) into a command."""

    def reset(self, robot: RobotConfig) -> None:
        self.robot = robot
        self._reset(robot)

    def _reset(self, robot: RobotConfig) -> None:
        """Hook: per-episode initialisation."""

    def new_path(self, path: TrackedPath) -> None:
        """Hook: a new path was handed over (warm starts can be reset here)."""

    @abstractmethod
    def command(
        self, state: RobotState, path: TrackedPath, goal_is_path_end: bool
    ) -> FollowerCommand:
        """Command for this control step. ``goal_is_path_end`` is True when the path ends at
        the episode goal (slow down and stop there); False for intermediate paths."""
