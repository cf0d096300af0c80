"""PathRL's training environment ``navkit/PathRL-v0``: one step = one Bézier path (an option).

Semi-MDP (paper, Method and Algorithm "SAC for the generation of paths"): the action is the
three lateral offsets of the Bézier control points (:mod:`navkit.learned.bezier`); the
environment turns it into a world-frame path from the robot's pose and lets the follower
(pure pursuit) drive the whole path at a fixed speed (``speed``, default 0.6 m/s). The
option ends when the path is done; it is *interrupted* early (the paper's safety
interruption) as soon as the footprint comes within ``safety_distance`` of an obstacle,
agent or wall, and of course on collision, arrival or time-out. ``info["control_steps"]``
says how many 0.1 s control steps the option took and ``info["steering"]`` the front-wheel
angle [rad] applied at each of them.

Observation ``{"costmap": (3, 84, 84) uint8, "goal": (9,) float32}`` (``(12,)`` with
``observe_steering``, which appends ``delta / max_steer`` to every frame): three *path-based*
frames (paper, "State Space"): the costmap and relative goal recorded at the start of the
path before last, at the start of the last path and now, oldest first
(``s_{t-(tau1+tau2)}, s_{t-tau1}, s_t``); at reset all three are the initial frame. The
``frames="sensor"`` ablation uses the last three control steps instead. Goals are
``(x / goal_scale, y / goal_scale, alpha / pi)`` of the relative goal pose (robot frame).

Reward, exactly the paper's (``info`` carries every term)::

    r = r_goal + r_safe + r_curvature + r_straight (+ r_progress, + r_steer_change: off by default)
    r_goal = 500 on arrival; r_safe = -700 on collision
    r_curvature = -0.4 * sum_{i=0..100} k(i/100)      r_straight = 200 * (0.4 - L)

``use_straight=False`` drops ``r_straight`` (ablation). ``progress_reward`` (default 0) adds
the documented dense shaping term ``progress_reward * (d_before - d_after)``, where ``d`` is
the distance [m] to the goal, for runs where sparse arrival reward learns too slowly.
``steer_change_penalty`` (default 0) adds ``-w * sum_k |delta_k - delta_{k-1}|`` over the
option's control steps (applied front-wheel angle [rad]), a documented smoothness option
aimed at the delta-theta metric, whose jumps happen mostly where one path hands over to the
next.

Scenes, reset options (``{"family": f, "scene_seed": s}``), peers, frame history and the
step result come from :class:`navkit.learned.env_base.LearningEnv`: training scenes use the
seed plan's ``train`` seeds. In multi-robot families (``agents8``) the policy drives robot 0;
the other robots follow the straight line to their goals with the follower (non-reactive
peers). The multi-robot environment :mod:`navkit.learned.multi_env` drives every robot by
its own options (self-play) with this environment's decisions, observations and rewards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from navkit.learned import bezier
from navkit.learned.env_base import N_FRAMES, FrameStack, LearningEnv, SceneConfig

from navkit.config import NavkitError, require
from navkit.paths import TrackedPath
from navkit.planning import PATH_EXTENSIONS, Follower, PathPlan
from navkit.registry import make_follower
from navkit.robot import RobotConfig
from navkit.seeds import seed_range
from navkit.sensing import SensorConfig
from navkit.sim import StepReport

ENV_ID = "navkit/PathRL-v0"
GOAL_DIM = 3
REWARD_TERMS = ("r_goal", "r_safe", "r_curvature", "r_straight", "r_progress", "r_steer_change")
"""The reward terms in ``info``, in summation order."""


@dataclass(frozen=True)
class PathRLEnvConfig(SceneConfig):
    """Options of :class:`PathRLEnv` (units in the docs; scene fields: :class:`SceneConfig`)."""

    speed: float = 0.6
    """Fixed path-following speed [m/s]."""
    frames: Literal["path", "sensor"] = "path"
    """Frame stacking: path-based (the paper's) or the last three control steps."""
    h_max: float = bezier.H_MAX
    """Lateral range [m] of the control points (``box``) or of the first one
    (``second_difference``); see :mod:`navkit.learned.bezier`."""
    action_map: bezier.ActionMap = "box"
    """How the normalised action maps to the lateral offsets: ``box`` (``h = a h_max``, the
    shipped stage-1 and default checkpoints) or ``second_difference`` (sharper feasible
    turns)."""
    s_max: float = bezier.S_MAX
    """Second-difference range [m] of the ``second_difference`` map."""
    h1_rel: float = bezier.H1_REL
    """Range [m] of the first lateral offset of the ``steering_relative`` map."""
    k_jump: float = bezier.K_JUMP
    """Largest start-curvature change [1/m] of the ``steering_relative`` map."""
    observe_steering: bool = False
    """Append the front-wheel angle ``delta / max_steer`` to each frame's goal vector (4
    entries per frame instead of 3); the ``steering_relative`` map needs it."""
    path_extension: Literal["straight", "arc"] = "straight"
    """How the follower continues a path past its end (``PathPlan.extension``): pure
    pursuit's 0.45 m look-ahead at 0.6 m/s reaches past every 0.4 m path, so ``straight``
    makes each path end in a straightening of the wheels and the next path steer again;
    ``arc`` continues along the path's end curvature."""
    follower: str = "pure_pursuit"
    """Follower spec (``"id[:key=value,...]"``, see ``navkit list``) that drives each path,
    here and, through the planner's ``preferred_follower``, in evaluation."""
    safety_distance: float = 0.1
    """Interrupt the option when the footprint clearance falls below this [m]."""
    r_goal: float = 500.0
    r_col: float = -700.0
    eps1: float = 0.4
    """Curvature penalty weight."""
    eps2: float = 200.0
    """Straightness penalty weight."""
    use_straight: bool = True
    """Include r_straight (False: the paper's ablation without it)."""
    progress_reward: float = 0.0
    """Dense shaping [1/m] on the reduction of the distance to the goal (0: off)."""
    steer_change_penalty: float = 0.0
    """Weight [1/rad] of the applied front-wheel angle's change summed over the option's
    control steps (the delta-theta metric's numerator, path switches included); 0: off."""
    max_control_steps: int = 40
    """Cap on control steps per option (a 0.4 m path takes about 7 at 0.6 m/s)."""
    seed_base: int = 10_000
    """First training scene seed, recorded in model metadata: the start of the seed plan's
    ``train`` range (:mod:`navkit.seeds`); another value is refused."""

    def __post_init__(self) -> None:
        super().__post_init__()
        train = seed_range("train")
        require(
            self.seed_base == train.start,
            "seed_base",
            f"training scenes use the seed plan's train seeds from {train.start}, got "
            f"{self.seed_base}",
        )
        require(self.speed > 0, "speed", f"must be positive, got {self.speed}")
        require(self.h_max > 0, "h_max", "must be positive")
        require(
            self.action_map in bezier.ACTION_MAPS,
            "action_map",
            f"unknown {self.action_map!r}; known: {list(bezier.ACTION_MAPS)}",
        )
        require(self.s_max > 0, "s_max", "must be positive")
        require(self.h1_rel >= 0, "h1_rel", "must be >= 0")
        require(self.k_jump >= 0, "k_jump", "must be >= 0")
        require(
            self.action_map != "steering_relative" or self.observe_steering,
            "observe_steering",
            "must be true with action_map steering_relative (the action is relative to the "
            "steering, so the policy must see it)",
        )
        require(
            self.path_extension in PATH_EXTENSIONS,
            "path_extension",
            f"unknown {self.path_extension!r}; known: {list(PATH_EXTENSIONS)}",
        )
        require(self.safety_distance >= 0, "safety_distance", "must be >= 0")
        try:
            make_follower(self.follower)
        except NavkitError as e:
            require(False, "follower", str(e))
        require(self.max_control_steps >= 1, "max_control_steps", "must be >= 1")
        require(self.progress_reward >= 0, "progress_reward", "must be >= 0")
        require(self.steer_change_penalty >= 0, "steer_change_penalty", "must be >= 0")

    @property
    def goal_dim(self) -> int:
        """Entries per frame of the goal vector (3, or 4 with ``observe_steering``)."""
        return GOAL_DIM + int(self.observe_steering)

    def control_points(
        self, action: np.ndarray, delta: float = 0.0, robot: RobotConfig | None = None
    ) -> np.ndarray:
        """Bézier control points ``(4, 2)`` [m] (robot frame) of ``action`` under this map,
        for a robot whose front wheels are at ``delta`` [rad] (``steering_relative`` only)."""
        kappa_now = math.tan(delta) / (robot or RobotConfig()).wheelbase
        return bezier.control_points(
            action,
            self.h_max,
            action_map=self.action_map,
            s_max=self.s_max,
            kappa_now=kappa_now,
            h1_rel=self.h1_rel,
            k_jump=self.k_jump,
        )

    def frame_vector(self, rel_goal: np.ndarray, delta: float, robot: RobotConfig) -> np.ndarray:
        """One frame's goal vector: :func:`encode_goal` of the relative goal, plus
        ``delta / max_steer`` with ``observe_steering``."""
        g = encode_goal(rel_goal, self.goal_scale)
        if not self.observe_steering:
            return g
        return np.append(g, np.float32(delta / robot.max_steer)).astype(np.float32)


def observation_space(
    sensor: SensorConfig | None = None, config: PathRLEnvConfig | None = None
) -> gym.spaces.Dict:
    """The Dict observation space of PathRL (also what a checkpoint must match)."""
    n = (sensor or SensorConfig()).costmap_size
    gdim = (config or PathRLEnvConfig()).goal_dim
    return gym.spaces.Dict(
        {
            "costmap": gym.spaces.Box(0, 255, (N_FRAMES, n, n), np.uint8),
            "goal": gym.spaces.Box(-10.0, 10.0, (N_FRAMES * gdim,), np.float32),
        }
    )


def action_space() -> gym.spaces.Box:
    """The three normalised lateral offsets."""
    return gym.spaces.Box(-1.0, 1.0, (bezier.N_CTRL,), np.float32)


def encode_goal(rel: np.ndarray, goal_scale: float) -> np.ndarray:
    """Observation encoding ``(x / scale, y / scale, alpha / pi)`` of a relative goal."""
    out = np.array([rel[0] / goal_scale, rel[1] / goal_scale, rel[2] / math.pi], np.float32)
    return np.clip(out, -10.0, 10.0)


class _PathRobot:
    """One robot's own state in :class:`PathRLEnv`: its frames, follower and last path."""

    def __init__(self, env: PathRLEnv) -> None:
        self.frames = FrameStack(env.sensor.costmap_size, env.config.goal_dim)
        self.follower = make_follower(env.config.follower)
        self.last_plan: PathPlan | None = None


class _PathDecision:
    """One option of robot ``i``: its Bézier path, driven until it ends or is interrupted."""

    def __init__(self, env: PathRLEnv, i: int, action: np.ndarray) -> None:
        sim, sc, cfg = env.sim, env.scenario, env.config
        assert sim is not None and sc is not None
        self.env, self.i, self.robot = env, i, env._robots[i]
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        ctrl = cfg.control_points(a, sim.robots[i].state.delta, sc.robot)
        self.r_curv = bezier.curvature_reward(ctrl, cfg.eps1)
        self.length = bezier.path_length(ctrl)
        self.r_str = cfg.eps2 * (3 * bezier.D_LONG - self.length) if cfg.use_straight else 0.0
        st = sim.robots[i].state
        plan = PathPlan(
            bezier.world_poses(ctrl, st.pose), speed=cfg.speed, extension=cfg.path_extension
        )
        self.robot.last_plan = plan
        self.tp = TrackedPath(plan)
        self.robot.follower.new_path(self.tp)
        self.d0 = env._goal_distance(i)
        self.steps = 0
        self.steer_change = 0.0
        self.steering: list[float] = []
        self.interrupted = False
        self.sensor_frames = cfg.frames == "sensor"
        self._pending: tuple[float, float] | None = None
        self._delta_before = 0.0

    def command(self) -> tuple[float, float] | None:
        if self._pending is not None:
            return self._pending
        if self.steps >= self.env.config.max_control_steps:
            return None
        sim = self.env.sim
        assert sim is not None
        st = sim.robots[self.i].state
        self.tp.update(st.x, st.y)
        fc = self.robot.follower.command(st, self.tp, False)
        if fc.done:
            return None
        self._delta_before = st.delta
        self._pending = (fc.v, fc.delta)
        return self._pending

    def stepped(self, report: StepReport, outcome: str | None) -> bool:
        sim = self.env.sim
        assert sim is not None
        self._pending = None
        self.steps += 1
        delta = sim.robots[self.i].state.delta
        self.steer_change += abs(delta - self._delta_before)
        self.steering.append(float(delta))
        if self.sensor_frames:
            self.robot.frames.push(*self.env._frame(self.i))
        if outcome is not None:
            return True
        if report.clearance[self.i] < self.env.config.safety_distance:
            self.interrupted = True
            return True
        return False

    def finish(self, outcome: str | None) -> tuple[dict[str, float], str | None, dict[str, Any]]:
        env, cfg = self.env, self.env.config
        if not self.sensor_frames or self.steps == 0:  # sensor frames: nothing driven, no frame
            self.robot.frames.push(*env._frame(self.i))
        terms = {
            "r_goal": cfg.r_goal if outcome == "success" else 0.0,
            "r_safe": cfg.r_col if outcome is not None and outcome.startswith("collision") else 0.0,
            "r_curvature": self.r_curv,
            "r_straight": self.r_str,
            "r_progress": cfg.progress_reward * (self.d0 - env._goal_distance(self.i)),
            "r_steer_change": -cfg.steer_change_penalty * self.steer_change,
        }
        extra = {
            "control_steps": self.steps,
            "steering": self.steering,
            "interrupted": self.interrupted,
            "path_length": self.length,
        }
        return terms, outcome, extra


class PathRLEnv(LearningEnv):
    """Gymnasium environment of PathRL (see the module docstring)."""

    reward_terms: ClassVar[tuple[str, ...]] = REWARD_TERMS
    config_class: ClassVar[type[SceneConfig]] = PathRLEnvConfig
    config: PathRLEnvConfig

    def _setup(self) -> None:
        config = self.config
        self.observation_space = observation_space(self.sensor, config)
        self.action_space = action_space()
        self._robots: list[_PathRobot] = [_PathRobot(self)]

    @property
    def follower(self) -> Follower:
        """Robot 0's path follower."""
        return self._robots[0].follower

    @property
    def last_plan(self) -> PathPlan | None:
        """Robot 0's last path (None before its first decision of an episode)."""
        return self._robots[0].last_plan

    def _peer_follower_spec(self) -> str:
        return self.config.follower

    def _frame(self, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
        cm, rel, st = self._sensor_frame(i)
        assert self.scenario is not None
        return cm, self.config.frame_vector(rel, st.delta, self.scenario.robot)

    def _observe(self, i: int) -> dict[str, np.ndarray]:
        return self._robots[i].frames.observation()

    def _start_robot(self, i: int) -> None:
        assert self.scenario is not None
        while len(self._robots) <= i:
            self._robots.append(_PathRobot(self))
        rb = self._robots[i]
        rb.follower.reset(self.scenario.robot)
        rb.frames.reset(*self._frame(i))
        rb.last_plan = None

    def _begin(self, i: int, action: np.ndarray) -> _PathDecision:
        """Robot ``i``'s Bézier path (the option), driven until it ends or is interrupted."""
        return _PathDecision(self, i, action)
