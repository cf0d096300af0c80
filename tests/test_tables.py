"""The results table on a tiny synthetic store, against hand-computed values."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.stats import wilson_interval
from navkit.evaluation.store import (
    ERROR_OUTCOME,
    EpisodeResult,
    EpisodeStore,
    RobotResult,
    RunKey,
)
from navkit.evaluation.tables import (
    build_table,
    format_csv,
    format_latex,
    format_markdown,
    format_pairwise,
    format_terminal,
    pairwise_tests,
    write_outputs,
)

PROV = collect_provenance(object(), object())

# planner -> per episode: (success, curvature, length, time, delta_theta, n_collisions,
#                          latencies [s]); None = the episode raised
EPISODES: dict[str, list[tuple[Any, ...] | None]] = {
    "A": [
        (True, 0.5, 4.0, 8.0, 0.01, 0, [0.001, 0.002]),
        (True, 0.7, 5.0, 9.0, 0.02, 0, [0.003]),
        (False, 2.0, 9.0, 3.0, 0.30, 1, []),
        (True, 0.9, 6.0, 10.0, 0.03, 0, [0.004]),
        None,
    ],
    "b_planner": [
        (True, 0.4, 4.5, 8.5, 0.01, 0, [0.010]),
        (False, 1.0, 2.0, 2.0, 0.10, 2, [0.010]),
        (True, 0.6, 5.5, 9.5, 0.02, 0, [0.020]),
        (True, 0.8, 6.5, 10.5, 0.02, 0, [0.030]),
        (True, 0.2, 3.0, 6.0, 0.00, 0, [0.040]),
    ],
}


@pytest.fixture
def rows(tmp_path: Path) -> list[dict[str, Any]]:
    with EpisodeStore(tmp_path / "s.sqlite") as st:
        for planner, eps in EPISODES.items():
            for i, e in enumerate(eps):
                key = RunKey(planner, "pp", "static16", 100 + i, i)
                if e is None:
                    res = EpisodeResult(
                        key,
                        [RobotResult(0, ERROR_OUTCOME, False, {}, error="boom")],
                        0.1,
                        error="boom",
                    )
                else:
                    ok, cur, ln, t, dth, nc, lat = e
                    res = EpisodeResult(
                        key,
                        [
                            RobotResult(
                                0,
                                "success" if ok else "collision_static",
                                ok,
                                {
                                    "curvature": cur,
                                    "length": ln,
                                    "time": t,
                                    "delta_theta": dth,
                                    "n_collisions": nc,
                                },
                                np.array(lat, np.float32),
                            )
                        ],
                        0.1,
                    )
                st.append(res, PROV)
        return list(st.iter_rows())


def test_table_values_by_hand(rows: list[dict[str, Any]]) -> None:
    t = build_table(rows, planners=["A", "b_planner"])
    a, b = t.rows
    # the episode that ended in an error is not a result: N 4, shown as not counted
    assert (a.planner, a.n, a.n_errors, a.n_not_counted) == ("A", 4, 0, 1)
    assert (b.n, b.n_not_counted) == (5, 0)
    # SUCC over the 4 results: 3/4 (the error is neither a success nor a failure)
    assert a.succ.estimate == pytest.approx(0.75)
    w = wilson_interval(3, 4)
    assert (a.succ.low, a.succ.high) == pytest.approx((w.low, w.high))
    # over successful episodes 0, 1, 3
    assert a.metrics["LEN"].estimate == pytest.approx(5.0) and a.metrics["LEN"].n == 3
    assert a.metrics["CUR"].estimate == pytest.approx(0.7)
    assert a.metrics["TIME"].estimate == pytest.approx(9.0)
    assert a.metrics["dtheta"].estimate == pytest.approx(0.02)
    # NCOLL over the episodes that ran (not the crashed one): 1/4
    assert a.metrics["NCOLL"].estimate == pytest.approx(0.25) and a.metrics["NCOLL"].n == 4
    # latency over every planning call: 1, 2, 3, 4 ms -> mean 2.5, p95 (linear) 3.85
    assert a.latency_mean_ms == pytest.approx(2.5, abs=1e-4)
    assert a.latency_p95_ms == pytest.approx(3.85, abs=1e-4)
    assert a.n_plans == 4
    assert b.succ.estimate == pytest.approx(0.8)
    assert b.metrics["LEN"].estimate == pytest.approx((4.5 + 5.5 + 6.5 + 3.0) / 4)
    assert b.metrics["NCOLL"].estimate == pytest.approx(0.4)
    for r in (a, b):
        for name, iv in r.metrics.items():
            assert iv.low <= iv.estimate <= iv.high, name


def test_table_is_deterministic_and_cell_independent(rows: list[dict[str, Any]]) -> None:
    t1 = build_table(rows, planners=["A", "b_planner"])
    t2 = build_table(rows, planners=["A", "b_planner"])
    only_b = build_table([r for r in rows if r["planner"] == "b_planner"])
    assert format_csv(t1) == format_csv(t2)
    assert t1.rows[1].metrics == only_b.rows[0].metrics


def test_pairwise_by_hand(rows: list[dict[str, Any]]) -> None:
    pw = {r.metric: r.test for r in pairwise_tests(rows, "A")}
    # episode 4 (A's error) is no pair; b_planner succeeds alone on episode 2 (b = 1), A alone
    # on episode 1 (c = 1): exact McNemar p = P(|X - 1| >= 0), X ~ Bin(2, 1/2) = 1
    s = pw["SUCC"]
    assert (s.n, s.statistic, s.p_value) == (4, 1.0, pytest.approx(1.0))
    assert s.estimate == pytest.approx(0.0)
    # LEN on the episodes where both succeeded (0 and 3): differences 0.5 and 0.5
    ln = pw["LEN"]
    assert ln.n == 2 and ln.estimate == pytest.approx(0.5)
    assert (ln.low, ln.high) == pytest.approx((0.5, 0.5))
    # NCOLL over the 4 episodes both ran: b - a = 0, 2, -1, 0
    assert pw["NCOLL"].n == 4 and pw["NCOLL"].estimate == pytest.approx(0.25)
    with pytest.raises(Exception, match="reference"):
        pairwise_tests(rows, "nosuch")


def test_formats(rows: list[dict[str, Any]], tmp_path: Path) -> None:
    t = build_table(rows, planners=["A", "b_planner"])
    text = format_terminal(t)
    assert "0.750 [" in text and "SUCC [95% CI]" in text and "0 +1 not counted" in text
    md = format_markdown(t).splitlines()
    assert len(md) == 4 and md[0].startswith("| scenario | planner | N |")
    tex = format_latex(t)
    assert r"b\_planner" in tex and r"\begin{tabular}" in tex and r"\bottomrule" in tex
    recs = list(csv.DictReader(io.StringIO(format_csv(t))))
    assert float(recs[0]["succ"]) == pytest.approx(0.75) and recs[0]["n_not_counted"] == "1"
    assert float(recs[0]["len"]) == pytest.approx(5.0) and recs[0]["len_n"] == "3"
    assert float(recs[0]["latency_p95_ms"]) == pytest.approx(3.85, abs=1e-4)
    pw = pairwise_tests(rows, "A")
    assert "McNemar exact" in format_pairwise(pw)
    written = write_outputs(t, pw, tmp_path / "out")
    assert {p.name for p in written} == {
        "table.csv",
        "table.md",
        "table.tex",
        "table_pairwise.csv",
        "table_pairwise.md",
    }


def test_empty_success_set_prints_na() -> None:
    rows = [
        {
            "scenario": "s",
            "planner": "p",
            "follower": "f",
            "seed": 1,
            "episode": 0,
            "robot": 0,
            "outcome": "timeout",
            "success": False,
            "metrics": {"length": 1.0, "n_collisions": 0},
            "latencies": np.zeros(0),
        }
    ]
    t = build_table(rows)
    r = t.rows[0]
    assert r.succ.estimate == 0.0 and math.isnan(r.metrics["LEN"].estimate)
    assert "n/a" in format_terminal(t) and math.isnan(r.latency_mean_ms)
