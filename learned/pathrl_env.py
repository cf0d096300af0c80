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

Scenarios: each reset draws a family (``families``/``weights``, changed by the curriculum via
:meth:`PathRLEnv.set_stage`) and a scenario seed ``seed_base + U[0, 10^7)`` from the env's
RNG; seeds below ``seed_base`` (default 10 000) are never used for training and are the
held-out evaluation seeds. ``reset(options={"family": f, "scenario_seed": s})`` pins both.
In multi-robot families (``agents8``) the policy drives robot 0; the other robots follow the
straight line to their goals with pure pursuit (non-reactive peers: full self-play, all
robots driven by the learner, is not implemented).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from navkit.learned import bezier

from navkit.config import ConfigError, NavkitError, from_mapping, require
from navkit.paths import TrackedPath
from navkit.planning import PATH_EXTENSIONS, PathPlan
from navkit.registry import make_follower
from navkit.robot import RobotConfig
from navkit.scenarios import FAMILIES, Scenario, make_scenario
from navkit.sensing import SensorConfig, relative_goal
from navkit.sim import Simulation

ENV_ID = "navkit/PathRL-v0"
N_FRAMES = 3
GOAL_DIM = 3


@dataclass(frozen=True)
class PathRLEnvConfig:
    """Options of :class:`PathRLEnv` (units in the docs)."""

    families: tuple[str, ...] = ("static16",)
    """Scenario families sampled at reset."""
    weights: tuple[float, ...] = ()
    """Sampling weights of ``families`` (empty: uniform)."""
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
    goal_scale: float = 5.0
    """Relative goal x, y are divided by this [m] in the observation."""
    max_control_steps: int = 40
    """Cap on control steps per option (a 0.4 m path takes about 7 at 0.6 m/s)."""
    seed_base: int = 10_000
    """Training scenario seeds are ``>= seed_base``; lower seeds are held out."""

    def __post_init__(self) -> None:
        for f in self.families:
            require(f in FAMILIES, "families", f"unknown family {f!r}; known: {sorted(FAMILIES)}")
        require(len(self.families) > 0, "families", "must name at least one family")
        require(
            not self.weights or len(self.weights) == len(self.families),
            "weights",
            "must have one weight per family",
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
        require(self.goal_scale > 0, "goal_scale", "must be positive")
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


class PathRLEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Gymnasium environment of PathRL (see the module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        config: PathRLEnvConfig | dict[str, Any] | None = None,
        sensor: SensorConfig | None = None,
    ) -> None:
        super().__init__()
        if config is None:
            config = PathRLEnvConfig()
        elif isinstance(config, dict):
            config = from_mapping(PathRLEnvConfig, config, "env")
        self.config: PathRLEnvConfig = config
        self.sensor = sensor or SensorConfig()
        self.observation_space = observation_space(self.sensor, config)  # type: ignore[assignment]
        self.action_space = action_space()
        self._families = config.families
        self._probs = self._normalise(config.families, config.weights)
        self.sim: Simulation | None = None
        self.scenario: Scenario | None = None
        self._frames: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=N_FRAMES)
        self._peer_paths: list[TrackedPath | None] = []
        self.follower = make_follower(config.follower)
        self._peer_follower = make_follower(config.follower)
        self.last_plan: PathPlan | None = None

    @staticmethod
    def _normalise(families: tuple[str, ...], weights: tuple[float, ...]) -> np.ndarray:
        w = np.asarray(weights if weights else [1.0] * len(families), dtype=float)
        if w.shape != (len(families),) or (w < 0).any() or w.sum() <= 0:
            raise ConfigError(f"weights: {list(weights)} do not fit families {list(families)}")
        return w / w.sum()

    def set_stage(
        self, families: tuple[str, ...] | list[str], weights: tuple[float, ...] | list[float] = ()
    ) -> None:
        """Curriculum hook: sample future episodes from ``families`` (next reset on)."""
        fams = tuple(families)
        for f in fams:
            if f not in FAMILIES:
                raise ConfigError(f"families: unknown family {f!r}; known: {sorted(FAMILIES)}")
        self._probs = self._normalise(fams, tuple(weights))
        self._families = fams

    # -- frames --------------------------------------------------------------------------
    def _frame(self) -> tuple[np.ndarray, np.ndarray]:
        sim = self.sim
        assert sim is not None
        st = sim.robots[0].state
        cm = sim.costmap_renderer.render(sim.scan(0))
        rel = relative_goal(st.x, st.y, st.theta, sim.goals[0])
        return cm, self.config.frame_vector(rel, st.delta, sim.scenario.robot)

    def _obs(self) -> dict[str, np.ndarray]:
        cms, gs = zip(*self._frames, strict=True)
        return {"costmap": np.stack(cms), "goal": np.concatenate(gs).astype(np.float32)}

    # -- gymnasium API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"family", "scenario_seed", "scenario"}
        if unknown:
            raise ConfigError(f"reset options: unknown key(s) {sorted(unknown)}")
        if "scenario" in options:
            sc: Scenario = options["scenario"]
        else:
            fam = options.get("family")
            if fam is None:
                fam = self._families[int(self.np_random.choice(len(self._families), p=self._probs))]
            s_seed = options.get("scenario_seed")
            if s_seed is None:
                s_seed = self.config.seed_base + int(self.np_random.integers(10_000_000))
            sc = make_scenario(str(fam), int(s_seed))
        self.scenario = sc
        self.sim = Simulation(sc, self.sensor, sc.seed)
        self.follower.reset(sc.robot)
        self._peer_follower.reset(sc.robot)
        self._peer_paths = [None] + [
            TrackedPath(PathPlan(np.array([r.start, r.goal], dtype=float))) for r in sc.robots[1:]
        ]
        f = self._frame()
        self._frames.clear()
        for _ in range(N_FRAMES):
            self._frames.append(f)
        self.last_plan = None
        return self._obs(), {"family": sc.family, "scenario_seed": sc.seed}

    def _peer_commands(self) -> list[tuple[float, float] | None]:
        sim = self.sim
        assert sim is not None
        cmds: list[tuple[float, float] | None] = [None] * len(sim.robots)
        for j in range(1, len(sim.robots)):
            tp = self._peer_paths[j]
            if not sim.active[j] or tp is None:
                continue
            st = sim.robots[j].state
            tp.update(st.x, st.y)
            fc = self._peer_follower.command(st, tp, True)
            cmds[j] = (fc.v, fc.delta)
        return cmds

    def step(
        self, action: np.ndarray
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        sim, sc, cfg = self.sim, self.scenario, self.config
        if sim is None or sc is None:
            raise ConfigError("PathRLEnv.step called before reset")
        a = np.clip(np.asarray(action, dtype=float).reshape(-1), -1.0, 1.0)
        ctrl = cfg.control_points(a, sim.robots[0].state.delta, sc.robot)
        r_curv = bezier.curvature_reward(ctrl, cfg.eps1)
        length = bezier.path_length(ctrl)
        r_str = cfg.eps2 * (3 * bezier.D_LONG - length) if cfg.use_straight else 0.0
        st = sim.robots[0].state
        plan = PathPlan(
            bezier.world_poses(ctrl, st.pose), speed=cfg.speed, extension=cfg.path_extension
        )
        self.last_plan = plan
        tp = TrackedPath(plan)
        self.follower.new_path(tp)
        g = sim.goals[0]
        d0 = math.hypot(st.x - g[0], st.y - g[1])
        steps = 0
        steer_change = 0.0
        steering: list[float] = []
        outcome: str | None = None
        interrupted = False
        sensor_frames = cfg.frames == "sensor"
        while steps < cfg.max_control_steps:
            st = sim.robots[0].state
            tp.update(st.x, st.y)
            fc = self.follower.command(st, tp, False)
            if fc.done:
                break
            cmds = self._peer_commands()
            cmds[0] = (fc.v, fc.delta)
            delta_before = st.delta
            rep = sim.step(cmds)
            steps += 1
            steer_change += abs(sim.robots[0].state.delta - delta_before)
            steering.append(float(sim.robots[0].state.delta))
            for j in range(1, len(sim.robots)):
                if sim.active[j] and (rep.collision[j] is not None or rep.reached[j]):
                    sim.active[j] = False
            if sensor_frames:
                self._frames.append(self._frame())
            if rep.collision[0] is not None:
                outcome = "collision_" + rep.collision[0]
                break
            if rep.reached[0]:
                outcome = "success"
                break
            if sim.time >= sc.time_limit - 1e-9:
                outcome = "timeout"
                break
            if rep.clearance[0] < cfg.safety_distance:
                interrupted = True
                break
        st = sim.robots[0].state
        d1 = math.hypot(st.x - g[0], st.y - g[1])
        r_goal = cfg.r_goal if outcome == "success" else 0.0
        r_safe = cfg.r_col if outcome is not None and outcome.startswith("collision") else 0.0
        r_prog = cfg.progress_reward * (d0 - d1)
        r_cont = -cfg.steer_change_penalty * steer_change
        reward = r_goal + r_safe + r_curv + r_str + r_prog + r_cont
        terminated = outcome is not None and outcome != "timeout"
        truncated = outcome == "timeout"
        if not sensor_frames:
            self._frames.append(self._frame())
        elif steps == 0:  # nothing was driven: the frames did not advance
            self._frames.append(self._frame())
        info: dict[str, Any] = {
            "control_steps": steps,
            "steering": steering,
            "interrupted": interrupted,
            "r_goal": r_goal,
            "r_safe": r_safe,
            "r_curvature": r_curv,
            "r_straight": r_str,
            "r_progress": r_prog,
            "r_steer_change": r_cont,
            "path_length": length,
            "outcome": outcome,
            "family": sc.family,
        }
        if terminated or truncated:
            info["is_success"] = outcome == "success"
        return self._obs(), float(reward), terminated, truncated, info


def register() -> None:
    """Register ``navkit/PathRL-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="navkit.learned.pathrl_env:PathRLEnv")
