"""Sampling pedestrian starts and goals that overlap nothing.

Agents never spawn overlapping each other, a static obstacle, the arena walls, or the
keep-out discs a scenario names (the robot's start and goal, with its footprint radius).
Sampling is rejection sampling with the caller's ``numpy.random.Generator``, so the same
seed gives the same crowd. When the free space is too crowded for the request, a
:class:`SpawnError` says so instead of returning overlapping agents.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from navkit.agents import AgentSpec
from navkit.config import NavkitError
from navkit.geometry import EMPTY_CIRCLES, EMPTY_RECTS, FloatArray, points_in_free_space


class SpawnError(NavkitError):
    """The requested agents do not fit into the free space (within the attempt budget)."""


def sample_free_positions(
    rng: np.random.Generator,
    radii: FloatArray,
    bounds: tuple[float, float, float, float],
    circles: FloatArray = EMPTY_CIRCLES,
    rects: FloatArray = EMPTY_RECTS,
    keep_out: FloatArray | None = None,
    margin: float = 0.05,
    occupied: FloatArray | None = None,
    max_attempts: int = 2000,
) -> FloatArray:
    """Positions ``(N, 2)`` [m] for discs of ``radii`` ``(N,)`` [m] that keep ``margin`` [m]
    from each other, the obstacles, the arena walls, the ``keep_out`` discs ``(K, 3)``
    (x, y, r) and the already ``occupied`` discs ``(L, 3)``.

    Raises :class:`SpawnError` naming the agent that could not be placed after
    ``max_attempts`` draws.
    """
    radii = np.asarray(radii, dtype=float).reshape(-1)
    if (radii <= 0).any() or margin < 0:
        raise SpawnError("spawn: radii must be positive and margin >= 0")
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    discs = [np.asarray(keep_out, dtype=float).reshape(-1, 3)] if keep_out is not None else []
    if occupied is not None:
        discs.append(np.asarray(occupied, dtype=float).reshape(-1, 3))
    taken = np.concatenate(discs, axis=0) if discs else np.zeros((0, 3))
    out = np.zeros((len(radii), 2))
    for i, r in enumerate(radii):
        lo = (xmin + r + margin, ymin + r + margin)
        hi = (xmax - r - margin, ymax - r - margin)
        if lo[0] >= hi[0] or lo[1] >= hi[1]:
            raise SpawnError(f"spawn: agent {i} (radius {r} m) does not fit into the arena")
        # Draw candidates in batches; take the first that is free.
        placed = False
        for _ in range(max(1, max_attempts // 50)):
            cand = rng.uniform(lo, hi, size=(50, 2))
            ok = points_in_free_space(cand, circles, rects, margin=r + margin)
            if len(taken):
                d = np.hypot(
                    cand[:, None, 0] - taken[None, :, 0], cand[:, None, 1] - taken[None, :, 1]
                )
                ok &= (d > taken[None, :, 2] + r + margin).all(axis=1)
            idx = np.flatnonzero(ok)
            if len(idx):
                out[i] = cand[idx[0]]
                taken = np.concatenate((taken, [[out[i, 0], out[i, 1], r]]), axis=0)
                placed = True
                break
        if not placed:
            raise SpawnError(
                f"spawn: could not place agent {i} (radius {r} m) without overlap after "
                f"{max_attempts} attempts; the free space is too crowded"
            )
    return out


def sample_agent_specs(
    rng: np.random.Generator,
    n: int,
    bounds: tuple[float, float, float, float],
    circles: FloatArray = EMPTY_CIRCLES,
    rects: FloatArray = EMPTY_RECTS,
    keep_out: FloatArray | None = None,
    model: str = "orca",
    radius_range: tuple[float, float] = (0.2, 0.3),
    speed_range: tuple[float, float] = (0.5, 1.2),
    on_arrival: Literal["stop", "loop", "pingpong", "new_goal"] = "new_goal",
    min_travel: float = 2.0,
    margin: float = 0.05,
) -> list[AgentSpec]:
    """``n`` pedestrians with free, mutually non-overlapping starts and goals.

    Radius [m] and preferred speed [m/s] are uniform in ``radius_range`` and
    ``speed_range`` (defaults: typical pedestrian values). Each goal is at least
    ``min_travel`` [m] from its start when such a point is found within the attempt budget
    (a goal is still guaranteed free). ``keep_out`` discs ``(K, 3)`` (the robot's start and
    goal) are avoided by starts and goals.
    """
    if n < 0:
        raise SpawnError(f"spawn: n must be >= 0, got {n}")
    if not (0 < radius_range[0] <= radius_range[1]):
        raise SpawnError(f"spawn: radius_range must be positive and ordered, got {radius_range}")
    if not (0 <= speed_range[0] <= speed_range[1]):
        raise SpawnError(f"spawn: speed_range must be >= 0 and ordered, got {speed_range}")
    radii = rng.uniform(radius_range[0], radius_range[1], size=n)
    speeds = rng.uniform(speed_range[0], speed_range[1], size=n)
    starts = sample_free_positions(rng, radii, bounds, circles, rects, keep_out, margin)
    goals = np.zeros((n, 2))
    taken = np.zeros((0, 3))
    for i in range(n):
        best = None
        for _ in range(20):
            g = sample_free_positions(
                rng, radii[i : i + 1], bounds, circles, rects, keep_out, margin, occupied=taken
            )[0]
            best = g
            if np.hypot(*(g - starts[i])) >= min_travel:
                break
        assert best is not None
        goals[i] = best
        taken = np.concatenate((taken, [[best[0], best[1], radii[i]]]), axis=0)
    return [
        AgentSpec(
            start=(float(starts[i, 0]), float(starts[i, 1])),
            waypoints=((float(goals[i, 0]), float(goals[i, 1])),),
            model=model,
            speed=float(speeds[i]),
            radius=float(radii[i]),
            on_arrival=on_arrival,
        )
        for i in range(n)
    ]
