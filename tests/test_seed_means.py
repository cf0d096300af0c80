"""Several training seeds of a method: finding them, and the report's mean-over-seeds rows."""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import pytest
from navkit.evaluation.seed_means import combine_seeds
from navkit.evaluation.tables import DEFAULT_METRICS, build_table, format_markdown, table_records
from navkit.learned.model_store import seed_model_name, seed_of_model

from navkit.registry import format_spec, parse_spec, seed_specs


def _touch(root: Path, name: str) -> None:
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "model.zip").write_bytes(b"x")


@pytest.fixture
def store(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A model store with pathrl/default and its seeds 1, 2 and 4 (not 3), and
    pathrl/max-speed-0.2 with seed 1, in place of the shipped models."""
    # The PathRL planner resolves its DEFAULT_CHECKPOINT once, at import: imported first
    # under the patched root below (seed_specs can import it), that constant would name this
    # test's folder for the rest of the worker's tests.
    import navkit.learned.pathrl_planner  # noqa: F401
    from navkit.learned import model_store

    for name in (
        "pathrl/default",
        "pathrl/default-seed1",
        "pathrl/default-seed2",
        "pathrl/default-seed4",
        "pathrl/max-speed-0.2",
        "pathrl/max-speed-0.2-seed1",
        "sac/default",
    ):
        _touch(tmp_path, name)
    monkeypatch.setattr(model_store, "STORE_ROOT", tmp_path)
    return tmp_path


def test_seed_specs_lists_the_shipped_seeds_up_to_the_first_gap(store: Path) -> None:
    assert seed_specs("pathrl") == (
        "pathrl",
        "pathrl:checkpoint=pathrl/default-seed1",
        "pathrl:checkpoint=pathrl/default-seed2",
    )
    # the other options stay; an alias of the report names the same model
    assert seed_specs("pathrl:checkpoint=speed02,speed_from_robot=true") == (
        "pathrl:checkpoint=speed02,speed_from_robot=true",
        "pathrl:checkpoint=pathrl/max-speed-0.2-seed1,speed_from_robot=true",
    )


@pytest.mark.parametrize(
    "spec",
    [
        "teb",
        "straight:spacing=0.1",
        "sac",
        "pathrl:checkpoint=pathrl/default-seed1",
        "pathrl:checkpoint=some/folder",
        "nosuch_planner",
    ],
)
def test_seed_specs_of_a_model_without_seeds_or_no_model_is_the_spec(
    store: Path, spec: str
) -> None:
    assert seed_specs(spec) == (spec,)


def test_seed_model_name() -> None:
    assert seed_model_name("pathrl/default", 0) == "pathrl/default"
    assert seed_model_name("pathrl/default", 2) == "pathrl/default-seed2"
    with pytest.raises(ValueError, match="seed"):
        seed_model_name("pathrl/default", -1)
    for name, seed in [("pathrl/default", 0), ("sac/max-speed-0.2", 3), ("ppo/a-seed1", 12)]:
        assert seed_of_model(seed_model_name(name, seed)) == (name, seed)
    assert seed_of_model("pathrl/seedling") == ("pathrl/seedling", 0)


def test_shipped_specs_round_trip() -> None:
    assert format_spec(*parse_spec("pathrl:checkpoint=a,shield=true")) == (
        "pathrl:checkpoint=a,shield=true"
    )
    assert format_spec("teb", {}) == "teb"


def _row(planner: str, episode: int, success: bool, curvature: float) -> dict[str, Any]:
    return {
        "scenario": "static16",
        "planner": planner,
        "follower": "pure_pursuit",
        "seed": episode,
        "episode": episode,
        "robot": 0,
        "outcome": "success" if success else "collision",
        "success": success,
        "metrics": {"curvature": curvature, "length": 5.0, "time": 10.0, "delta_theta": 0.01},
        "latencies": [0.001 * (1 + episode % 3)],
    }


def test_mean_over_seeds_and_the_spread_between_them() -> None:
    # seed 0: 8/10 successes, CUR 0.5; seed 1: 6/10, CUR 0.7; seed 2: 10/10, CUR 0.6
    rows = []
    for spec, wins, cur in (
        ("m", 8, 0.5),
        ("m:checkpoint=s1", 6, 0.7),
        ("m:checkpoint=s2", 10, 0.6),
    ):
        rows += [_row(spec, e, e < wins, cur) for e in range(10)]
    rows += [_row("other", e, e < 5, 0.9) for e in range(4)]
    per_seed = build_table(rows, metrics=DEFAULT_METRICS, n_resamples=200)
    seeds = {"m": ("m", "m:checkpoint=s1", "m:checkpoint=s2"), "other": ("other",)}
    table = combine_seeds(per_seed, seeds)
    assert [r.planner for r in table.rows] == ["m", "other"]
    m, other = table.rows
    assert (m.n, m.n_seeds) == (30, 3)
    assert m.succ.estimate == pytest.approx(0.8)
    assert (m.succ.low, m.succ.high) == pytest.approx((0.6, 1.0))
    assert m.metrics["CUR"].estimate == pytest.approx(0.6)
    assert (m.metrics["CUR"].low, m.metrics["CUR"].high) == pytest.approx((0.5, 0.7))
    assert m.metrics["CUR"].n == 8 + 6 + 10  # successful episodes of all seeds
    assert m.latency_p95_ms == max(r.latency_p95_ms for r in per_seed.rows[:3])
    # a method of one seed keeps its own row: a Wilson interval around 4/4 successes
    assert other == per_seed.rows[3] and other.n_seeds == 1 and other.succ.low < 1.0
    md = format_markdown(table)
    assert "| static16 | m | 30 (3 seeds) | 0.800 {0.600, 1.000} |" in md
    assert "| other | 4 | 1.000 [" in md
    rec = table_records(table)
    assert [r["n_seeds"] for r in rec] == [3, 1]


def test_a_seed_missing_in_a_scenario_is_left_out_of_that_scenario() -> None:
    rows = [_row("m", e, e < 5, 0.5) for e in range(10)]
    rows += [_row("m:checkpoint=s1", e, True, 0.5) for e in range(10)]
    rows += [{**_row("m", e, True, 0.5), "scenario": "static24"} for e in range(6)]
    per_seed = build_table(rows, metrics=DEFAULT_METRICS, n_resamples=200)
    table = combine_seeds(per_seed, {"m": ("m", "m:checkpoint=s1")})
    by = {r.scenario: r for r in table.rows}
    assert by["static16"].n_seeds == 2 and by["static16"].succ.estimate == pytest.approx(0.75)
    assert by["static24"].n_seeds == 1 and by["static24"].n == 6


def test_report_rows_are_seed_means_with_a_per_seed_companion(tmp_path: Path) -> None:
    """A method with several seeds: the report runs every seed, Table I's row is their mean,
    ``table1_seeds.*`` has one row per seed, the page says how many seeds the row has, and
    the speed figure's numbers are seed means too."""
    from navkit.evaluation import reports as rp

    t1 = rp.default_tables()[0]
    seeds = ("straight", "straight:spacing=0.1", "straight:spacing=0.3")
    cfg = rp.ReportConfig(
        episodes=4,
        speed_episodes=2,
        tables=(
            dataclasses.replace(
                t1,
                methods={"PathRL": "straight", "TEB": "straight:spacing=0.2"},
                scenarios=("static16",),
            ),
        ),
        speed_models={"PathRL": "straight"},
        speed_scenarios=("static16",),
        speeds=(0.4,),
        trajectory_seeds=1,
        gallery_max=1,
        model_seeds={"straight": seeds},
    )
    out = tmp_path / "out"
    rp.build_reports(cfg, out, tmp_path / "cache", workers=0, progress=False, figures=False)
    per_seed = list(csv.DictReader((out / "table1_seeds.csv").open()))
    mean = list(csv.DictReader((out / "table1.csv").open()))
    path = [r for r in per_seed if r["planner"].startswith("PathRL")]
    assert [r["planner"] for r in path] == ["PathRL (seed 0)", "PathRL (seed 1)", "PathRL (seed 2)"]
    succ = [float(r["succ"]) for r in path]
    row = next(r for r in mean if r["planner"] == "PathRL")
    assert int(row["n_seeds"]) == 3 and int(row["n"]) == 12
    assert float(row["succ"]) == pytest.approx(sum(succ) / 3)
    assert float(row["succ_low"]) == pytest.approx(min(succ))
    assert float(row["succ_high"]) == pytest.approx(max(succ))
    teb = next(r for r in mean if r["planner"] == "TEB")
    assert int(teb["n_seeds"]) == 1 and int(teb["n"]) == 4
    page = (out / "README.md").read_text()
    assert "| PathRL | 12 (3 seeds) |" in page and "`table1_seeds.md`" in page
    speed = list(csv.DictReader((out / "speed_robustness.csv").open()))
    assert [int(p["n_seeds"]) for p in speed] == [3] and int(speed[0]["n"]) == 6
