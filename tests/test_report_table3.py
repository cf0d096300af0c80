"""The report's Table III on the shipped maps' routes, and the rebuild of named experiments
(``python -m navkit.evaluation.reports --only table3``) that leaves the rest of the page."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from navkit.evaluation import reports as rp
from navkit.evaluation.report_experiments import (
    PAPER_TABLE3,
    TABLE3_CROWD_ROUTES,
    TABLE3_STATIC_ROUTES,
    TableSpec,
)
from navkit.evaluation.report_page import splice_sections

from navkit.config import NavkitError
from navkit.scenarios import make_scenario


def _table3() -> TableSpec:
    return next(t for t in rp.default_tables() if t.id == "table3")


def test_table3_runs_8_static_and_4_crowded_map_routes_5_times_each() -> None:
    t3 = _table3()
    assert len(TABLE3_STATIC_ROUTES) == 8 and len(TABLE3_CROWD_ROUTES) == 4
    assert set(t3.scenarios) == set(TABLE3_STATIC_ROUTES) | set(TABLE3_CROWD_ROUTES)
    assert len(t3.scenarios) == 12
    assert rp._table_episodes(t3, rp.ReportConfig()) == 5
    assert rp._table_episodes(t3, rp.ReportConfig(episodes=1000)) == 5
    assert t3.store == "long"  # collisions counted, the run continued
    assert set(t3.methods.values()) == set(rp.METHODS.values())  # PathRL, TEB and the rest
    routes: dict[bool, set[object]] = {True: set(), False: set()}
    for name in t3.scenarios:
        sc = make_scenario(name, 0)
        assert sc.map is not None and sc.route == "auto", name
        crowd = [a for a in sc.agents if a.model == "social_force"]
        is_crowd = name in TABLE3_CROWD_ROUTES
        if is_crowd:
            assert 25 <= len(crowd) == len(sc.agents) <= 35, name
        else:
            assert not sc.agents, name
        routes[is_crowd].add((sc.map, sc.robots))
        # The seed varies the run, not the route.
        assert make_scenario(name, 7).robots == sc.robots
    assert len(routes[False]) == 8 and len(routes[True]) == 4  # distinct routes


def test_table3_paper_cells_are_per_run_collisions() -> None:
    t3 = _table3()
    static = t3.paper[("map_routes_static", "PathRL")]
    crowd = t3.paper[("map_routes_crowd", "TEB")]
    assert static["NCOLL"] == pytest.approx(
        PAPER_TABLE3[("long_routes_static", "PathRL")]["NCOLL"] / 40
    )
    assert crowd["NCOLL"] == pytest.approx(PAPER_TABLE3[("long_routes", "TEB")]["NCOLL"] / 20)
    assert static["SUCC"] == PAPER_TABLE3[("long_routes_static", "PathRL")]["SUCC"]
    assert "NCOLL" not in t3.not_comparable


_PAGE = """# report

## Which of the paper's claims hold here

- **PathRL has the highest success rate of the DRL methods (Table I)**: holds here.
- **PathRL succeeds more often than TEB on long routes (Table III)**: old verdict.

## Table I: performance

| a | b |

Files: `table1.csv`, `table1.md`, `table1.tex`.

## Table III: old long routes

old numbers

Files: `table3.csv`, `table3.md`, `table3.tex`.

## Speed robustness

speed text
"""


def test_only_rebuilds_table3_and_leaves_the_rest_of_the_page(tmp_path: Path) -> None:
    t3 = _table3()
    small = dataclasses.replace(
        t3,
        methods={"PathRL": "straight", "TEB": "straight:spacing=0.1"},
        scenarios=("hall_route0", "office_route1"),
    )
    cfg = rp.ReportConfig(episodes=3, long_episodes=2, tables=(rp.default_tables()[0], small))
    out, cache = tmp_path / "reports", tmp_path / "cache"
    out.mkdir()
    (out / "README.md").write_text(_PAGE)
    (out / "table1.csv").write_text("kept\n")
    res = rp.build_reports(
        cfg,
        out,
        cache,
        workers=0,
        progress=False,
        figures=False,
        only=("table3",),
        command="python -m navkit.evaluation.reports --only table3",
    )
    assert [lg.ran for lg in res["logs"]] == [2 * 2 * 2]  # 2 methods x 2 routes x 2 runs
    page = (out / "README.md").read_text()
    before = _PAGE.split("## Table III: old long routes")[0]
    assert page.startswith(before.split("- **PathRL succeeds")[0])
    assert "## Table I: performance\n\n| a | b |\n\nFiles: `table1.csv`" in page
    assert page.rstrip().endswith("## Speed robustness\n\nspeed text")
    assert "old numbers" not in page and "old verdict" not in page
    assert f"## {t3.title}" in page
    assert "- **PathRL succeeds more often than TEB on long routes (Table III)**: " in page
    assert "Built on its own by `python -m navkit.evaluation.reports --only table3` at git " in page
    assert "s wall time" in page
    assert "| Map routes, static (8 routes) | PathRL | 4 |" in page  # 2 routes x 2 runs pooled
    assert "| hall_route0 | Map routes, static (8 routes) | 2/2 (0) | 2/2 (0) |" in page
    assert (out / "table1.csv").read_text() == "kept\n"  # other experiments' files untouched
    for name in ("table3.csv", "table3_routes.md", "table3.provenance.json"):
        assert (out / name).stat().st_size > 0
    # Again: everything is cached, the section is rebuilt in place, not added twice.
    res2 = rp.build_reports(
        cfg, out, cache, workers=0, progress=False, figures=False, only=("table3",)
    )
    assert [lg.ran for lg in res2["logs"]] == [0]
    page2 = (out / "README.md").read_text()
    assert page2.count(f"## {t3.title}") == 1 and page2.count("## Table I:") == 1
    with pytest.raises(NavkitError, match="--only: unknown experiment"):
        rp.build_reports(cfg, out, cache, workers=0, progress=False, only=("table9",))


def test_splice_inserts_a_new_section_after_the_table_before_it() -> None:
    page = splice_sections(
        _PAGE, {"table3_open": "## Open\n\nopen"}, ["table1", "table3", "table3_open"], []
    )
    assert page.index("## Table III: old") < page.index("## Open") < page.index("## Speed")
    assert page.count("## ") == _PAGE.count("## ") + 1


def test_wall_estimate_counts_table3_at_its_fixed_runs() -> None:
    rows = [
        {"planner": "a", "scenario": name, "seed": i, "episode": i, "wall_s": 2.0}
        for name in ("hall_route0", "long_routes")
        for i in range(3)
    ]
    est = rp.estimate_wall([("long", rows)], 1, (1000,), {"hall_route0": 5})
    assert est["1000"] == pytest.approx(2.0 * 5 + 2.0 * 100)  # 5 runs; 1000 // 10 otherwise
