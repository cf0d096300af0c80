"""The ``pathrl`` planner: a trained PathRL policy that outputs Bézier paths.

Kind ``"path"``: every call returns the Bézier path of the policy's action
(:mod:`navkit.learned.bezier`) from the robot's current pose as a world-frame
:class:`~navkit.planning.PathPlan` with the fixed driving speed the policy was trained with;
the follower (pure pursuit by default) drives it. The host asks for a new path when the
follower has finished the current one, and also when :meth:`PathRLPlanner.wants_replan`
reports that the footprint came within the safety distance of an obstacle (the paper's
safety interruption, as in training). The observation is built exactly as in
:class:`~navkit.learned.pathrl_env.PathRLEnv`: three path-based frames (costmap and relative
goal at the start of the path before last, of the last path, and now) or, for checkpoints
trained with ``frames: sensor``, the last three control steps. Actions are deterministic
(the mean of SAC's squashed Gaussian).

Batched planning (:meth:`navkit.planning.Planner.plan_batch`): copies of one loaded planner
share a :meth:`~PathRLPlanner.batch_key`; the host runs one actor forward for all the robots
that plan at the same step (:meth:`PathRLPlanner.act_batch`, bit-identical per robot to
:meth:`PathRLPlanner.act`), and each robot's frames, shield and path stay its own.

Checkpoints: a model folder of :mod:`navkit.learned.model_store` (``model.zip`` and
``metadata.json`` with the environment config the policy was trained with), named by the
``checkpoint`` option: empty for the shipped ``pathrl/default``, a shipped name
(``sensor-frames`` or ``pathrl/sensor-frames``) or a path. A checkpoint of another algorithm,
or whose observation or action layout differs from what this planner builds, raises
:class:`~navkit.learned.model_store.CheckpointMismatchError` naming both.
"""

from __future__ import annotations

import functools
import math
import uuid
from collections.abc import Hashable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from navkit.learned import bezier, model_store
from navkit.learned.env_base import FrameStack
from navkit.learned.model_store import (
    METADATA_FILE,
    CheckpointError,
    CheckpointMismatchError,
    ModelMetadata,
    check_layout,
    checkpoint_hash,
    load_checkpoint,
    load_model,
    space_layout,
)
from navkit.learned.model_store import write_metadata as write_model_metadata
from navkit.learned.pathrl_env import (
    PathRLEnvConfig,
    action_space,
    observation_space,
)

from navkit.config import ConfigError, from_mapping, require
from navkit.geometry import FloatArray
from navkit.planning import Observation, PathPlan, Planner, PlannerContext, PlanResult, PlanStatus
from navkit.robot import footprint_box, footprint_boxes
from navkit.sensing import SensorConfig
from navkit.world import World

PATH_SAMPLES = 16
"""Poses per Bézier path in the shield's footprint check (every 2.7 cm of a 0.4 m path)."""
ALGORITHM = "pathrl"


def resolve_checkpoint(spec: str) -> Path:
    """The weights file a PathRL ``checkpoint`` option names
    (:func:`navkit.learned.model_store.resolve_checkpoint` for this planner)."""
    return model_store.resolve_checkpoint(spec, ALGORITHM)


DEFAULT_CHECKPOINT = resolve_checkpoint("")
"""The weights of the shipped ``pathrl/default``."""
__all__ = ["CheckpointError", "CheckpointMismatchError", "PathRLPlanner", "resolve_checkpoint"]


@dataclass(frozen=True)
class PathRLPlannerConfig:
    checkpoint: str = ""
    """A shipped model (``sensor-frames`` or ``pathrl/sensor-frames``; '' = ``pathrl/default``)
    or the path of a model folder or of a ``.zip`` in one (:mod:`navkit.learned.model_store`)."""
    speed: float = 0.0
    """Path speed [m/s]; 0 = the speed the checkpoint was trained with."""
    speed_from_robot: bool = False
    """Drive each path at the scenario robot's ``max_speed`` [m/s] (overrides ``speed``): the
    paper's speed-robustness test, a policy trained at 0.2 m/s driven under a 0.4-0.8 m/s limit
    (``static16@max_speed=0.8``)."""
    safety_distance: float = -1.0
    """Replan when the footprint clearance drops below this [m]; < 0 = as in training."""
    shield: bool = False
    """Outside the paper: check each path against the observed obstacles before driving it
    and replace one that comes within ``shield_margin`` by the critic's best clear candidate
    (:mod:`navkit.learned.shield`). Tables must name it."""
    shield_margin: float = 0.1
    """Footprint clearance [m] a shielded path must keep (the training safety distance)."""
    shield_horizon: float = 0.6
    """Length [m] of the end-curvature arc checked beyond the path's end."""
    shield_agents: bool = False
    """Check paths against the moving agents too (held where they are seen); False (the
    default, chosen on validation seeds: 8-robot success 0.560 against 0.441): only static
    obstacles and walls, leaving the agents to the policy."""
    shield_depth: int = 1
    """1: check each path (and its continuation); 2: also require a clear path (among the 27
    grid actions) from its end pose with the steering it ends with (a two-step look-ahead)."""
    shield_samples: int = 64
    """Candidates drawn from the policy's Gaussian when the shield steps in (plus 27 grid
    actions)."""

    def __post_init__(self) -> None:
        require(self.shield_margin >= 0, "shield_margin", "must be >= 0 [m]")
        require(self.shield_horizon >= 0, "shield_horizon", "must be >= 0 [m]")
        require(self.shield_samples >= 0, "shield_samples", "must be >= 0")
        require(self.shield_depth in (1, 2), "shield_depth", "must be 1 or 2")


def metadata_path(checkpoint: Path) -> Path:
    """The ``metadata.json`` of a weights file (in its folder)."""
    return Path(checkpoint).parent / METADATA_FILE


def write_metadata(
    checkpoint: str | Path, env: PathRLEnvConfig, extra: dict[str, Any] | None = None
) -> Path:
    """Write the ``metadata.json`` of the PathRL weights ``checkpoint`` (already saved) from
    the env config it was trained with; ``extra`` are further :class:`ModelMetadata` fields
    (``command``, ``seed``, ``env_steps``, ``wall_time_s``, ``training``, ...)."""
    from navkit.config import to_mapping

    cp = Path(checkpoint)
    extra = dict(extra or {})
    meta = ModelMetadata(
        algorithm=ALGORITHM,
        model_class=str(extra.pop("model_class", "") or _model_class(cp)),
        env=to_mapping(env),
        layout=space_layout(observation_space(None, env), action_space()),
        command=str(extra.pop("command", "")),
        **extra,
    )
    return write_model_metadata(cp.parent, meta)


def _model_class(weights: Path) -> str:
    """``SharedEncoderSAC`` for weights saved with one shared features extractor, else
    ``SAC`` (from SB3's ``data``; ``SharedEncoderSAC`` when there are no weights yet)."""
    if not weights.is_file():
        return "SharedEncoderSAC"
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(weights, device="cpu", load_data=True)
    shared = bool((data or {}).get("policy_kwargs", {}).get("share_features_extractor", False))
    return "SharedEncoderSAC" if shared else "SAC"


def _obstacles_from_corner(obs: Observation) -> tuple[FloatArray, FloatArray, float, float]:
    """Observed circles and rects shifted so the arena's lower-left corner is the origin, and
    the arena's width and height [m]: the frame of the clearance kernels, whose walls are
    ``[0, w] x [0, h]``."""
    x0, y0, x1, y1 = obs.bounds
    circ = obs.circles.copy()
    rects = obs.rects.copy()
    if len(circ):
        circ[:, :2] -= (x0, y0)
    if len(rects):
        rects[:, :2] -= (x0, y0)
    return circ, rects, x1 - x0, y1 - y0


class PathRLPlanner(Planner):
    """Trained PathRL policy as a path planner (see the module docstring)."""

    kind = "path"
    needs_costmap = True
    Config = PathRLPlannerConfig
    config: PathRLPlannerConfig

    def __init__(self, config: Any = None, **options: Any) -> None:
        super().__init__(config, **options)
        self._load()
        self.planned_paths: list[tuple[float, FloatArray]] = []
        """(time [s], poses (N, 3)) of every path this planner produced in the episode."""
        self.actions: list[FloatArray] = []
        self._policy_token = uuid.uuid4().hex
        """Names this loaded policy; copies of the planner keep it (see :meth:`batch_key`)."""

    @classmethod
    def seed_options(cls, options: Mapping[str, str]) -> list[dict[str, str]]:
        return model_store.seed_options(ALGORITHM, options)

    # -- checkpoint ----------------------------------------------------------------------
    def _load(self) -> None:
        import torch

        torch.set_num_threads(1)
        ck = load_checkpoint(self.config.checkpoint, ALGORITHM)
        meta = ck.metadata
        self.env_config = from_mapping(PathRLEnvConfig, meta.env, f"{ck.metadata_file} env")
        # The follower its paths are driven by: the training one, unless the metadata names a
        # deployment follower chosen after training (with the reason recorded beside it).
        self.preferred_follower = meta.follower or self.env_config.follower
        check_layout(ck, observation_space(SensorConfig(), self.env_config), action_space())
        model = load_model(ck)
        self.model = model
        self.actor = model.policy.actor
        self.actor.set_training_mode(False)
        self.checkpoint = ck.weights
        cfg = self.config
        self.speed = cfg.speed if cfg.speed > 0 else self.env_config.speed
        self.safety = (
            cfg.safety_distance if cfg.safety_distance >= 0 else self.env_config.safety_distance
        )

    @functools.cached_property
    def checkpoint_hash(self) -> str:
        """Hash of the weights and their metadata (provenance of evaluation records)."""
        return checkpoint_hash(self.checkpoint)

    # -- observation ---------------------------------------------------------------------
    def _frame(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        if obs.costmap is None:
            raise ConfigError("pathrl: the observation has no costmap (needs_costmap is set)")
        vec = self.env_config.frame_vector(obs.relative_goal, obs.state.delta, self._robot)
        return np.asarray(obs.costmap, dtype=np.uint8), vec

    def act(self, policy_obs: dict[str, np.ndarray]) -> FloatArray:
        """Deterministic action in [-1, 1]^3 for a policy observation (batch of one)."""
        import torch

        with torch.no_grad():
            t = {k: torch.as_tensor(v[None]) for k, v in policy_obs.items()}
            a = self.actor(t, deterministic=True)
        return np.asarray(a[0].numpy(), dtype=float)

    def act_batch(self, policy_obs: list[dict[str, np.ndarray]]) -> FloatArray:
        """:meth:`act` of every policy observation in one forward, ``(N, 3)``; row ``k`` is
        bit-identical to ``act(policy_obs[k])``
        (:func:`navkit.learned.networks.batch_invariant_forward`)."""
        import torch
        from navkit.learned.networks import batch_invariant_forward

        n = len(policy_obs)
        with torch.no_grad(), batch_invariant_forward(n):
            t = {k: torch.as_tensor(np.stack([o[k] for o in policy_obs])) for k in policy_obs[0]}
            a = self.actor(t, deterministic=True)
        return np.asarray(a.numpy(), dtype=float).reshape(n, -1)

    # -- planner API ---------------------------------------------------------------------
    def _reset(self, ctx: PlannerContext) -> None:
        self._frames: FrameStack | None = None
        """The policy's frame history (as in training), made at the first plan."""
        self._walls = ctx.scenario.walls
        self._robot = ctx.robot
        if self.config.speed_from_robot:
            self.speed = ctx.robot.max_speed
        self.planned_paths = []
        self.actions = []
        self.shield_events: list[tuple[float, str]] = []
        """(time [s], ``replaced`` | ``no_escape`` | ``none_clear``) of every path the shield
        changed (``no_escape``: depth 2 found clear paths but none with a clear next one)."""
        self._rng = np.random.default_rng(ctx.seed)

    def batch_key(self) -> Hashable | None:
        """Copies of one loaded policy (the planners never change its weights) plan together."""
        return ("pathrl", self._policy_token)

    def _plan(self, obs: Observation) -> PlanResult:
        policy_obs = self._policy_obs(obs)
        return self._path_result(obs, policy_obs, self.act(policy_obs))

    def _plan_batch(
        self, planners: list[Planner], observations: list[Observation]
    ) -> list[PlanResult]:
        """Every planner's frames, one actor forward (this planner's actor), then every
        planner's shield and path."""
        peers = [p for p in planners if isinstance(p, PathRLPlanner)]
        if len(peers) != len(planners):
            raise TypeError("pathrl: plan_batch got a planner of another class")
        if len(peers) == 1:
            return [peers[0]._plan(observations[0])]
        pobs = [p._policy_obs(o) for p, o in zip(peers, observations, strict=True)]
        acts = self.act_batch(pobs)
        return [
            p._path_result(o, po, a.copy())
            for p, o, po, a in zip(peers, observations, pobs, acts, strict=True)
        ]

    def _policy_obs(self, obs: Observation) -> dict[str, np.ndarray]:
        """Push ``obs``'s frame into the history as training does; the policy observation."""
        if self._frames is None:
            cm, vec = self._frame(obs)
            self._frames = FrameStack(cm.shape[0], vec.size)
            self._frames.reset(cm, vec)
        elif self.env_config.frames == "path" or obs.time == 0.0:
            self._frames.push(*self._frame(obs))
        elif self._last_sensor_time != obs.time:
            self._frames.push(*self._frame(obs))
        self._last_sensor_time = obs.time
        return self._frames.observation()

    def _path_result(
        self, obs: Observation, policy_obs: dict[str, np.ndarray], a: FloatArray
    ) -> PlanResult:
        """The (shielded) path of action ``a`` from the robot's pose."""
        if self.config.shield:
            a = self._shielded(obs, policy_obs, a)
        ctrl = self.env_config.control_points(a, obs.state.delta, self._robot)
        st = obs.state
        poses = bezier.world_poses(ctrl, np.array([st.x, st.y, st.theta]))
        self.planned_paths.append((obs.time, poses))
        self.actions.append(a)
        plan = PathPlan(poses, speed=self.speed, extension=self.env_config.path_extension)
        return PlanResult(PlanStatus.OK, plan, {"action": a.tolist()})

    _last_sensor_time: float = -math.inf

    # -- shield (outside the paper; navkit.learned.shield) --------------------------------
    def _checked_poses(
        self,
        actions: FloatArray,
        obs: Observation,
        start: tuple[FloatArray, float] | None = None,
    ) -> FloatArray:
        """The paths of ``actions`` (K, 3) and their end-curvature continuations
        (``shield_horizon``) as world poses (K, N, 3), from the robot's observed pose and
        steering or from ``start`` = (pose (3,), front-wheel angle [rad])."""
        poses, _ = self._checked_paths(actions, obs, start)
        return poses

    def _checked_paths(
        self,
        actions: FloatArray,
        obs: Observation,
        start: tuple[FloatArray, float] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`_checked_poses` and the control points (K, 4, 2) of each path."""
        from navkit.learned import shield

        st = obs.state
        pose, delta = start if start is not None else (np.array([st.x, st.y, st.theta]), st.delta)
        acts = np.atleast_2d(actions)
        ctrls = np.stack([self.env_config.control_points(a, delta, self._robot) for a in acts])
        poses = bezier.world_poses_batch(ctrls, pose, samples=PATH_SAMPLES)
        h = self.config.shield_horizon
        if h <= 0:
            return poses, ctrls
        kappa = np.zeros(len(acts))
        if self.env_config.path_extension == "arc":
            kappa = bezier.end_curvature(ctrls)
        ext = shield.arc_extensions(poses[:, -1], kappa, h, max(2, math.ceil(h / 0.05)))
        return np.concatenate([poses, ext], axis=1), ctrls

    def _has_escape(self, poses: FloatArray, ctrl: FloatArray, obs: Observation) -> bool:
        """Depth 2: a grid action's path from this path's end (its pose, and the front-wheel
        angle of its end curvature) keeps ``shield_margin``."""
        from navkit.learned import shield

        r = self._robot
        kappa = float(bezier.end_curvature(ctrl[None])[0])
        delta = float(np.clip(math.atan(kappa * r.wheelbase), -r.max_steer, r.max_steer))
        end = poses[PATH_SAMPLES - 1]
        clear = self.path_clearances(
            self._checked_poses(shield.grid_actions(), obs, (end, delta)), obs
        )
        return bool(clear.max() >= self.config.shield_margin)

    def path_clearances(self, poses: FloatArray, obs: Observation) -> FloatArray:
        """Smallest footprint clearance [m] along each path of ``poses`` (K, N, 3) to the
        observed obstacles, walls and (``shield_agents``) agents held where they are seen."""
        x0, y0 = obs.bounds[0], obs.bounds[1]
        boxes = footprint_boxes(self._robot, poses.reshape(-1, 3))
        boxes[:, :2] -= (x0, y0)
        world = self._observed_world(obs)
        c = world.static_clearances(boxes)
        ag = obs.agents
        if self.config.shield_agents and len(ag.radii):
            pos = ag.positions - np.array([x0, y0])
            c = np.minimum(
                c, [float(np.min(world.disc_clearance(b, pos, ag.radii))) for b in boxes]
            )
        return np.asarray(c).reshape(poses.shape[:2]).min(axis=1)

    def path_clearance(self, poses: FloatArray, obs: Observation) -> float:
        """:meth:`path_clearances` of one path (N, 3) [m]."""
        return float(self.path_clearances(poses[None], obs)[0])

    def _shielded(
        self, obs: Observation, policy_obs: dict[str, np.ndarray], a: FloatArray
    ) -> FloatArray:
        """``a`` if its checked path keeps ``shield_margin``; else the best clear candidate
        by the critic (see :mod:`navkit.learned.shield`)."""
        import torch
        from navkit.learned import shield
        from navkit.learned.sac import SharedEncoderSAC

        margin = self.config.shield_margin
        deep = self.config.shield_depth == 2
        poses0, ctrl0 = self._checked_paths(a, obs)
        if self.path_clearances(poses0, obs)[0] >= margin and (
            not deep or self._has_escape(poses0[0], ctrl0[0], obs)
        ):
            return a
        with torch.no_grad():
            t = {k: torch.as_tensor(v[None]) for k, v in policy_obs.items()}
            mean, log_std, _ = self.actor.get_action_dist_params(t)
            cands = np.concatenate(
                [
                    a[None].astype(np.float32),
                    shield.sample_actions(
                        mean[0].numpy().astype(float),
                        log_std[0].numpy().astype(float),
                        self.config.shield_samples,
                        self._rng,
                    ),
                    shield.grid_actions(),
                ]
            )
            critic: Any = self.model.critic
            feats = critic.extract_features(t, critic.features_extractor)
            q = SharedEncoderSAC._q(critic, feats.expand(len(cands), -1), torch.as_tensor(cands))
            q_min = q.min(dim=1).values.numpy()
        poses, ctrls = self._checked_paths(cands, obs)
        clear = self.path_clearances(poses, obs)
        if deep:
            # the clear candidates in the critic's order; the first with an escape wins
            for j in np.flatnonzero(clear >= margin)[np.argsort(-q_min[clear >= margin])]:
                if self._has_escape(poses[j], ctrls[j], obs):
                    self.shield_events.append((obs.time, "replaced"))
                    return np.asarray(cands[j], dtype=float)
        i = shield.choose(q_min, clear, margin)
        kind = "none_clear" if clear[i] < margin else "no_escape" if deep else "replaced"
        self.shield_events.append((obs.time, kind))
        return np.asarray(cands[i], dtype=float)

    def wants_replan(self, obs: Observation) -> bool:
        """Safety interruption: True when the footprint is within ``safety_distance`` of an
        obstacle, wall or agent. Sensor-frame checkpoints also record this step's frame."""
        sensor = self.env_config.frames == "sensor"
        if sensor and obs.costmap is not None and self._frames is not None:
            self._frames.push(*self._frame(obs))
            self._last_sensor_time = obs.time
        return self.clearance(obs) < self.safety

    def clearance(self, obs: Observation) -> float:
        """Footprint clearance [m] to the observed obstacles, walls and agents."""
        st = obs.state
        box = footprint_box(self._robot, st.x, st.y, st.theta)
        shifted = box.copy()
        shifted[:2] -= obs.bounds[:2]
        world = self._observed_world(obs)
        c = world.static_clearance(shifted)
        ag = obs.agents
        if len(ag.radii):
            c = min(c, float(np.min(world.disc_clearance(box, ag.positions, ag.radii))))
        return c

    def _observed_world(self, obs: Observation) -> World:
        """The observed obstacles and (where the scene has them) walls as a
        :class:`~navkit.world.World` whose arena's lower-left corner is the origin: the frame
        of its clearance queries, whose walls are ``[0, w] x [0, h]``."""
        circ, rects, w, h = _obstacles_from_corner(obs)
        return World(w, h, circ, rects, self._walls)
