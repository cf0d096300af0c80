"""Pure-pursuit path follower for an Ackermann robot (Coulter 1992).

Steering law: with the look-ahead point at distance ``l_d`` [m] from the rear axle and
``alpha`` [rad] its bearing in the robot frame, the arc through it has curvature
``kappa = 2 sin(alpha) / l_d`` and the front-wheel angle is ``delta = atan(L * kappa)``.

Look-ahead grows with speed: ``l_d = clip(k_v * v + l_min, l_min, l_max)``. Speed: the
target (:meth:`~navkit.robot.RobotConfig.cruise_speed`: the path's own speed, capped by the
robot's maximum) is reduced where the path ahead curves,
``v <= sqrt(a_lat / kappa_max)`` (lateral-acceleration limit), and near the end of a path that
ends at the goal, ``v <= sqrt(2 * b * remaining)`` (stop with deceleration ``b``).
The host (:mod:`navkit.sim`) updates the robot's progress on the path; this class only reads it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from navkit.config import require
from navkit.paths import TrackedPath
from navkit.planning import Follower, FollowerCommand
from navkit.robot import RobotState


@dataclass(frozen=True)
class PurePursuitConfig:
    lookahead_min: float = 0.15
    """Smallest look-ahead distance [m]."""
    lookahead_max: float = 0.6
    """Largest look-ahead distance [m]."""
    lookahead_gain: float = 0.5
    """Look-ahead growth with speed [s] (l_d = gain * v + min)."""
    max_lateral_accel: float = 0.8
    """Lateral acceleration limit for curve slowdown [m/s^2]."""
    stop_decel: float = 0.8
    """Deceleration used to stop at the goal [m/s^2]."""
    min_speed: float = 0.05
    """Creep speed [m/s] kept until the path end is reached (avoids stalling short of it)."""
    end_tolerance: float = 0.02
    """A path is done when less than this arc length [m] remains."""

    def __post_init__(self) -> None:
        require(
            0 < self.lookahead_min <= self.lookahead_max,
            "lookahead_min",
            "must satisfy 0 < lookahead_min <= lookahead_max",
        )
        require(self.lookahead_gain >= 0, "lookahead_gain", "must be >= 0")
        require(self.max_lateral_accel > 0, "max_lateral_accel", "must be positive")
        require(self.stop_decel > 0, "stop_decel", "must be positive")


class PurePursuit(Follower):
    """Pure pursuit with speed-scaled look-ahead, curvature and goal slowdown."""

    Config = PurePursuitConfig
    config: PurePursuitConfig

    def command(
        self, state: RobotState, path: TrackedPath, goal_is_path_end: bool
    ) -> FollowerCommand:
        if path.remaining <= self.config.end_tolerance:
            return FollowerCommand(0.0 if goal_is_path_end else state.v, state.delta, True)
        ld = self._lookahead(state.v)
        kappa = self._curvature(state, path, goal_is_path_end, ld)
        return FollowerCommand(
            self._speed(state, path, kappa, goal_is_path_end, ld),
            math.atan(self.robot.wheelbase * kappa),
            False,
        )

    def _curvature(
        self, state: RobotState, path: TrackedPath, goal_is_path_end: bool, ld: float
    ) -> float:
        """Hook: the curvature command [1/m] of the steering law, ``ld`` [m] the look-ahead.
        Pure pursuit: the arc through the look-ahead point, ``2 sin(alpha) / l_d``."""
        # Look-ahead point: a distance ld ahead of the projection, but no closer to the robot
        # than ld (standard circle intersection, approximated on the arc length).
        # Beyond the end of the path the target continues as the plan says (straight along
        # the final heading, so the robot arrives aligned, or along the end curvature); a
        # path that ends at the goal is always extended straight.
        ext = "straight" if goal_is_path_end else None
        target = path.extended_point(path.progress + ld, self.robot.max_curvature, ext)
        dx, dy = target[0] - state.x, target[1] - state.y
        c, s = math.cos(state.theta), math.sin(state.theta)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        dist = math.hypot(lx, ly)
        return 0.0 if dist < 1e-9 else 2.0 * ly / (dist * dist)

    def _lookahead(self, v: float) -> float:
        """Look-ahead distance [m] at speed ``v`` [m/s]."""
        cfg = self.config
        return min(
            max(cfg.lookahead_gain * v + cfg.lookahead_min, cfg.lookahead_min), cfg.lookahead_max
        )

    def _speed(
        self,
        state: RobotState,
        path: TrackedPath,
        kappa: float,
        goal_is_path_end: bool,
        ld: float,
    ) -> float:
        """Speed command [m/s] for curvature command ``kappa`` [1/m] and look-ahead ``ld`` [m]:
        the target speed, lowered by the lateral-acceleration limit on the curvature ahead and,
        on the path to the goal, by the stopping distance; never below the creep speed."""
        cfg = self.config
        robot = self.robot
        remaining = path.remaining
        v_target = robot.cruise_speed(path.plan.speed)
        k_ahead = max(path.curvature_ahead(path.progress, max(ld, 2 * state.v)), abs(kappa))
        v = v_target
        if k_ahead > 1e-6:
            v = min(v, math.sqrt(cfg.max_lateral_accel / k_ahead))
        if goal_is_path_end:
            v = min(v, math.sqrt(2.0 * cfg.stop_decel * remaining))
        return max(v, min(cfg.min_speed, v_target))
