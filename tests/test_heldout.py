"""Tests of the held-out evaluation loop and its summary (the model cards' numbers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit import heldout
from navkit.registry import make_planner
from navkit.scenarios import make_scenario


def _row(success: bool, outcome: str, cur: float, dth: float, length: float) -> dict[str, object]:
    return {
        "success": success,
        "collision": outcome.startswith("collision"),
        "outcome": outcome,
        "curvature": cur,
        "length": length,
        "time": length / 0.5,
        "delta_theta": dth,
        "latency_mean": 0.002,
    }


def test_summary_separates_success_means_from_all_episode_means() -> None:
    rows = [
        _row(True, "success", 0.2, 0.01, 5.0),
        _row(True, "success", 0.4, 0.03, 7.0),
        _row(False, "collision_static", 1.0, 0.20, 1.0),
        _row(False, "timeout", 0.0, 0.00, 0.0),
    ]
    s = heldout.summarise(rows)  # type: ignore[arg-type]
    assert s["episodes"] == 4 and s["SUCC"] == 0.5
    assert s["COLL"] == 0.25 and s["TIMEOUT"] == 0.25
    assert s["CUR"] == pytest.approx(0.3) and s["DTHETA"] == pytest.approx(0.02)
    assert s["LEN"] == pytest.approx(6.0) and s["TIME"] == pytest.approx(12.0)
    assert s["CUR_all"] == pytest.approx(0.4) and s["DTHETA_all"] == pytest.approx(0.06)
    assert s["latency_ms"] == pytest.approx(2.0)
    none = heldout.summarise([rows[2]])  # type: ignore[list-item]
    assert none["SUCC"] == 0.0 and math.isnan(none["CUR"]) and none["CUR_all"] == 1.0


def test_straight_planner_in_empty_scenes_matches_the_straight_line() -> None:
    res = heldout.evaluate(make_planner("straight"), ["empty"], 3)
    r = res["empty"]
    assert r["episodes"] == 3 and r["SUCC"] == 1.0 and r["COLL"] == 0.0
    # Driven length is at least the start-goal distance minus the goal tolerance (0.2 m).
    dists = [
        float(np.hypot(*np.subtract(sc.robots[0].goal[:2], sc.robots[0].start[:2])))
        for sc in (make_scenario("empty", s) for s in range(3))
    ]
    assert r["LEN"] >= np.mean(dists) - 0.2 - 1e-9
    assert r["wall_s"] > 0
