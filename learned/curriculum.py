"""Curriculum learning as data: stages of scenario families with promotion rules.

The paper (Method, "Training by Curriculum Learning for Obstacle Avoidance") trains in two
stages: stage 1 in static scenes with 4, then 16 obstacles ("basic navigation abilities and
obstacle avoidance"), stage 2 in dynamic scenes (pedestrians, other agents). Here a
curriculum is a list of :class:`Stage` records; a run moves to the next stage when the
rolling success rate over the stage's last ``window`` episodes reaches ``promote_success``
(after at least ``min_episodes`` episodes in the stage), or when the stage has used
``max_env_steps`` environment steps (options), whichever comes first. The last stage never
ends. :class:`CurriculumTracker` applies the rules; it holds no reference to the learner, so
the baselines' training can reuse it with any algorithm.

YAML form (``run.curriculum`` of a training config, :mod:`navkit.learned.trainer`)::

    run:
      curriculum:
        - {name: static4, families: [static4], promote_success: 0.9, window: 100}
        - {name: static16, families: [static16], weights: [1.0], promote_success: 0.93}
        - {name: dynamic, families: [dyn4x4, ped6, agents8]}
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

from navkit.config import ConfigError, from_mapping, require, to_mapping


@dataclass(frozen=True)
class Stage:
    """One curriculum stage: which scenario families to train on and when to move on."""

    name: str
    families: tuple[str, ...]
    """Scenario families (:func:`navkit.scenarios.make_scenario`) sampled per episode."""
    weights: tuple[float, ...] = ()
    """Sampling weights of ``families`` (empty: uniform)."""
    promote_success: float = 1.1
    """Rolling success rate at which to promote (> 1: never by success)."""
    window: int = 100
    """Episodes in the rolling success window."""
    min_episodes: int = 100
    """Episodes in this stage before a success-based promotion may happen."""
    max_env_steps: int = 0
    """Promote after this many environment steps in the stage (0: no step limit)."""

    def __post_init__(self) -> None:
        require(len(self.families) > 0, "families", "must name at least one family")
        require(
            not self.weights or len(self.weights) == len(self.families),
            "weights",
            f"must have one weight per family ({len(self.families)}), got {len(self.weights)}",
        )
        require(
            all(w >= 0 for w in self.weights) and (not self.weights or sum(self.weights) > 0),
            "weights",
            "must be >= 0 with a positive sum",
        )
        require(self.window >= 1, "window", "must be >= 1")
        require(self.min_episodes >= 0, "min_episodes", "must be >= 0")
        require(self.max_env_steps >= 0, "max_env_steps", "must be >= 0")

    @property
    def probabilities(self) -> tuple[float, ...]:
        """Normalised sampling probabilities of the families."""
        w = self.weights or (1.0,) * len(self.families)
        s = sum(w)
        return tuple(x / s for x in w)


@dataclass(frozen=True)
class Curriculum:
    """An ordered list of stages."""

    stages: tuple[Stage, ...]

    def __post_init__(self) -> None:
        require(len(self.stages) > 0, "stages", "must contain at least one stage")

    @classmethod
    def from_mapping(cls, data: Any) -> Curriculum:
        return from_mapping(cls, data, "curriculum")

    def to_mapping(self) -> dict[str, Any]:
        return dict(to_mapping(self))


#: The paper's two-stage curriculum (stage 1 split into its 4- and 16-obstacle parts).
def paper_curriculum() -> Curriculum:
    """Stage 1: static4 then static16; stage 2: pedestrians (ORCA + social force) and
    multi-robot scenes, with some static16 kept in the mix to avoid forgetting."""
    return Curriculum(
        (
            Stage("static4", ("static4",), promote_success=0.9, window=100, min_episodes=100),
            Stage("static16", ("static16",), promote_success=0.95, window=200, min_episodes=300),
            Stage(
                "dynamic",
                ("dyn4x4", "ped6", "agents8", "static16"),
                weights=(0.35, 0.25, 0.15, 0.25),
            ),
        )
    )


@dataclass
class CurriculumTracker:
    """Applies a :class:`Curriculum`'s promotion rules to a stream of episode outcomes."""

    curriculum: Curriculum
    stage_index: int = 0
    episodes_in_stage: int = 0
    steps_at_stage_start: int = 0
    history: list[dict[str, Any]] = field(default_factory=list)
    """One record per promotion: stage entered, env step, episodes and success before."""
    _recent: deque[bool] = field(default_factory=deque)

    def __post_init__(self) -> None:
        if not 0 <= self.stage_index < len(self.curriculum.stages):
            raise ConfigError(f"curriculum: stage index {self.stage_index} out of range")
        self._recent = deque(maxlen=self.stage.window)

    @property
    def stage(self) -> Stage:
        return self.curriculum.stages[self.stage_index]

    @property
    def success_rate(self) -> float:
        """Rolling success rate in the current stage (0 before any episode)."""
        return sum(self._recent) / len(self._recent) if self._recent else 0.0

    def record(self, success: bool, env_steps: int) -> bool:
        """Record one finished episode at total env step ``env_steps``; returns True when
        this promoted the run to the next stage."""
        self._recent.append(bool(success))
        self.episodes_in_stage += 1
        return self.maybe_promote(env_steps)

    def maybe_promote(self, env_steps: int) -> bool:
        """Promote if a rule fires (also call it periodically for step-based rules)."""
        st = self.stage
        if self.stage_index == len(self.curriculum.stages) - 1:
            return False
        by_success = (
            self.episodes_in_stage >= st.min_episodes
            and len(self._recent) >= st.window
            and self.success_rate >= st.promote_success
        )
        by_steps = (
            st.max_env_steps > 0 and env_steps - self.steps_at_stage_start >= st.max_env_steps
        )
        if not (by_success or by_steps):
            return False
        self.history.append(
            {
                "from": st.name,
                "to": self.curriculum.stages[self.stage_index + 1].name,
                "env_steps": env_steps,
                "episodes_in_stage": self.episodes_in_stage,
                "success_rate": self.success_rate,
                "rule": "success" if by_success else "max_env_steps",
            }
        )
        self.stage_index += 1
        self.episodes_in_stage = 0
        self.steps_at_stage_start = env_steps
        self._recent = deque(maxlen=self.stage.window)
        return True

    def state_dict(self) -> dict[str, Any]:
        """Plain-data state for checkpoints (resume continues the same stage)."""
        return {
            "stage_index": self.stage_index,
            "episodes_in_stage": self.episodes_in_stage,
            "steps_at_stage_start": self.steps_at_stage_start,
            "history": list(self.history),
            "recent": list(self._recent),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.stage_index = int(state["stage_index"])
        self.episodes_in_stage = int(state["episodes_in_stage"])
        self.steps_at_stage_start = int(state["steps_at_stage_start"])
        self.history = list(state["history"])
        self._recent = deque((bool(x) for x in state["recent"]), maxlen=self.stage.window)
