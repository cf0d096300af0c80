"""Reference planner: a straight line from the robot to the goal, followed by a follower.

It ignores obstacles entirely. It exists to prove the planner interface end to end and as
a floor for comparisons; in an empty arena it must always reach the goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from navkit.config import require
from navkit.planning import Observation, PathPlan, Planner, PlannerContext, PlanResult, PlanStatus


@dataclass(frozen=True)
class StraightConfig:
    spacing: float = 0.05
    """Distance between path poses [m]."""

    def __post_init__(self) -> None:
        require(self.spacing > 0, "spacing", f"must be positive, got {self.spacing}")


class StraightLinePlanner(Planner):
    """Plans once: the segment from the current position to the goal position."""

    kind = "path"
    Config = StraightConfig
    config: StraightConfig

    def _reset(self, ctx: PlannerContext) -> None:
        pass

    def _plan(self, obs: Observation) -> PlanResult:
        p0 = np.array([obs.state.x, obs.state.y])
        p1 = np.asarray(obs.goal[:2], dtype=float)
        d = float(np.hypot(*(p1 - p0)))
        n = max(int(np.ceil(d / self.config.spacing)) + 1, 2)
        t = np.linspace(0.0, 1.0, n)[:, None]
        xy = p0 + t * (p1 - p0)
        heading = np.arctan2(*(p1 - p0)[::-1]) if d > 1e-9 else obs.state.theta
        poses = np.column_stack((xy, np.full(n, heading)))
        return PlanResult(PlanStatus.OK, PathPlan(poses))
