"""Held-out evaluation of one planner on fixed scenario seeds (what the model cards report).

Training uses scenario seeds >= 10 000 and periodic evaluation 5 000-5 999, so seeds
``0 .. episodes-1`` are held out. This is the single-process, single-planner loop behind
``python -m navkit.learned.model_card`` (PathRL) and ``python -m
navkit.learned.velocity_planners`` (PPO, SAC, PSD); :mod:`navkit.evaluation` is the parallel,
resumable, multi-planner harness with confidence intervals.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from navkit.metrics import episode_metrics
from navkit.planning import Follower, Planner
from navkit.scenarios import make_scenario
from navkit.sim import run_episode


def summarise(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Aggregate :func:`navkit.metrics.episode_metrics` rows of one family.

    ``SUCC``, ``COLL``, ``TIMEOUT``: rates over all episodes. ``CUR`` [1/m], ``LEN`` [m],
    ``TIME`` [s], ``DTHETA`` [rad]: means over successful episodes (the paper's and
    :mod:`navkit.evaluation`'s convention; NaN when none succeeded). ``CUR_all`` and
    ``DTHETA_all``: means over all episodes. ``latency_ms``: mean planning latency."""
    ok = [r for r in rows if r["success"]]

    def mean(key: str, rs: list[dict[str, Any]]) -> float:
        return float(np.mean([float(r[key]) for r in rs])) if rs else math.nan

    return {
        "episodes": float(len(rows)),
        "SUCC": mean("success", rows),
        "COLL": mean("collision", rows),
        "TIMEOUT": float(np.mean([r["outcome"] == "timeout" for r in rows])) if rows else math.nan,
        "CUR": mean("curvature", ok),
        "LEN": mean("length", ok),
        "TIME": mean("time", ok),
        "DTHETA": mean("delta_theta", ok),
        "CUR_all": mean("curvature", rows),
        "DTHETA_all": mean("delta_theta", rows),
        "latency_ms": 1e3 * mean("latency_mean", rows),
    }


def evaluate(
    planner: Planner,
    families: list[str],
    episodes: int,
    first_seed: int = 0,
    follower: Follower | None = None,
    planner_id: str | None = None,
) -> dict[str, dict[str, float]]:
    """Run ``planner`` on seeds ``first_seed .. first_seed + episodes - 1`` of each family
    (every robot of a multi-robot scene counts as an episode) and :func:`summarise` each
    family; ``wall_s`` [s] is the family's wall time."""
    out: dict[str, dict[str, float]] = {}
    for fam in families:
        rows: list[dict[str, Any]] = []
        t0 = time.perf_counter()
        for s in range(first_seed, first_seed + episodes):
            sc = make_scenario(fam, s)
            eps = run_episode(
                sc, planner, follower, seed=s, planner_id=planner_id, record_scene=False
            )
            rows.extend(episode_metrics(ep) for ep in eps)
        out[fam] = {**summarise(rows), "wall_s": time.perf_counter() - t0}
    return out
