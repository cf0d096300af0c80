"""Path following with curvature feedforward and Frenet-frame feedback (kinematic bicycle).

Pure pursuit steers along the chord to a look-ahead point, so its command is an average of
the path's curvature over the look-ahead: where a path is shorter than the look-ahead (PathRL's
0.4 m paths against 0.45 m at 0.6 m/s), the command at the start of a path already depends on
how the path ends, and each hand-over to the next path steps the steering. This follower
steers by the path's own curvature at the robot's projection and corrects the tracking error:

    kappa = kappa_ref(s + preview) - k_y * e_y - k_psi * e_psi,    delta = atan(L * kappa)

with ``e_y`` [m] the signed lateral offset of the rear axle from the path (left positive),
``e_psi`` [rad] the heading error, and ``kappa_ref`` [1/m] the path curvature. For the
kinematic bicycle, in arc length ``s`` and linearised about the path, ``e_y' = e_psi`` and
``e_psi' = kappa - kappa_ref``, so the law gives ``e_y'' + k_psi e_y' + k_y e_y = 0``: with
``k_y = omega^2`` and ``k_psi = 2 zeta omega`` the lateral error decays as a second-order
system of natural frequency ``omega`` [1/m] (per metre driven, so the same at every speed) and
damping ``zeta``. On a path that starts at the robot's pose with its curvature (the PathRL
steering-relative map), the command is continuous across the hand-over up to the policy's
chosen curvature jump. Speed: pure pursuit's law (curve slowdown, goal stop), inherited.

Written here rather than taken from python-control: the law is three lines on top of the
host's path bookkeeping; what needs care is the path's curvature (:meth:`TrackedPath.curvature_at`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from navkit.config import require
from navkit.followers.pure_pursuit import PurePursuit, PurePursuitConfig
from navkit.paths import TrackedPath
from navkit.robot import RobotState


@dataclass(frozen=True)
class CurvatureFollowerConfig(PurePursuitConfig):
    bandwidth: float = 2.0
    """Natural frequency ``omega`` [1/m] of the lateral-error dynamics in arc length."""
    damping: float = 1.0
    """Damping ratio ``zeta`` of the lateral-error dynamics [-]."""
    preview: float = 0.03
    """Arc length [m] ahead of the projection where the feedforward curvature is read (about
    half a control period of travel, so the command leads the steering-rate-limited wheel)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.bandwidth > 0, "bandwidth", "must be positive")
        require(self.damping > 0, "damping", "must be positive")
        require(self.preview >= 0, "preview", "must be >= 0")


class CurvatureFollower(PurePursuit):
    """Curvature feedforward plus lateral/heading feedback; pure pursuit's end test and speed
    law (only the steering hook differs)."""

    Config = CurvatureFollowerConfig
    config: CurvatureFollowerConfig

    def _curvature(
        self, state: RobotState, path: TrackedPath, goal_is_path_end: bool, ld: float
    ) -> float:
        cfg = self.config
        k_max = self.robot.max_curvature
        s = path.progress
        # Tracking errors at the projection, in the path's frame there.
        x_r, y_r, _ = path.point_at(s)
        th_r = path.heading_at(s)
        e_y = -math.sin(th_r) * (state.x - x_r) + math.cos(th_r) * (state.y - y_r)
        e_psi = (state.theta - th_r + math.pi) % (2.0 * math.pi) - math.pi
        # Feedforward: the curvature a little ahead (a path to the goal ends straight).
        if goal_is_path_end and s + cfg.preview > path.length:
            k_ref = 0.0
        else:
            k_ref = path.curvature_at(s + cfg.preview, k_max)
        k_y = cfg.bandwidth**2
        k_psi = 2.0 * cfg.damping * cfg.bandwidth
        return max(-k_max, min(k_max, k_ref - k_y * e_y - k_psi * e_psi))
