"""Moving agents (pedestrians, non-controlled robots) through one small interface.

An :class:`AgentGroup` owns a set of agents of one behaviour model and advances them all at
once (vectorised). The world holds several groups. Every group exposes ``positions (N, 2)``
[m], ``velocities (N, 2)`` [m/s] and ``radii (N,)`` [m]; the world and the sensors only read
those. Behaviour models are registered by name with a lazy ``"module:Class"`` import:

* ``waypoint``: scripted; walks at its preferred speed through its waypoints in turn, then
  follows ``on_arrival`` (stop, loop over the waypoints, or ping-pong back).
* ``constant_velocity``: scripted; moves with a fixed velocity (first waypoint minus start,
  normalised to the preferred speed), ignoring everything.
* ``orca``, ``social_force``: reactive crowd models (see :mod:`navkit.crowds`).

Agents are discs. Robots driven by planners are *not* agent groups: the simulator passes
them to the groups as :class:`ExternalAgents` so reactive models can avoid them.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from navkit.config import ConfigError, require
from navkit.geometry import EMPTY_CIRCLES, EMPTY_RECTS, FloatArray

MAX_AGENT_SPEED = 10.0
"""Fastest preferred speed of a scenario agent [m/s] (a sprinting pedestrian is about 7)."""


@dataclass(frozen=True)
class AgentSpec:
    """One agent of a scenario: start, route and preferences."""

    start: tuple[float, float]
    """Start position [m]."""
    waypoints: tuple[tuple[float, float], ...] = ()
    """Goals visited in turn [m]; for ``constant_velocity`` the first one sets the direction."""
    model: str = "waypoint"
    """Behaviour model name (see the module docstring)."""
    speed: float = 1.0
    """Preferred speed [m/s]."""
    radius: float = 0.2
    """Disc radius [m]."""
    on_arrival: Literal["stop", "loop", "pingpong", "new_goal"] = "stop"
    """What the agent does after its last waypoint (``new_goal``: a random free point)."""
    kind: Literal["pedestrian", "robot"] = "pedestrian"
    """Drawn and counted as a pedestrian or as a (non-controlled) robot."""

    def __post_init__(self) -> None:
        require(
            self.model in AGENT_MODELS,
            "model",
            f"unknown model {self.model!r}; known models are {sorted(AGENT_MODELS)}",
        )
        require(
            0 <= self.speed <= MAX_AGENT_SPEED,
            "speed",
            f"must be in [0, {MAX_AGENT_SPEED:g}] m/s, got {self.speed}",
        )
        require(self.radius > 0, "radius", f"must be positive, got {self.radius}")


@dataclass
class ExternalAgents:
    """Discs the groups must see but do not move: the planner-driven robots, other groups."""

    positions: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    velocities: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    radii: FloatArray = field(default_factory=lambda: np.zeros(0))


@dataclass
class AgentContext:
    """What a group may read when it steps: the static world and the other movers."""

    circles: FloatArray = field(default_factory=lambda: EMPTY_CIRCLES)
    rects: FloatArray = field(default_factory=lambda: EMPTY_RECTS)
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 10.0, 10.0)
    """Arena ``(xmin, ymin, xmax, ymax)`` [m]."""
    others: ExternalAgents = field(default_factory=ExternalAgents)


class AgentGroup(ABC):
    """A set of agents that share one behaviour model; stepped together."""

    positions: FloatArray
    velocities: FloatArray
    radii: FloatArray

    def __init__(self, specs: list[AgentSpec], rng: np.random.Generator) -> None:
        self.specs = list(specs)
        self.rng = rng
        n = len(specs)
        self.positions = np.array([s.start for s in specs], dtype=float).reshape(n, 2)
        self.velocities = np.zeros((n, 2))
        self.radii = np.array([s.radius for s in specs], dtype=float)
        self.pref_speeds = np.array([s.speed for s in specs], dtype=float)
        self.kinds = [s.kind for s in specs]
        self._wp_index = np.zeros(n, dtype=int)
        self._wp_dir = np.ones(n, dtype=int)
        self.goals = np.array(
            [s.waypoints[0] if s.waypoints else s.start for s in specs], dtype=float
        ).reshape(n, 2)

    def __len__(self) -> int:
        return len(self.specs)

    @abstractmethod
    def step(self, dt: float, ctx: AgentContext) -> None:
        """Advance every agent by ``dt`` [s], updating positions and velocities."""

    # -- shared route logic ------------------------------------------------------------
    def preferred_velocities(self) -> FloatArray:
        """Velocity [m/s] toward each agent's current goal at its preferred speed (zero for an
        agent standing on its goal). Models that must not overshoot cap it themselves."""
        d = self.goals - self.positions
        dist = np.hypot(d[:, 0], d[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(dist[:, None] > 1e-9, d / dist[:, None], 0.0)
        return u * self.pref_speeds[:, None]

    def update_goals(self, ctx: AgentContext, tolerance: float = 0.1) -> None:
        """Advance waypoint indices of agents within ``tolerance`` [m] of their goal."""
        d = np.hypot(*(self.goals - self.positions).T)
        for i in np.flatnonzero(d < tolerance):
            spec = self.specs[i]
            wps = spec.waypoints
            if not wps:
                continue
            k = self._wp_index[i] + self._wp_dir[i]
            if 0 <= k < len(wps):
                self._wp_index[i] = k
            elif spec.on_arrival == "loop":
                k = 0
                self._wp_index[i] = 0
            elif spec.on_arrival == "pingpong":
                self._wp_dir[i] *= -1
                k = self._wp_index[i] + self._wp_dir[i]
                if not 0 <= k < len(wps):
                    k = self._wp_index[i]
                self._wp_index[i] = k
            elif spec.on_arrival == "new_goal":
                self.goals[i] = self._random_free_point(ctx, self.radii[i])
                continue
            else:  # stop
                continue
            self.goals[i] = wps[self._wp_index[i]]

    def _random_free_point(self, ctx: AgentContext, radius: float) -> FloatArray:
        from navkit.geometry import points_in_free_space

        xmin, ymin, xmax, ymax = ctx.bounds
        for _ in range(100):
            p = self.rng.uniform((xmin + radius, ymin + radius), (xmax - radius, ymax - radius))
            if points_in_free_space(p[None], ctx.circles, ctx.rects, margin=radius)[0]:
                return p
        return self.positions[0].copy()


class ScriptedAgents(AgentGroup):
    """The ``waypoint`` model: each agent walks straight to its goal at its preferred speed,
    ignoring everyone (the tests' deterministic agent)."""

    def step(self, dt: float, ctx: AgentContext) -> None:
        d = self.goals - self.positions
        dist = np.hypot(d[:, 0], d[:, 1])
        speed = np.minimum(self.pref_speeds, dist / dt)  # arrive exactly, never overshoot
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(dist[:, None] > 1e-12, d / dist[:, None], 0.0)
        self.velocities = u * speed[:, None]
        self.positions = self.positions + self.velocities * dt
        self.update_goals(ctx, tolerance=1e-6)


class ConstantVelocityAgents(AgentGroup):
    """The ``constant_velocity`` model: a fixed velocity [m/s] toward the first waypoint's
    direction at the preferred speed, forever."""

    def __init__(self, specs: list[AgentSpec], rng: np.random.Generator) -> None:
        super().__init__(specs, rng)
        d = self.goals - self.positions
        dist = np.hypot(d[:, 0], d[:, 1])
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(dist[:, None] > 1e-12, d / dist[:, None], 0.0)
        self.velocities = u * self.pref_speeds[:, None]

    def step(self, dt: float, ctx: AgentContext) -> None:
        self.positions = self.positions + self.velocities * dt


AGENT_MODELS: dict[str, str] = {
    "waypoint": "navkit.agents:ScriptedAgents",
    "constant_velocity": "navkit.agents:ConstantVelocityAgents",
    "orca": "navkit.crowds.orca:OrcaAgents",
    "social_force": "navkit.crowds.social_force:SocialForceAgents",
}


def register_agent_model(name: str, entry_point: str) -> None:
    """Register a behaviour model ``name`` as a lazy ``"module:Class"`` entry point."""
    AGENT_MODELS[name] = entry_point


def make_agent_groups(
    specs: list[AgentSpec],
    rng: np.random.Generator,
    params: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[AgentGroup]:
    """One group per behaviour model in ``specs`` (order of first appearance).

    ``params[model]``, if given, is passed to that model's constructor as ``params=``
    (e.g. ``{"orca": {"time_horizon": 3.0}}``); the model validates it."""
    by_model: dict[str, list[AgentSpec]] = {}
    for s in specs:
        by_model.setdefault(s.model, []).append(s)
    groups = []
    for model, group_specs in by_model.items():
        if model not in AGENT_MODELS:
            raise ConfigError(
                f"agents.model: unknown model {model!r}; known models are {sorted(AGENT_MODELS)}"
            )
        mod, _, cls = AGENT_MODELS[model].partition(":")
        group_cls = getattr(importlib.import_module(mod), cls)
        kw = {} if not params or model not in params else {"params": params[model]}
        groups.append(group_cls(group_specs, rng, **kw))
    return groups
