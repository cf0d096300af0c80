"""Paths as the host tracks them: arc length, projection and progress (pruning).

Every follower needs the same bookkeeping (where on the path the robot is, what is left,
the point a look-ahead distance further on); Nav2 keeps it in the host, and so does navkit:
the simulator owns one :class:`TrackedPath` per robot and advances its progress each step.
"""

from __future__ import annotations

import math

import numpy as np

from navkit.geometry import FloatArray
from navkit.planning import PathPlan


class TrackedPath:
    """A polyline path with cumulative arc length and the robot's progress ``s`` [m]."""

    def __init__(self, plan: PathPlan) -> None:
        self.plan = plan
        poses = np.asarray(plan.poses, dtype=float)
        # Drop repeated points (zero-length segments) so tangents are defined.
        seg = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
        keep = np.concatenate(([True], seg > 1e-9))
        if keep.sum() < 2:  # degenerate: all points equal
            keep[-1] = True
        self.poses = poses[keep]
        self.times = None if plan.times is None else np.asarray(plan.times, float)[keep]
        self.xy = self.poses[:, :2]
        self._headings = np.unwrap(self.poses[:, 2])
        """The poses' own headings [rad], unwrapped (read per control step by followers)."""
        d = np.hypot(np.diff(self.xy[:, 0]), np.diff(self.xy[:, 1]))
        self.s = np.concatenate(([0.0], np.cumsum(d)))
        self.length = float(self.s[-1])
        self.progress = 0.0
        """Arc length [m] of the robot's projection on the path."""
        self._seg = 0

    @property
    def remaining(self) -> float:
        """Arc length [m] still to drive."""
        return max(self.length - self.progress, 0.0)

    def update(self, x: float, y: float, window: float = 1.0) -> float:
        """Project the point ``(x, y)`` [m] on the path, searching forward from the current
        progress up to ``window`` [m] of arc length (progress never decreases), and return
        the new progress [m]."""
        if self.length <= 0.0:
            return 0.0
        i0 = self._seg
        i1 = int(np.searchsorted(self.s, self.progress + window, side="right"))
        i1 = min(max(i1, i0 + 1), len(self.s) - 1)
        a = self.xy[i0:i1]
        b = self.xy[i0 + 1 : i1 + 1]
        ab = b - a
        ab2 = np.maximum((ab**2).sum(axis=1), 1e-18)
        t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / ab2, 0.0, 1.0)
        px = a[:, 0] + t * ab[:, 0]
        py = a[:, 1] + t * ab[:, 1]
        k = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
        s_new = float(self.s[i0 + k] + t[k] * math.sqrt(ab2[k]))
        if s_new >= self.progress:
            self.progress = s_new
            self._seg = i0 + k
        return self.progress

    def point_at(self, s: float) -> FloatArray:
        """Pose ``(x, y, theta)`` at arc length ``s`` [m] (clamped to the path), with the
        heading of the segment there."""
        s = min(max(s, 0.0), self.length)
        i = int(np.searchsorted(self.s, s, side="right")) - 1
        i = min(max(i, 0), len(self.s) - 2)
        seg_len = self.s[i + 1] - self.s[i]
        t = 0.0 if seg_len <= 0 else (s - self.s[i]) / seg_len
        p = self.xy[i] + t * (self.xy[i + 1] - self.xy[i])
        d = self.xy[i + 1] - self.xy[i]
        return np.array([p[0], p[1], math.atan2(d[1], d[0])])

    def end_curvature(self, window: float = 0.1) -> float:
        """Signed curvature [1/m] (positive: turning left) of the last ``window`` [m] of the
        path (at most a third of its length): the change of the poses' own headings
        (interpolated in arc length) over that arc length."""
        w = min(window, self.length / 3.0)
        if w <= 1e-9:
            return 0.0
        th = self._headings
        th0 = float(np.interp(self.length - w, self.s, th))
        return float((th[-1] - th0) / w)

    def curvature_at(self, s: float, max_curvature: float, window: float = 0.04) -> float:
        """Signed curvature [1/m] at arc length ``s`` [m]: the change of the poses' own headings
        over ``window`` [m] of arc length centred on ``s`` (shifted to stay on the path; the
        whole path when it is shorter). Past the end it is the extension's: the
        :meth:`end_curvature` for an ``arc`` extension, 0 for ``straight``. Clipped to
        ``max_curvature`` [1/m]."""
        if s > self.length:
            if self.plan.extension != "arc":
                return 0.0
            k = self.end_curvature()
        else:
            w = min(window, self.length)
            if w <= 1e-9:
                return 0.0
            a = min(max(s - 0.5 * w, 0.0), self.length - w)
            th = self._headings
            k = float((np.interp(a + w, self.s, th) - np.interp(a, self.s, th)) / w)
        return max(-max_curvature, min(max_curvature, k))

    def heading_at(self, s: float) -> float:
        """The poses' own heading [rad] at arc length ``s`` [m] (clamped to the path),
        interpolated in arc length (smoother than the segment direction of
        :meth:`point_at` for a finely sampled curve)."""
        s = min(max(s, 0.0), self.length)
        return float(np.interp(s, self.s, self._headings))

    def extended_point(
        self, s: float, max_curvature: float, extension: str | None = None
    ) -> FloatArray:
        """Pose ``(x, y, theta)`` at arc length ``s`` [m], continuing past the end as the plan's
        ``extension`` says: along the final heading (``straight``: the last segment's
        direction) or along a circle of the path's :meth:`end_curvature` clipped to
        ``max_curvature`` [1/m] (``arc``: tangent to the last pose's own heading).
        ``extension`` overrides the plan's."""
        if s <= self.length:
            return self.point_at(s)
        x, y, th = self.point_at(self.length)
        e = s - self.length
        k = 0.0
        if (extension or self.plan.extension) == "arc":
            th = float(self.poses[-1, 2])
            k = max(-max_curvature, min(max_curvature, self.end_curvature()))
        if abs(k * e) < 1e-9:
            return np.array([x + e * math.cos(th), y + e * math.sin(th), th])
        th1 = th + k * e
        return np.array(
            [x + (math.sin(th1) - math.sin(th)) / k, y - (math.cos(th1) - math.cos(th)) / k, th1]
        )

    def curvature_ahead(self, s0: float, distance: float) -> float:
        """Largest absolute curvature [1/m] of the polyline between ``s0`` and
        ``s0 + distance`` [m], from heading change over arc length between vertices."""
        i0 = max(int(np.searchsorted(self.s, s0, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(self.s, s0 + distance, side="right")) + 1, len(self.s))
        xy = self.xy[i0:i1]
        if len(xy) < 3:
            return 0.0
        d = np.diff(xy, axis=0)
        h = np.arctan2(d[:, 1], d[:, 0])
        dh = np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi)
        ds = 0.5 * (np.hypot(d[:-1, 0], d[:-1, 1]) + np.hypot(d[1:, 0], d[1:, 1]))
        return float((dh / np.maximum(ds, 1e-9)).max())
