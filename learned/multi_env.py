"""Multi-robot learning environment: a PettingZoo ``ParallelEnv`` driving every robot of a scene.

:class:`MultiRobotEnv` runs a scene with several robots (the ``agents8`` family, or any
scenario given to ``reset``) where each robot is one agent, ``"robot_0"``, ``"robot_1"``, ...
It is built on the single-robot environments, not beside them: an inner
:class:`~navkit.learned.pathrl_env.PathRLEnv` (``action="path"``) or
:class:`~navkit.learned.velocity_env.VelocityEnv` (``action="velocity"``) set to drive every
robot (:meth:`~navkit.learned.env_base.LearningEnv.drive_all_robots`) gives each robot the
same observations, decisions, reward terms and ``info`` as robot 0 of the single-robot
environment; this module only steps their decisions together.

Decision timing. A velocity action is one control step, so every live robot decides at every
step. A path action (PathRL's option) lasts until the robot's own path ends or is interrupted,
which differs between robots. One :meth:`MultiRobotEnv.step` drives the world control step by
control step until at least one robot's decision ends (or the robots' episodes end). Every
live agent appears in every returned dict (observation, reward, terminated, truncated, info)
at every step, and the actions of the agents that are not deciding are ignored (a no-op):
``infos[agent]["deciding"]`` says whether the agent's next action is used. This keeps the
agent set fixed between episode ends, as the parallel API and the libraries that batch
PettingZoo agents expect (agents only leave when they terminate or truncate, and the API
test's actions go to every live agent); the alternative, dropping the non-deciding agents
from the observation dict, makes the API's own test warn that live agents got no
observation. A non-deciding agent's reward is 0 at that step; its decision's reward arrives
at the step the decision ends, so the sum of an agent's rewards is its episode return as in
the single-robot environment, and a learner stores one transition per ended decision
(previous decision observation, its action, the reward, the observation now).

PSD's pedestrian map (``VelocityEnvConfig.pedestrian_map``) draws the other robots of the
scene beside the pedestrians (discs of their bounding radius with their velocities), as the
observation of a deployed planner (:meth:`navkit.sim.Simulation.observe`) has them.

Episode end. A robot ends on its own outcome (collision, arrival, a velocity stall, or the
scene's time limit for every robot still running); ``terminated`` / ``truncated`` follow the
single-robot rule, the agent leaves ``agents`` after that step and its robot leaves the world
(as the simulator removes a robot that has arrived or collided). When no agent is left the
episode is over and ``reset`` starts the next one.

Scenes: ``families`` (and ``weights``) are sampled at reset from the seed plan's train seeds
with the inner environment's RNG (``reset(seed=...)`` makes episodes reproducible); reset
options ``family`` / ``scene_seed`` / ``scenario`` as in the single-robot environments;
``possible_agents`` are the robots of the current scene (fixed within a family). PettingZoo's
test passes ``options={"options": 1}``: keys other than those three are ignored with a
warning, since the ParallelEnv convention is that envs accept options they do not use.

Bad input (one :class:`navkit.config.ConfigError` each): an action for an agent that is not
present, a non-finite or wrongly shaped action, a missing action of a deciding agent, a step
before reset or after the episode ended.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Mapping
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from navkit.learned.env_base import RESET_OPTIONS, Decision, LearningEnv, SceneConfig
from navkit.learned.pathrl_env import PathRLEnv, PathRLEnvConfig
from navkit.learned.velocity_env import VelocityEnv, VelocityEnvConfig
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv

from navkit.config import ConfigError
from navkit.scenarios import Scenario, make_scenario
from navkit.sensing import SensorConfig

ENV_NAME = "navkit_multi_robot_v0"
ActionKind = Literal["path", "velocity"]
ACTION_KINDS: tuple[str, ...] = ("path", "velocity")


def agent_name(i: int) -> str:
    """The agent id of robot ``i``."""
    return f"robot_{i}"


class _VelocityEnvAllRobots(VelocityEnv):
    """:class:`VelocityEnv` whose pedestrian map (PSD, ``pedestrian_map``) also draws the
    other robots of the scene: discs of their bounding radius at their footprint centres
    with their velocities, after the pedestrians and within sensor range, as
    :meth:`navkit.sim.Simulation.observe` gives them to a deployed planner. Without the
    pedestrian map, or with one robot, it is :class:`VelocityEnv`."""

    def _frame(self, i: int = 0) -> tuple[Any, ...]:
        frame = super()._frame(i)
        sim = self.sim
        assert sim is not None
        if not self.config.pedestrian_map or len(sim.robots) < 2:
            return frame
        others = np.array(sim.active)
        others[i] = False
        if not others.any():
            return frame
        boxes, vel = sim._robot_table()  # what observe() draws the other robots from
        x, y, _ = sim.sensor_pose(i)
        pos, bvel = boxes[others, :2], vel[others]
        rad = np.full(len(pos), sim.robot_config.bounding_radius)
        seen = np.hypot(pos[:, 0] - x, pos[:, 1] - y) - rad < self.sensor.sensor_range
        cost, goal, st, p0, v0, r0 = frame
        return (
            cost,
            goal,
            st,
            np.concatenate((p0, pos[seen])),
            np.concatenate((v0, bvel[seen])),
            np.concatenate((r0, rad[seen])),
        )


class MultiRobotEnv(ParallelEnv[str, dict[str, np.ndarray], np.ndarray]):
    """Every robot of a scene is an agent (see the module docstring).

    :param action: ``"path"`` (PathRL's Bézier path action) or ``"velocity"`` (``(v, delta)``
        every control step).
    :param config: the inner environment's config (:class:`PathRLEnvConfig` or
        :class:`VelocityEnvConfig`, or a mapping of one); its ``families`` are not used.
    :param families: scenario families sampled at reset (default ``("agents8",)``).
    :param weights: their sampling weights (empty: uniform).
    :param sensor: the sensor of every robot.
    :param flat_observation: each observation as one float32 vector (the costmap's cells
        in C order, then the goal vector) in a ``Box`` space, for libraries that take
        ``Box`` observations only (SuperSuit's vector-env conversion); the same values.
    """

    metadata: dict[str, Any] = {"name": ENV_NAME, "render_modes": []}  # noqa: RUF012 - API

    def __init__(
        self,
        action: ActionKind = "path",
        config: SceneConfig | Mapping[str, Any] | None = None,
        families: tuple[str, ...] | list[str] = ("agents8",),
        weights: tuple[float, ...] | list[float] = (),
        sensor: SensorConfig | None = None,
        flat_observation: bool = False,
    ) -> None:
        if action not in ACTION_KINDS:
            raise ConfigError(f"action: unknown {action!r}; known: {list(ACTION_KINDS)}")
        self.action_kind = action
        inner: LearningEnv
        if action == "path":
            inner = PathRLEnv(config if config is not None else PathRLEnvConfig(), sensor)
        else:
            inner = _VelocityEnvAllRobots(
                config if config is not None else VelocityEnvConfig(), sensor
            )
        inner.drive_all_robots()
        inner.set_stage(families, weights)
        self.env = inner
        self.flat_observation = flat_observation
        space = inner.observation_space
        assert isinstance(space, gym.spaces.Dict)
        self._obs_space: gym.spaces.Space[Any] = space
        if flat_observation:
            parts = [space.spaces["costmap"], space.spaces["goal"]]
            boxes = [b for b in parts if isinstance(b, gym.spaces.Box)]
            low = np.concatenate([b.low.ravel() for b in boxes])
            high = np.concatenate([b.high.ravel() for b in boxes])
            self._obs_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32))
        self.render_mode = None
        self._decisions: dict[int, Decision] = {}
        self._deciding: set[int] = set()
        self.agents: list[str] = []
        sc = make_scenario(inner._families[0], 0)
        self.possible_agents = [agent_name(i) for i in range(len(sc.robots))]

    # -- spaces --------------------------------------------------------------------------
    @functools.cache  # noqa: B019 - one space object per env, as the API requires
    def observation_space(self, agent: str) -> gym.spaces.Space[Any]:
        return self._obs_space

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> gym.spaces.Space[Any]:
        return self.env.action_space

    # -- API -----------------------------------------------------------------------------
    @property
    def scenario(self) -> Scenario | None:
        """The scene of the current episode."""
        return self.env.scenario

    def set_stage(
        self, families: tuple[str, ...] | list[str], weights: tuple[float, ...] | list[float] = ()
    ) -> None:
        """Curriculum hook: the families sampled from the next reset on."""
        self.env.set_stage(families, weights)

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        opts = dict(options or {})
        unused = sorted(set(opts) - set(RESET_OPTIONS))
        if unused:
            warnings.warn(
                f"{ENV_NAME} reset: ignoring option(s) {unused}; used: {list(RESET_OPTIONS)}",
                stacklevel=2,
            )
            opts = {k: v for k, v in opts.items() if k in RESET_OPTIONS}
        _, info = self.env.reset(seed=seed, options=opts)
        sim = self.env.sim
        assert sim is not None
        n = len(sim.robots)
        self.possible_agents = [agent_name(i) for i in range(n)]
        self.agents = list(self.possible_agents)
        self._decisions = {}
        self._deciding = set(range(n))
        obs = {agent_name(i): self._observe(i) for i in range(n)}
        infos = {agent_name(i): {**info, "deciding": True} for i in range(n)}
        return obs, infos

    def step(
        self, actions: Mapping[str, Any]
    ) -> tuple[
        dict[str, dict[str, np.ndarray]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        env = self.env
        if env.sim is None:
            raise ConfigError(f"{ENV_NAME}: step called before reset")
        if not self.agents:
            raise ConfigError(f"{ENV_NAME}: step called after the episode ended (call reset)")
        self._check(actions)
        for i in sorted(self._deciding):
            self._decisions[i] = env._begin(i, np.asarray(actions[agent_name(i)]))
        self._deciding = set()
        ended = self._drive()
        sim = env.sim
        live = list(self.agents)
        obs, rew, term, trunc, infos = {}, {}, {}, {}, {}
        for a in live:
            i = int(a.rsplit("_", 1)[1])
            obs[a] = self._observe(i)
            if i in ended:
                rew[a], term[a], trunc[a], infos[a] = ended[i]
                infos[a]["deciding"] = not (term[a] or trunc[a])
            else:
                rew[a], term[a], trunc[a], infos[a] = 0.0, False, False, {"deciding": False}
            if term[a] or trunc[a]:
                sim.active[i] = False  # the robot leaves the world (a stall, a time-out)
        self.agents = [a for a in live if not (term[a] or trunc[a])]
        self._deciding = {i for i in self._deciding if agent_name(i) in self.agents}
        return obs, rew, term, trunc, infos

    def close(self) -> None:
        self.env.close()

    # -- internals -----------------------------------------------------------------------
    def _observe(self, i: int) -> Any:
        obs = self.env._observe(i)
        if not self.flat_observation:
            return obs
        return np.concatenate([obs["costmap"].ravel(), obs["goal"]]).astype(np.float32)

    def _check(self, actions: Mapping[str, Any]) -> None:
        present = set(self.agents)
        unknown = sorted(set(actions) - present)
        if unknown:
            raise ConfigError(
                f"{ENV_NAME}: action for agent(s) {unknown} not present; present: {self.agents}"
            )
        shape = self.env.action_space.shape
        for a, act in actions.items():
            arr = np.asarray(act, dtype=float)
            if arr.shape != shape:
                raise ConfigError(f"{ENV_NAME}: action of {a}: shape {arr.shape}, expected {shape}")
            if not np.all(np.isfinite(arr)):
                raise ConfigError(f"{ENV_NAME}: action of {a} is not finite: {arr.tolist()}")
        missing = sorted(agent_name(i) for i in self._deciding if agent_name(i) not in actions)
        if missing:
            raise ConfigError(f"{ENV_NAME}: no action for deciding agent(s) {missing}")

    def _drive(self) -> dict[int, tuple[float, bool, bool, dict[str, Any]]]:
        """Control steps until at least one robot's decision ends: those robots' results."""
        env = self.env
        sim = env.sim
        assert sim is not None
        ended: dict[int, tuple[float, bool, bool, dict[str, Any]]] = {}

        def finish(i: int, outcome: str | None) -> None:
            ended[i] = env._result(*self._decisions.pop(i).finish(outcome))
            self._deciding.add(i)

        while self._decisions and not ended:
            commands: list[tuple[float, float] | None] = [None] * len(sim.robots)
            for i, d in list(self._decisions.items()):
                cmd = d.command()
                if cmd is None:
                    finish(i, None)
                else:
                    commands[i] = cmd
            if ended:  # decide before the world moves on (the others keep their commands)
                break
            report, outcomes = env._advance_all(commands)
            for i, d in list(self._decisions.items()):
                if d.stepped(report, outcomes[i]):
                    finish(i, outcomes[i])
        return ended


def parallel_env(**kwargs: Any) -> MultiRobotEnv:
    """PettingZoo's constructor convention: ``parallel_env(action=..., families=...)``."""
    return MultiRobotEnv(**kwargs)


@functools.cache
def robot_count(family: str) -> int:
    """Robots in a scene of ``family`` (the same for every seed of a family)."""
    return len(make_scenario(family, 0).robots)


class SelfPlayVecEnv(VecEnv):
    """Self-play for an SB3 learner: every robot of ``n_scenes`` multi-robot environments is
    driven by the policy being trained, and every robot's transitions feed the learner.

    Each scene has ``slots`` env slots (the most robots of any family it samples: 8 with
    ``agents8``); ``deciding`` marks the slots whose robot decides at the next step, and
    :class:`navkit.learned.sac.SharedEncoderSAC` runs one batched policy forward over those
    slots only. A slot stands for robot ``j`` of its scene while that robot runs; its
    observation is the one of the robot's current decision (a path robot that is driving its
    path shows the observation it decided on, and its action of this step is not used), and
    ``info["transition"]`` is True only at the step the robot's decision ends: then reward,
    done and ``terminal_observation`` are those of the decision and ``info["decision_action"]``
    the action it was made with (the slot's action of this step is unused). A slot whose
    robot has ended, or that the scene has no robot for, reports ``transition: False``. A
    replay buffer of ``flat`` layout (:class:`navkit.learned.replay.FrameReplayBuffer`)
    stores exactly the transitions, with their own actions; the trainer counts env steps as
    transitions. PPO and PSD (velocity action: every live robot decides every step) run one
    batched policy forward over all slots and keep the ``transition`` flags as their rollout
    mask (:mod:`navkit.learned.ppo_selfplay`): the other slot-steps enter neither the loss
    nor the advantages. A scene starts its next episode when all its robots have ended, so
    every slot's episode of a scene begins together. With one-robot scenes only (``slots``
    1) this is SB3's ``DummyVecEnv`` over the single-robot environment, step for step; a
    one-robot scene in a scene's ``slots`` gives slot 0 the single-robot environment's
    transitions and the other slots none.
    """

    def __init__(self, envs: list[MultiRobotEnv], slots: int) -> None:
        self.envs = envs
        self.slots = slots
        first = envs[0]
        super().__init__(
            len(envs) * slots,
            first.observation_space("robot_0"),
            first.action_space("robot_0"),
        )
        self._actions: np.ndarray = np.zeros((self.num_envs, *(self.action_space.shape or ())))
        self._obs: list[dict[str, np.ndarray]] = [{} for _ in range(self.num_envs)]
        self._decided: list[np.ndarray | None] = [None] * self.num_envs
        self._blank = {k: np.zeros(s.shape, s.dtype) for k, s in self._obs_spaces().items()}
        self.deciding = np.zeros(self.num_envs, dtype=bool)
        """Slots whose robot decides at the next step (the others' actions are not used)."""

    def _obs_spaces(self) -> dict[str, Any]:
        space = self.observation_space
        assert isinstance(space, gym.spaces.Dict)
        return dict(space.spaces)

    def _stack(self) -> dict[str, np.ndarray]:
        return {k: np.stack([o[k] for o in self._obs]) for k in self._blank}

    def _reset_scene(self, e: int, seed: int | None) -> None:
        env = self.envs[e]
        obs, _ = env.reset(seed=seed)
        if len(env.possible_agents) > self.slots:
            raise ConfigError(
                f"self-play: a scene of {len(env.possible_agents)} robots, more than the "
                f"{self.slots} slots of the stage families"
            )
        for j in range(self.slots):
            k = e * self.slots + j
            self._obs[k] = obs.get(agent_name(j), self._blank)
            self._decided[k] = None
            self.deciding[k] = agent_name(j) in obs

    def reset(self) -> dict[str, np.ndarray]:
        for e in range(len(self.envs)):
            self._reset_scene(e, self._seeds[e * self.slots])
        self._reset_seeds()
        self._reset_options()
        return self._stack()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> Any:
        n = self.num_envs
        rews = np.zeros(n, dtype=np.float32)
        dones = np.zeros(n, dtype=bool)
        infos: list[dict[str, Any]] = [{"transition": False} for _ in range(n)]
        for e, env in enumerate(self.envs):
            base = e * self.slots
            acts: dict[str, np.ndarray] = {}
            for a in env.agents:
                k = base + int(a.rsplit("_", 1)[1])
                acts[a] = self._actions[k]
                if self._decided[k] is None:
                    self._decided[k] = np.array(self._actions[k])
            obs, rew, term, trunc, info = env.step(acts)
            for a, o in obs.items():
                k = base + int(a.rsplit("_", 1)[1])
                ended = term[a] or trunc[a]
                self.deciding[k] = info[a]["deciding"]
                if not (info[a]["deciding"] or ended):
                    continue
                rews[k] = rew[a]
                dones[k] = ended
                infos[k] = {
                    **info[a],
                    "transition": True,
                    "decision_action": self._decided[k],
                    "TimeLimit.truncated": trunc[a] and not term[a],
                }
                self._decided[k] = None
                if ended:
                    infos[k]["terminal_observation"] = o
                    self._obs[k] = self._blank
                else:
                    self._obs[k] = o
            if not env.agents:
                self._reset_scene(e, None)
        return self._stack(), rews, dones, infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _scenes(self, indices: Any) -> list[MultiRobotEnv]:
        idx = range(self.num_envs) if indices is None else indices
        idx = [idx] if isinstance(idx, int) else idx
        return [self.envs[k // self.slots] for k in idx]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._scenes(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for env in self._scenes(indices):
            setattr(env, attr_name, value)

    def env_method(
        self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any
    ) -> list[Any]:
        """Calls a scene's method once per scene (``set_stage`` of the curriculum)."""
        scenes = list(dict.fromkeys(self._scenes(indices)))
        return [getattr(env, method_name)(*args, **kwargs) for env in scenes]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._scenes(indices)]
