"""The held-out evaluation behind the model cards: harness episodes, the tables' aggregation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from navkit.evaluation.store import EpisodeStore
from navkit.learned import heldout

from navkit.scenarios import make_scenario
from navkit.seeds import split_seeds


def test_card_numbers_are_the_tables_numbers_on_the_test_seeds(tmp_path: Path) -> None:
    store = tmp_path / "episodes.sqlite"
    res = heldout.evaluate("straight", ["static4"], 8, store=store)
    with EpisodeStore(store, readonly=True) as st:
        rows = list(st.iter_rows(["straight"]))
    assert sorted(r["seed"] for r in rows) == split_seeds("test", 8, "static4")
    r = res["static4"]
    ok = [row for row in rows if row["success"]]
    assert r["n"] == 8 and r["succ"] == pytest.approx(len(ok) / 8)
    assert 0 < len(ok) < 8  # straight lines among 4 obstacles: some succeed, some collide
    # CUR, LEN, TIME, delta-theta over the successful episodes, collision rate over all
    for key, metric in (("cur", "curvature"), ("len", "length"), ("dtheta", "delta_theta")):
        assert r[key] == pytest.approx(np.mean([row["metrics"][metric] for row in ok]))
    assert r["collision"] == pytest.approx(np.mean([row["metrics"]["collision"] for row in rows]))
    assert r["succ_low"] < r["succ"] < r["succ_high"]  # the Wilson interval
    assert r["cur_low"] <= r["cur"] <= r["cur_high"]


def test_straight_planner_in_empty_scenes_matches_the_straight_line() -> None:
    r = heldout.evaluate("straight", ["empty"], 3)["empty"]
    assert r["n"] == 3 and r["succ"] == 1.0 and r["collision"] == 0.0
    # Driven length is at least the start-goal distance minus the goal tolerance (0.2 m).
    dists = [
        float(np.hypot(*np.subtract(sc.robots[0].goal[:2], sc.robots[0].start[:2])))
        for sc in (make_scenario("empty", s) for s in split_seeds("test", 3, "empty"))
    ]
    assert r["len"] >= np.mean(dists) - 0.2 - 1e-9
    assert math.isfinite(r["latency_mean_ms"]) and r["latency_mean_ms"] > 0


def test_a_later_offset_evaluates_other_test_seeds(tmp_path: Path) -> None:
    store = tmp_path / "s.sqlite"
    heldout.evaluate("straight", ["empty"], 2, start=200, store=store)
    with EpisodeStore(store, readonly=True) as st:
        assert sorted(r["seed"] for r in st.iter_rows()) == [200, 201]


def test_validation_split_evaluates_validation_seeds(tmp_path: Path) -> None:
    store = tmp_path / "v.sqlite"
    heldout.evaluate("straight", ["empty"], 2, store=store, split="validation")
    with EpisodeStore(store, readonly=True) as st:
        seeds = sorted(r["seed"] for r in st.iter_rows())
    assert seeds == split_seeds("validation", 2, "empty") and min(seeds) >= 5000


def test_a_card_records_only_test_seeds(capsys: pytest.CaptureFixture[str]) -> None:
    from navkit.learned import model_card

    with pytest.raises(SystemExit) as exc:
        model_card.main(["evaluate", "pathrl/default", "--split", "validation", "--record", "X"])
    assert exc.value.code == 2
    assert "a card records test seeds" in capsys.readouterr().err
