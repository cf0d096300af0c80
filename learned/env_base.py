"""The base of navkit's learning environments (``navkit/PathRL-v0``, ``navkit/Velocity-v0``).

:class:`LearningEnv` holds what every learning environment does the same way; a subclass
holds only what differs: how an action becomes robot commands and how long one decision
lasts (one Bézier path of several control steps for PathRL, one 0.1 s control step for the
velocity baselines), its reward terms and its observation encoding.

What the base does:

* **Scenes.** Each reset draws a family from the current curriculum stage
  (:meth:`LearningEnv.set_stage`: families and weights) and a scene seed from the seed plan's
  ``train`` range (:func:`navkit.seeds.seed_range`), both from the env's RNG (seeded by
  ``reset(seed=...)``). With ``new_scene_prob < 1`` a pool of recent scenes per family is
  reused (a scene costs about 25 ms to generate, its corridor check), and an explicit
  ``reset(seed=...)`` clears the pool so resets are reproducible.
* **Reset options**, one name per thing: ``{"family": F, "scene_seed": S}`` pins the family
  and/or the scene seed (the missing one is drawn as above), ``{"scenario": Scenario}`` runs
  a given scene. Unknown keys are refused. ``info`` of reset: ``family``, ``scene_seed``,
  ``scenario`` (the scene's name).
* **Stepping the world.** Robot 0 is the learner's; other robots of a scene (``agents8``)
  follow the straight line to their goals with a path follower (non-reactive peers), unless
  the environment drives every robot (:meth:`LearningEnv.drive_all_robots`, the multi-robot
  environment :mod:`navkit.learned.multi_env`). One control step
  (:meth:`LearningEnv._advance_all`) is the simulator's episode step
  (:func:`navkit.sim.advance`, as in :func:`navkit.sim.run_episode`) with every robot's
  command: a collision or arrival ends a robot with its :class:`navkit.sim.Outcome`; the
  episode times out after ``round(time_limit / dt)`` control steps.
* **Decisions.** A subclass turns an action of robot ``i`` into a :class:`Decision`
  (:meth:`LearningEnv._begin`): the robot commands it gives one control step at a time, and
  its reward terms when it ends. :meth:`LearningEnv.step` drives robot 0's decision to its
  end; the multi-robot environment drives the decisions of all robots at once, each ending
  on its own.
* **Frames.** :class:`FrameStack` keeps the last ``N_FRAMES`` costmaps and goal vectors,
  oldest first; the first frame of an episode fills the whole history.
* **Step results.** :meth:`LearningEnv.step` sums the subclass's reward terms (in their
  order) into the reward, times the config's ``reward_scale``, and returns every term unscaled in
  ``info`` with ``outcome`` (None while the episode runs), ``family`` and, at the end,
  ``is_success``. ``terminated``: any outcome but ``timeout``; ``truncated``: ``timeout``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np

from navkit.config import ConfigError, from_mapping, require
from navkit.paths import TrackedPath
from navkit.planning import Follower, PathPlan
from navkit.robot import RobotState
from navkit.scenarios import FAMILIES, Scenario, make_scenario
from navkit.seeds import seed_range
from navkit.sensing import SensorConfig, relative_goal
from navkit.sim import Outcome, Simulation, StepReport, advance

N_FRAMES = 3
"""Frames in an observation (the paper's three)."""
RESET_OPTIONS = ("family", "scene_seed", "scenario")
"""The keys ``reset(options=...)`` accepts."""


@dataclass(frozen=True)
class SceneConfig:
    """Scene sampling and goal normalisation shared by the learning environments' configs."""

    families: tuple[str, ...] = ("static16",)
    """Scenario families sampled at reset (a curriculum stage overrides them)."""
    weights: tuple[float, ...] = ()
    """Sampling weights of ``families`` (empty: uniform)."""
    goal_scale: float = 5.0
    """Relative goal x, y are divided by this [m] in the observation (angles by pi)."""
    new_scene_prob: float = 1.0
    """Probability of generating a new scene at reset instead of reusing a pooled one
    (1: always a new scene)."""
    scene_pool: int = 200
    """Scenes kept per family for reuse (with ``new_scene_prob < 1``)."""
    reward_scale: float = 1.0
    """Multiplies the returned reward (``info`` terms stay unscaled): 0.01 in the training
    configs keeps value targets O(1)."""

    def __post_init__(self) -> None:
        require(len(self.families) > 0, "families", "must name at least one family")
        for f in self.families:
            require(f in FAMILIES, "families", f"unknown family {f!r}; known: {sorted(FAMILIES)}")
        require(
            not self.weights or len(self.weights) == len(self.families),
            "weights",
            f"must have one weight per family ({len(self.families)})",
        )
        require(all(w >= 0 for w in self.weights), "weights", "must be >= 0")
        require(not self.weights or sum(self.weights) > 0, "weights", "must have a positive sum")
        require(self.goal_scale > 0, "goal_scale", "must be positive")
        require(0 <= self.new_scene_prob <= 1, "new_scene_prob", "must be in [0, 1]")
        require(self.scene_pool >= 1, "scene_pool", "must be >= 1")
        require(self.reward_scale > 0, "reward_scale", "must be positive")


def family_probabilities(families: tuple[str, ...], weights: tuple[float, ...]) -> np.ndarray:
    """Normalised sampling probabilities of ``families`` (uniform for empty ``weights``)."""
    w = np.asarray(weights if weights else (1.0,) * len(families), dtype=float)
    return w / w.sum()


class FrameStack:
    """The last ``n_frames`` costmaps ``(n, n)`` uint8 and goal vectors ``(goal_dim,)``
    float32, oldest first."""

    def __init__(self, costmap_size: int, goal_dim: int, n_frames: int = N_FRAMES) -> None:
        self.costmaps = np.zeros((n_frames, costmap_size, costmap_size), dtype=np.uint8)
        self.goals = np.zeros((n_frames, goal_dim), dtype=np.float32)

    def reset(self, costmap: np.ndarray, goal: np.ndarray) -> None:
        """Fill the whole history with one frame (the start of an episode)."""
        self.costmaps[:] = costmap
        self.goals[:] = goal

    def push(self, costmap: np.ndarray, goal: np.ndarray) -> None:
        """Append the newest frame, dropping the oldest."""
        self.costmaps[:-1] = self.costmaps[1:]
        self.costmaps[-1] = costmap
        self.goals[:-1] = self.goals[1:]
        self.goals[-1] = goal

    def observation(self) -> dict[str, np.ndarray]:
        """``{"costmap": (n_frames, n, n), "goal": (n_frames * goal_dim,)}`` (copies)."""
        return {"costmap": self.costmaps.copy(), "goal": self.goals.reshape(-1).copy()}


class Decision(Protocol):
    """One decision of one robot: the action of a step, driven one control step at a time."""

    def command(self) -> tuple[float, float] | None:
        """The robot's command ``(v [m/s], delta [rad])`` for the next control step, or None
        when the decision is over before it (a path driven to its end). Asked again before
        the step is driven, it returns the same command."""
        ...

    def stepped(self, report: StepReport, outcome: str | None) -> bool:
        """Record the control step just driven (``outcome``: the robot's, or None); True when
        the decision ends with it."""
        ...

    def finish(self, outcome: str | None) -> tuple[dict[str, float], str | None, dict[str, Any]]:
        """End the decision: its reward terms, the robot's outcome (the subclass may end the
        episode itself, e.g. a stall) and extra ``info``."""
        ...


class LearningEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Scene sampling, reset, world stepping and step results of a learning environment.

    Subclasses set ``reward_terms`` (the names of their ``info`` reward terms, in summation
    order) and ``config_class``, and implement :meth:`_setup` (spaces and own state, at the
    end of ``__init__``), :meth:`_start_robot` (robot ``i``'s state once the simulation of a
    new episode is built), :meth:`_begin` (robot ``i``'s :class:`Decision` of an action) and
    :meth:`_observe` (robot ``i``'s observation). Every per-robot hook takes the robot's
    index, so the same code drives robot 0 here and every robot of a multi-robot scene."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gymnasium API
    reward_terms: ClassVar[tuple[str, ...]] = ()
    """Names of the reward terms in ``info``, in the order they are summed."""
    config_class: ClassVar[type[SceneConfig]] = SceneConfig
    """The config dataclass (a mapping given as ``config`` is read into it)."""

    def __init__(
        self,
        config: SceneConfig | Mapping[str, Any] | None = None,
        sensor: SensorConfig | None = None,
    ) -> None:
        super().__init__()
        if config is None:
            config = self.config_class()
        elif not isinstance(config, self.config_class):
            config = from_mapping(self.config_class, config, "env")
        self.config = config
        self.sensor = sensor or SensorConfig()
        self._families: tuple[str, ...] = config.families
        self._probs = family_probabilities(config.families, config.weights)
        self._pool: dict[str, list[Scenario]] = {}
        self.sim: Simulation | None = None
        self.scenario: Scenario | None = None
        self._limit = 0
        self._peer_follower: Follower | None = None
        self._peer_paths: list[TrackedPath | None] = []
        self._all_robots = False
        self._setup()

    def drive_all_robots(self) -> None:
        """Drive every robot of a scene by decisions (no straight-line peers); used by the
        multi-robot environment, which steps the world itself."""
        self._all_robots = True

    @property
    def driven_robots(self) -> int:
        """Robots driven by decisions in the current scene (1, or all of them)."""
        sim = self.sim
        assert sim is not None
        return len(sim.robots) if self._all_robots else 1

    # -- curriculum ----------------------------------------------------------------------
    def set_stage(
        self, families: tuple[str, ...] | list[str], weights: tuple[float, ...] | list[float] = ()
    ) -> None:
        """Curriculum hook: sample episodes from ``families`` with ``weights`` from the next
        reset on (checked as the config's ``families`` and ``weights``; with
        :meth:`drive_all_robots` as scene families of any robot count)."""
        fams, ws = tuple(families), tuple(weights)
        if self._all_robots:
            cfg: SceneConfig = SceneConfig(families=fams, weights=ws)
        else:
            cfg = replace(self.config, families=fams, weights=ws)
        self._families = cfg.families
        self._probs = family_probabilities(cfg.families, cfg.weights)

    # -- scenes --------------------------------------------------------------------------
    def _draw_family(self) -> str:
        return str(self._families[int(self.np_random.choice(len(self._families), p=self._probs))])

    def _draw_seed(self) -> int:
        train = seed_range("train")
        return int(self.np_random.integers(train.start, train.stop))

    def _sample_scene(self) -> Scenario:
        """A scene of the current stage: a pooled one or a new one from the train seeds."""
        rng = self.np_random
        fam = self._draw_family()
        pool = self._pool.setdefault(fam, [])
        prob = self.config.new_scene_prob
        if prob < 1.0 and pool and rng.uniform() >= prob:
            return pool[int(rng.integers(len(pool)))]
        sc = make_scenario(fam, self._draw_seed())
        if prob < 1.0:
            if len(pool) < self.config.scene_pool:
                pool.append(sc)
            else:
                pool[int(rng.integers(len(pool)))] = sc
        return sc

    def _scene_from_options(self, options: dict[str, Any]) -> Scenario:
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ConfigError(
                f"reset options: unknown key(s) {unknown}; known: {list(RESET_OPTIONS)} "
                "(the scene seed is 'scene_seed')"
            )
        if "scenario" in options:
            sc: Scenario = options["scenario"]
            return sc
        if "family" not in options and "scene_seed" not in options:
            return self._sample_scene()
        fam = options.get("family")
        fam = self._draw_family() if fam is None else str(fam)
        seed = options.get("scene_seed")
        seed = self._draw_seed() if seed is None else int(seed)
        return make_scenario(fam, seed)

    def _prepare(self, scenario: Scenario) -> Scenario:
        """The scene as this environment runs it (subclasses may change its robot or time
        limit, or refuse it)."""
        return scenario

    # -- gymnasium API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._pool.clear()
        sc = self._prepare(self._scene_from_options(dict(options or {})))
        self.scenario = sc
        self.sim = Simulation(sc, self.sensor, sc.seed)
        self._limit = max(1, round(sc.time_limit / sc.robot.dt))
        if not self._all_robots:
            self._start_peers(sc)
        for i in range(self.driven_robots):
            self._start_robot(i)
        return self._observe(0), {"family": sc.family, "scene_seed": sc.seed, "scenario": sc.name}

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if self.sim is None or self.scenario is None:
            raise ConfigError(f"{type(self).__name__}.step called before reset")
        decision = self._begin(0, action)
        outcome: str | None = None
        while (command := decision.command()) is not None:
            report, outcome = self._advance(command)
            if decision.stepped(report, outcome):
                break
        reward, terminated, truncated, info = self._result(*decision.finish(outcome))
        return self._observe(0), reward, terminated, truncated, info

    def _result(
        self, terms: dict[str, float], outcome: str | None, extra: dict[str, Any]
    ) -> tuple[float, bool, bool, dict[str, Any]]:
        """Reward, terminated, truncated and ``info`` of a finished decision."""
        assert self.scenario is not None
        terminated = outcome is not None and outcome != Outcome.TIMEOUT.value
        truncated = outcome == Outcome.TIMEOUT.value
        reward = float(sum(terms[k] for k in self.reward_terms)) * self.config.reward_scale
        info: dict[str, Any] = {
            **terms,
            **extra,
            "outcome": outcome,
            "family": self.scenario.family,
        }
        if terminated or truncated:
            info["is_success"] = outcome == Outcome.SUCCESS.value
        return reward, terminated, truncated, info

    # -- subclass hooks ------------------------------------------------------------------
    def _setup(self) -> None:
        """Called at the end of ``__init__``: spaces and the subclass's own state."""

    def _start_robot(self, i: int) -> None:
        """Robot ``i``'s state at the start of an episode (its first frame)."""
        raise NotImplementedError

    def _begin(self, i: int, action: np.ndarray) -> Decision:
        """Robot ``i``'s decision of ``action``."""
        raise NotImplementedError

    def _observe(self, i: int) -> dict[str, np.ndarray]:
        """Robot ``i``'s observation now."""
        raise NotImplementedError

    def _peer_follower_spec(self) -> str:
        """Follower spec of the peer robots."""
        return "pure_pursuit"

    # -- the world -----------------------------------------------------------------------
    def _start_peers(self, sc: Scenario) -> None:
        if len(sc.robots) > 1 and self._peer_follower is None:
            from navkit.registry import make_follower

            self._peer_follower = make_follower(self._peer_follower_spec())
        if self._peer_follower is not None:
            self._peer_follower.reset(sc.robot)
        self._peer_paths = [None] + [
            TrackedPath(PathPlan(np.array([r.start, r.goal], dtype=float))) for r in sc.robots[1:]
        ]

    def _peer_commands(self) -> list[tuple[float, float] | None]:
        sim = self.sim
        assert sim is not None
        cmds: list[tuple[float, float] | None] = [None] * len(sim.robots)
        for j in range(1, len(sim.robots)):
            tp = self._peer_paths[j]
            if not sim.active[j] or tp is None or self._peer_follower is None:
                continue
            st = sim.robots[j].state
            tp.update(st.x, st.y)
            fc = self._peer_follower.command(st, tp, True)
            cmds[j] = (fc.v, fc.delta)
        return cmds

    def _advance_all(
        self, commands: list[tuple[float, float] | None]
    ) -> tuple[StepReport, list[str | None]]:
        """One control step with robot ``j`` commanded ``commands[j]`` (``(v [m/s], delta
        [rad])``, None: not commanded): the simulator's report and each robot's outcome
        (``collision_<kind>``, ``success``, ``timeout`` for every robot still running at the
        time limit, or None)."""
        sim = self.sim
        assert sim is not None
        res = advance(sim, commands)  # the simulator's step rule of an episode
        out = [None if e is None else e.value for e in res.ended]
        if sim.steps >= self._limit:
            out = [
                Outcome.TIMEOUT.value if o is None and sim.active[j] else o
                for j, o in enumerate(out)
            ]
        return res.report, out

    def _advance(self, command: tuple[float, float]) -> tuple[StepReport, str | None]:
        """One control step with robot 0 commanded ``command`` and the peers following their
        lines: the simulator's report and robot 0's outcome."""
        cmds = self._peer_commands()
        cmds[0] = command
        report, out = self._advance_all(cmds)
        return report, out[0]

    def _sensor_frame(self, i: int = 0) -> tuple[np.ndarray, np.ndarray, RobotState]:
        """Robot ``i``'s costmap ``(n, n)`` uint8, relative goal ``(x, y, alpha)`` [m, m,
        rad] and state, now."""
        sim = self.sim
        assert sim is not None
        st = sim.robots[i].state
        cm = sim.costmap_renderer.render(sim.scan(i))
        return cm, relative_goal(st.x, st.y, st.theta, sim.goals[i]), st

    def _goal_distance(self, i: int = 0) -> float:
        """Distance [m] from robot ``i``'s rear-axle centre to its goal."""
        sim = self.sim
        assert sim is not None
        st = sim.robots[i].state
        g = sim.goals[i]
        return math.hypot(st.x - g[0], st.y - g[1])
