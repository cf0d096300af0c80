"""Episode metrics, as the paper reports them, each defined precisely.

Per episode (from the recorded control steps ``k = 0..T-1``, speed ``v_k`` [m/s] and
front-wheel angle ``delta_k`` [rad] applied over ``dt`` [s]):

* ``length`` (LEN) [m]: driven arc length ``sum_k |v_k| dt``. The simulator integrates each
  step exactly on an arc, so this is the exact length of the driven path.
* ``time`` (TIME) [s]: ``T dt``, the time until the episode ended.
* ``curvature`` (CUR) [1/m]: arc-length-weighted mean absolute curvature of the driven path,
  ``sum_k |dtheta_k| / sum_k s_k`` with ``s_k = |v_k| dt`` and ``dtheta_k`` the heading
  change of step ``k``. On a circle of radius R it is exactly 1/R; on a straight run 0.
  Steps with no motion contribute nothing (curvature is a property of the path).
* ``delta_theta`` [rad]: mean absolute change of the applied steering angle per control
  step, ``mean_k |delta_k - delta_{k-1}|``, with ``delta_{-1}`` the initial steering.
* ``success``: reached the goal without collision; ``n_collisions``: contact events;
  ``min_clearance`` [m]: smallest footprint distance to any obstacle, agent or robot.
* ``latency_mean`` / ``latency_p95`` [s]: wall time of the planning calls.

Aggregates over episodes (SUCC, and the others over successful episodes as the paper does)
and their confidence intervals live in :mod:`navkit.evaluation`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from navkit.geometry import FloatArray, wrap_angles
from navkit.sim import Episode


def driven_length(commands: FloatArray, dt: float) -> float:
    """``sum |v_k| dt`` [m] for commands ``(T, 2)`` of (v, delta)."""
    if len(commands) == 0:
        return 0.0
    return float(np.abs(commands[:, 0]).sum() * dt)


def polyline_length(xy: FloatArray) -> float:
    """Length [m] of a polyline ``(N, 2)``."""
    if len(xy) < 2:
        return 0.0
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def average_curvature(states: FloatArray, dt: float) -> float:
    """CUR [1/m]: total absolute heading change over driven arc length.

    ``states`` is ``(T+1, 5)`` (x, y, theta, v, delta); ``v`` of row ``k+1`` is the speed
    applied during step ``k``. Returns 0 for an episode that did not move.
    """
    if len(states) < 2:
        return 0.0
    dth = np.abs(wrap_angles(np.diff(states[:, 2])))
    s = np.abs(states[1:, 3]) * dt
    total = float(s.sum())
    if total <= 1e-12:
        return 0.0
    return float(dth[s > 0].sum() / total)


def steering_change(states: FloatArray) -> float:
    """delta-theta [rad]: mean ``|delta_k - delta_{k-1}|`` over the control steps."""
    if len(states) < 2:
        return 0.0
    return float(np.abs(np.diff(states[:, 4])).mean())


def episode_metrics(ep: Episode) -> dict[str, Any]:
    """The per-episode metrics as a flat dict (one row of the results table)."""
    lat = np.asarray(ep.plan_latencies, dtype=float)
    return {
        "success": ep.success,
        "outcome": ep.outcome.value,
        "collision": ep.outcome.is_collision,
        "n_collisions": ep.n_collisions,
        "length": driven_length(ep.commands, ep.dt),
        "time": ep.duration,
        "curvature": average_curvature(ep.states, ep.dt),
        "delta_theta": steering_change(ep.states),
        "min_clearance": float(ep.clearance.min()) if len(ep.clearance) else math.inf,
        "latency_mean": float(lat.mean()) if len(lat) else 0.0,
        "latency_p95": float(np.percentile(lat, 95)) if len(lat) else 0.0,
        "n_plans": len(lat),
        "plan_failures": int(sum(v for k, v in ep.plan_statuses.items() if k != "ok")),
        "steps": len(ep.commands),
    }
