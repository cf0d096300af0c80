"""``navkit/Velocity-v0``: the velocity-output environment of the PPO, SAC and PSD baselines.

The PathRL paper compares its path-output policy with policies that output a velocity
command every control step (its PPO row follows Chen et al. 2020, "Distributed
non-communicating multi-robot collision avoidance via map-based deep reinforcement
learning"; SAC: Haarnoja et al. 2018; PSD: Yao et al. 2021, see :mod:`navkit.learned.psd`).

Action (every control step, dt = 0.1 s): ``a in [-1, 1]^2`` mapped affinely to the linear
speed ``v = (a0 + 1) / 2 * max_speed`` in ``[0, max_speed]`` (0.6 m/s; 0.2 m/s for the
speed-robustness models) and the front-wheel angle ``delta = a1 * max_steer`` in
``[-0.785, 0.785]`` rad. The robot's acceleration and steering-rate limits
(:func:`navkit.robot.apply_limits`) then apply, as for every planner.

Observation: three *sensor-based* frames, the costmaps and relative goals of the last three
control steps (``s_{t-2}, s_{t-1}, s_t``), in the Dict layout of PathRL's extractor
(:class:`navkit.learned.networks.PathRLExtractor`)::

    costmap: (3, 84, 84) uint8    oldest frame first (PSD: 3 more pedestrian channels)
    goal:    (9,) float32         (x / goal_scale, y / goal_scale, alpha / pi) per frame,
                                  oldest first; + (v / max_speed, delta / max_steer) of the
                                  current actuator state when ``include_velocity`` (11,)

``include_velocity`` (default on) appends the robot's own speed and steering, which Chen et
al.'s observation contains; a velocity policy acting every 0.1 s under acceleration and
steering-rate limits needs its actuator state. It is a documented departure from "the same
input as PathRL"; set it off for the strict layout. The first frame of an episode is repeated
to fill the history. :class:`FrameHistory` builds this observation and is shared with the
planners (:mod:`navkit.learned.velocity_planners`), so training and deployment see the same
tensors.

Reward (per control step; weights in :class:`VelocityRewardConfig`), in the style of Chen et
al. 2020 (arrival, collision, progress, rotation penalty) with PathRL's terminal rewards::

    r = r_arrival (+500, on reaching the goal)  |  r_collision (-700, on a collision)
      + w_progress * (d_{t-1} - d_t)              w_progress = 80 per m (Chen: 2.5 per m
                                                  against +15 arrival; scaled by 500/15 and
                                                  rounded down)
      - w_steer * max(0, |delta_t| - steer_free)  w_steer = 2 per rad above steer_free = 0.4
                                                  rad (Chen: -0.1 |w| above 0.7 rad/s)
      - w_steer_change * |delta_t - delta_{t-1}|  w_steer_change = 5 per rad (smoothness; the
                                                  paper's delta-theta metric)
      - w_time                                    per control step; 0 by default, 3 in the
                                                  shipped configs (1 at 0.2 m/s): without
                                                  it PPO's deterministic policy learned to
                                                  stop in front of obstacles and time out
      - w_stall (and the episode ends)            when the goal came less than 0.25 m
                                                  closer in the last 5 s; 0 (off) by
                                                  default, 700 (= the collision) in the
                                                  shipped PPO config

with ``d`` the distance [m] from the rear-axle centre to the goal and ``delta`` the applied
front-wheel angle [rad]. ``info`` carries each term (``r_arrival``, ``r_collision``,
``r_progress``, ``r_steer``, ``r_steer_change``, ``r_time``, ``r_stall``), ``is_success``,
``outcome``, ``family`` and ``clearance``. ``reward_scale`` multiplies the returned reward
(the training configs use 0.01 so PPO's value targets stay O(1)); ``info`` terms are
unscaled.

Episodes end on arrival, collision or (when enabled) a stall (``terminated``) or at the time
limit (``truncated``; the scenario's, or ``time_limit`` [s] when positive). Scenes, the
curriculum stage (:meth:`VelocityEnv.set_stage`), reset options (``{"family": f,
"scene_seed": s}``) and the step result come from
:class:`navkit.learned.env_base.LearningEnv`: training scenes use the seed plan's ``train``
seeds; each worker keeps a pool of recent scenes and draws a new one with probability
``new_scene_prob``. Multi-robot families (``agents8``) and scenes are refused: the env drives
one robot; :mod:`navkit.learned.multi_env` drives every robot of such a scene.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from navkit.learned.env_base import N_FRAMES, FrameStack, LearningEnv, SceneConfig

from navkit.config import ConfigError, from_mapping, require, to_mapping
from navkit.planning import Observation
from navkit.robot import RobotConfig, RobotState
from navkit.scenarios import Scenario
from navkit.sensing import SensorConfig
from navkit.sim import StepReport

ENV_ID = "navkit/Velocity-v0"
MULTI_ROBOT_FAMILIES = ("agents8",)
REWARD_TERMS = (
    "r_arrival",
    "r_collision",
    "r_progress",
    "r_steer",
    "r_steer_change",
    "r_time",
    "r_stall",
)
"""The reward terms in ``info``, in summation order."""


@dataclass(frozen=True)
class VelocityRewardConfig:
    """Reward weights (see the module docstring)."""

    arrival: float = 500.0
    """Reward on reaching the goal (PathRL's r_goal)."""
    collision: float = -700.0
    """Reward on a collision (PathRL's r_safe)."""
    progress: float = 80.0
    """Weight [1/m] of the distance gained toward the goal in one step."""
    steer: float = 2.0
    """Weight [1/rad] of the applied steering angle beyond ``steer_free``."""
    steer_free: float = 0.4
    """Steering angle [rad] below which no steering penalty applies."""
    steer_change: float = 5.0
    """Weight [1/rad] of the change of the applied steering angle in one step."""
    time: float = 0.0
    """Penalty per control step."""
    stall: float = 0.0
    """Penalty for a stall (0: off). A stall ends the episode (``terminated``, outcome
    ``stall``): the distance to the goal fell by less than ``stall_distance`` over the last
    ``stall_window`` seconds. Training only; evaluation runs the scenario's time limit."""
    stall_window: float = 5.0
    """Window [s] of the stall test."""
    stall_distance: float = 0.25
    """Least progress [m] toward the goal within ``stall_window`` that is not a stall."""

    def __post_init__(self) -> None:
        for name in ("progress", "steer", "steer_free", "steer_change", "time", "stall"):
            require(getattr(self, name) >= 0, name, "must be >= 0")
        require(self.stall_window > 0, "stall_window", "must be positive")
        require(self.stall_distance > 0, "stall_distance", "must be positive")


@dataclass(frozen=True)
class VelocityEnvConfig(SceneConfig):
    """Options of :class:`VelocityEnv` (YAML ``env:`` section of a training config; scene
    fields: :class:`SceneConfig`)."""

    families: tuple[str, ...] = ("static4",)
    """Scenario families sampled per episode (the curriculum overrides them per stage)."""
    max_speed: float = 0.6
    """Top of the speed action range [m/s] (also the robot's speed limit)."""
    max_steer: float = 0.785
    """Half-range of the steering action [rad] (also the robot's steering limit)."""
    time_limit: float = 0.0
    """Episode time limit [s]; 0 uses the scenario's."""
    include_velocity: bool = True
    """Append the current (v / max_speed, delta / max_steer) to the goal vector."""
    pedestrian_map: bool = False
    """PSD: add pedestrian occupancy and velocity channels (:mod:`navkit.learned.psd`)."""
    pedestrian_speed_scale: float = 1.5
    """[m/s] Velocity that maps to the extreme (0 or 255) of a pedestrian velocity channel."""
    reward: VelocityRewardConfig = field(default_factory=VelocityRewardConfig)
    new_scene_prob: float = 0.3
    """Probability of generating a new scene at reset instead of reusing a pooled one."""

    def __post_init__(self) -> None:
        super().__post_init__()
        for f in self.families:
            require(
                f not in MULTI_ROBOT_FAMILIES,
                "families",
                f"{f!r} has several robots; Velocity-v0 drives one robot (several robots: "
                "navkit.learned.multi_env.MultiRobotEnv)",
            )
        require(0 < self.max_speed, "max_speed", "must be positive")
        require(0 < self.max_steer < math.pi / 2, "max_steer", "must be in (0, pi/2)")
        require(self.time_limit >= 0, "time_limit", "must be >= 0")
        require(self.pedestrian_speed_scale > 0, "pedestrian_speed_scale", "must be positive")

    @classmethod
    def from_mapping(cls, data: Any) -> VelocityEnvConfig:
        return from_mapping(cls, data, "env")

    def to_mapping(self) -> dict[str, Any]:
        return dict(to_mapping(self))

    @property
    def costmap_channels(self) -> int:
        from navkit.learned.psd import PEDESTRIAN_CHANNELS

        return N_FRAMES + (PEDESTRIAN_CHANNELS if self.pedestrian_map else 0)

    @property
    def goal_dim(self) -> int:
        return 3 * N_FRAMES + (2 if self.include_velocity else 0)

    def layout(self, sensor: SensorConfig | None = None) -> dict[str, Any]:
        """Observation/action layout, stored with checkpoints and compared on load."""
        n = (sensor or SensorConfig()).costmap_size
        return {
            "costmap": [self.costmap_channels, n, n],
            "goal": [self.goal_dim],
            "action": [2],
            "max_speed": self.max_speed,
            "max_steer": self.max_steer,
            "goal_scale": self.goal_scale,
            "include_velocity": self.include_velocity,
            "pedestrian_map": self.pedestrian_map,
        }


def observation_space(config: VelocityEnvConfig, sensor: SensorConfig) -> spaces.Dict:
    n = sensor.costmap_size
    return spaces.Dict(
        {
            "costmap": spaces.Box(0, 255, (config.costmap_channels, n, n), dtype=np.uint8),
            "goal": spaces.Box(-10.0, 10.0, (config.goal_dim,), dtype=np.float32),
        }
    )


def action_to_command(action: Any, max_speed: float, max_steer: float) -> tuple[float, float]:
    """``a in [-1, 1]^2`` -> ``(v [m/s], delta [rad])`` (clipped to the box first)."""
    a = np.clip(np.asarray(action, dtype=float).reshape(2), -1.0, 1.0)
    return float((a[0] + 1.0) * 0.5 * max_speed), float(a[1] * max_steer)


def robot_config_for(config: VelocityEnvConfig, base: RobotConfig) -> RobotConfig:
    """The scenario's robot with the action ranges as its limits."""
    return dataclasses.replace(
        base,
        max_speed=min(config.max_speed, base.max_speed),
        max_steer=min(config.max_steer, base.max_steer),
    )


class FrameHistory:
    """Builds the three-frame observation from :class:`navkit.planning.Observation` s.

    Used by the environment and the planners alike. ``robot`` gives the sensor offset for the
    pedestrian map and the actuator limits for normalising the velocity entries."""

    def __init__(self, config: VelocityEnvConfig, sensor: SensorConfig, robot: RobotConfig) -> None:
        self.config = config
        self.sensor = sensor
        self.robot = robot
        self._frames = FrameStack(sensor.costmap_size, 3)
        self._ped: Any = None
        if config.pedestrian_map:
            from navkit.learned.psd import PedestrianMapRenderer

            self._ped = PedestrianMapRenderer(sensor, config.pedestrian_speed_scale)
        self._goal_div = np.array([config.goal_scale, config.goal_scale, math.pi], dtype=np.float32)

    def reset(self, obs: Observation) -> dict[str, np.ndarray]:
        """Start a new episode from a planner :class:`Observation` (the first frame fills
        the whole history)."""
        return self.add_frame(*self._unpack(obs), new_episode=True)

    def push(self, obs: Observation) -> dict[str, np.ndarray]:
        """Append the newest frame (dropping the oldest) and return the observation."""
        return self.add_frame(*self._unpack(obs))

    @staticmethod
    def _unpack(obs: Observation) -> tuple[Any, ...]:
        if obs.costmap is None:
            raise ConfigError("FrameHistory needs observations with a costmap")
        a = obs.agents
        return (obs.costmap, obs.relative_goal, obs.state, a.positions, a.velocities, a.radii)

    def add_frame(
        self,
        costmap: np.ndarray,
        rel_goal: Any,
        state: RobotState,
        positions: Any = None,
        velocities: Any = None,
        radii: Any = None,
        *,
        new_episode: bool = False,
    ) -> dict[str, np.ndarray]:
        """:meth:`push` (or with ``new_episode`` :meth:`reset`) from the raw frame: costmap
        ``(n, n)`` uint8, relative goal ``(x, y, alpha)`` [m, m, rad], robot state and the
        agents (world frame)."""
        goal = np.asarray(rel_goal, dtype=np.float32) / self._goal_div
        if new_episode:
            self._frames.reset(costmap, goal)
        else:
            self._frames.push(costmap, goal)
        return self._build(state, positions, velocities, radii)

    def _build(
        self, st: RobotState, positions: Any, velocities: Any, radii: Any
    ) -> dict[str, np.ndarray]:
        frames = self._frames.observation()
        cm = frames["costmap"]
        if self._ped is not None:
            off = self.robot.center_offset
            if positions is None:
                positions, velocities, radii = np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
            ped = self._ped.render(
                st.x + off * math.cos(st.theta),
                st.y + off * math.sin(st.theta),
                st.theta,
                positions,
                velocities,
                radii,
            )
            cm = np.concatenate((cm, ped), axis=0)
        goal = frames["goal"]
        if self.config.include_velocity:
            goal = np.concatenate(
                (
                    goal,
                    np.array(
                        [st.v / self.config.max_speed, st.delta / self.config.max_steer],
                        dtype=np.float32,
                    ),
                )
            )
        goal = np.clip(goal, -10.0, 10.0).astype(np.float32)
        return {"costmap": cm, "goal": goal}


class _VelocityRobot:
    """One robot's own state in :class:`VelocityEnv`: frame history, last observation and
    the distances [m] to its goal of the stall window."""

    def __init__(self, history: FrameHistory, dist: float, window: int) -> None:
        self.history = history
        self.obs: dict[str, np.ndarray] = {}
        self.dist = dist
        self.dist_window: deque[float] = deque([dist], maxlen=window + 1)


class _VelocityDecision:
    """One control step of robot ``i`` commanded by a velocity action."""

    def __init__(self, env: VelocityEnv, i: int, action: np.ndarray) -> None:
        sim, cfg = env.sim, env.config
        assert sim is not None
        self.env, self.i = env, i
        self.cmd: tuple[float, float] | None = action_to_command(
            action, cfg.max_speed, cfg.max_steer
        )
        self.prev_delta = sim.robots[i].state.delta
        self.clearance = math.inf

    def command(self) -> tuple[float, float] | None:
        return self.cmd

    def stepped(self, report: StepReport, outcome: str | None) -> bool:
        self.cmd = None
        self.clearance = float(report.clearance[self.i])
        return True

    def finish(self, outcome: str | None) -> tuple[dict[str, float], str | None, dict[str, Any]]:
        env, i = self.env, self.i
        sim, rb, rw = env.sim, env._robots[i], env.config.reward
        assert sim is not None
        st = sim.robots[i].state
        dist = env._goal_distance(i)
        terms = {
            "r_arrival": rw.arrival if outcome == "success" else 0.0,
            "r_collision": 0.0,
            "r_progress": rw.progress * (rb.dist - dist),
            "r_steer": -rw.steer * max(0.0, abs(st.delta) - rw.steer_free),
            "r_steer_change": -rw.steer_change * abs(st.delta - self.prev_delta),
            "r_time": -rw.time,
            "r_stall": 0.0,
        }
        if outcome is not None and outcome.startswith("collision"):
            terms["r_collision"] = rw.collision
        rb.dist = dist
        window = rb.dist_window
        window.append(dist)
        stalled = (
            rw.stall > 0 and len(window) == window.maxlen and window[0] - dist < rw.stall_distance
        )
        if stalled and outcome in (None, "timeout"):
            terms["r_stall"] = -rw.stall
            outcome = "stall"
        rb.obs = rb.history.add_frame(*env._frame(i))
        extra = {"v": st.v, "delta": st.delta, "clearance": self.clearance, "steps": sim.steps}
        return terms, outcome, extra


class VelocityEnv(LearningEnv):
    """One robot driven by velocity commands in navkit scenarios (see module docstring)."""

    reward_terms: ClassVar[tuple[str, ...]] = REWARD_TERMS
    config_class: ClassVar[type[SceneConfig]] = VelocityEnvConfig
    config: VelocityEnvConfig

    def _setup(self) -> None:
        config = self.config
        self.observation_space = observation_space(config, self.sensor)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._robots: list[_VelocityRobot] = []

    def _prepare(self, sc: Scenario) -> Scenario:
        if len(sc.robots) != 1 and not self._all_robots:
            raise ConfigError(
                f"scenario {sc.name}: has {len(sc.robots)} robots; Velocity-v0 drives one robot "
                "(several robots: navkit.learned.multi_env.MultiRobotEnv)"
            )
        changes: dict[str, Any] = {"robot": robot_config_for(self.config, sc.robot)}
        if self.config.time_limit > 0:
            changes["time_limit"] = self.config.time_limit
        return dataclasses.replace(sc, **changes)

    def _frame(self, i: int = 0) -> tuple[Any, ...]:
        """Robot ``i``'s current frame straight from the simulator (what ``sim.observe(i,
        costmap=True)`` gives the planners, without building the full :class:`Observation`)."""
        frame = self._sensor_frame(i)
        if not self.config.pedestrian_map:
            return frame
        sim = self.sim
        assert sim is not None
        x, y, _ = sim.sensor_pose(i)
        pos, vel, rad, _k = sim.world.agent_discs()
        if len(pos):
            seen = np.hypot(pos[:, 0] - x, pos[:, 1] - y) - rad < self.sensor.sensor_range
            pos, vel, rad = pos[seen], vel[seen], rad[seen]
        return (*frame, pos, vel, rad)

    def _start_robot(self, i: int) -> None:
        sc = self.scenario
        assert sc is not None
        window = max(1, round(self.config.reward.stall_window / sc.robot.dt))
        rb = _VelocityRobot(
            FrameHistory(self.config, self.sensor, sc.robot), self._goal_distance(i), window
        )
        rb.obs = rb.history.add_frame(*self._frame(i), new_episode=True)
        self._robots[i:] = [rb]

    def _observe(self, i: int) -> dict[str, np.ndarray]:
        return self._robots[i].obs

    def _begin(self, i: int, action: np.ndarray) -> _VelocityDecision:
        """One control step of the commanded ``(v, delta)``."""
        return _VelocityDecision(self, i, action)
