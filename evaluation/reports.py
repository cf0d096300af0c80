"""``make reports``: regenerate ``reports/`` (the paper's tables and figures) from scratch.

::

    python -m navkit.evaluation.reports [--episodes 1000] [--workers N] [--out reports]
                                        [--cache runs/reports] [--executor local|ray]
                                        [--address auto|HOST:6379|local]

Experiments (each a paired manifest run through the harness, cached in SQLite stores under
``--cache``; a second run finds every episode stored and only redraws):

* Table I: SUCC, CUR, LEN, TIME of PPO, SAC, PSD, PathRL (+ TEB, OMPL) on static16,
  static24, dyn4x4, ped6, agents8.
* Table II: delta-theta on static24, dyn4x4, agents8 (the same episodes as Table I).
* Speed robustness: SUCC and CUR of each learned method's 0.2 m/s model tested with the
  robot's maximum speed at 0.2, 0.4, 0.6, 0.8 m/s (scenario variants
  ``family@max_speed=v``, same scenes at every speed; the policies' outputs scale to the
  tested maximum, planner option ``speed_from_robot``), static16 and agents8.
* Table III: PathRL vs TEB on long routes, collisions counted and the run continued
  (``stop_on_collision=False``): SUCC, NCOLL, TIME.
* Tables IV and V, ablations: path- vs sensor-based frames (dyn4x4); with and without
  the straightness reward (static24, dyn4x4).
* Tables VI and VII, ours: PathRL's Bézier action maps and followers (static16, static24,
  dyn4x4); the default policy with and without the host-side path shield, beside TEB
  (static16, static24, dyn4x4, agents8).
* Trajectory figures: every method on the same first seeds of each Table I scenario.
* Failure gallery: failed episodes replayed deterministically to PNG, grouped by cause
  (at most ``--gallery-max`` per cause x planner x scenario; ``failures.csv`` lists all).

A method whose planner cannot be made (unknown id, missing checkpoint, import error) is
skipped and listed as *not available* with the reason, never a crash. The report page
``README.md`` shows every table with the paper's number beside ours and says, cell by cell,
whether the paper's value lies inside our 95 % interval.

The build is split by concern: :mod:`~navkit.evaluation.report_paper` (the paper's
reference numbers), :mod:`~navkit.evaluation.report_experiments` (the experiment
definitions, availability and running), :mod:`~navkit.evaluation.report_figures` (figures
and the failure gallery) and :mod:`~navkit.evaluation.report_page` (page assembly); this
module runs them in order and is the command-line entry point.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from navkit.evaluation.compare_cli import add_executor_arguments, executor_from_args
from navkit.evaluation.harness import CoreRunner, EpisodeRunner, Executor, default_workers
from navkit.evaluation.manifest import build_manifest
from navkit.evaluation.provenance import dependency_versions, git_state
from navkit.evaluation.report_experiments import (
    ABLATION_ACTION_MAP,
    ABLATION_FRAMES,
    ABLATION_REWARD,
    SHIELD,
    SPEED_MODELS,
    SPEEDS,
    Availability,
    ExperimentLog,
    ReportConfig,
    TableSpec,
    _metric_specs,
    _relabel,
    _rows_for,
    _run,
    check_availability,
    default_tables,
    estimate_wall,
)
from navkit.evaluation.report_figures import (
    CAUSES,
    failure_gallery,
    speed_figure,
    trajectory_figures,
)
from navkit.evaluation.report_page import (
    _gallery_md,
    _page,
    _trajectory_md,
    claims,
    gallery_section,
    speed_section,
    table_markdown,
    table_section,
    trajectory_section,
)
from navkit.evaluation.report_paper import (
    LEARNED,
    METHODS,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    PAPER_TABLE4,
    PAPER_TABLE5,
    SCEN_LABELS,
    PaperCells,
)
from navkit.evaluation.store import EpisodeStore
from navkit.evaluation.tables import ResultsTable, build_table, pairwise_tests, write_outputs

from navkit.cli import guarded, nonnegative_int, positive_int
from navkit.io import OutputPathError, check_output_dir

__all__ = [
    "ABLATION_ACTION_MAP",
    "ABLATION_FRAMES",
    "ABLATION_REWARD",
    "CAUSES",
    "LEARNED",
    "METHODS",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "PAPER_TABLE4",
    "PAPER_TABLE5",
    "SCEN_LABELS",
    "SHIELD",
    "SPEEDS",
    "SPEED_MODELS",
    "Availability",
    "ExperimentLog",
    "PaperCells",
    "ReportConfig",
    "TableSpec",
    "build_reports",
    "check_availability",
    "claims",
    "default_tables",
    "estimate_wall",
    "failure_gallery",
    "main",
    "speed_figure",
    "table_markdown",
    "trajectory_figures",
]


def build_reports(
    cfg: ReportConfig,
    out: Path,
    cache: Path,
    *,
    workers: int | None = None,
    runner_main: EpisodeRunner | None = None,
    runner_long: EpisodeRunner | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    figures: bool = True,
) -> dict[str, Any]:
    """Run (or resume) every experiment and write the report to ``out``."""
    t_start = time.perf_counter()
    n_workers = default_workers() if workers is None else workers
    speed_eps = cfg.speed_episodes or max(20, cfg.episodes // 5)
    long_eps = cfg.long_episodes or max(20, cfg.episodes // 10)
    all_specs = [s for t in cfg.tables for s in t.methods.values()]
    all_specs += list(cfg.speed_models.values())
    speed_variants = [f"{s}@max_speed={v:g}" for s in cfg.speed_scenarios for v in cfg.speeds]
    all_scen = [s for t in cfg.tables for s in t.scenarios] + speed_variants
    for path, flag in ((out, "--out"), (cache, "--cache")):
        check_output_dir(path, flag, create=False)
    for name in ("main.sqlite", "long.sqlite"):
        if (cache / name).is_dir():
            raise OutputPathError(f"--cache {str(cache)!r}: {name} is a directory, not a store")
    av = check_availability(all_specs, all_scen, cfg.follower, cfg.skip)
    check_output_dir(out, "--out")
    check_output_dir(cache, "--cache")
    runner_main = runner_main or CoreRunner(stop_on_collision=True)
    runner_long = runner_long or CoreRunner(stop_on_collision=False)
    logs: list[ExperimentLog] = []
    tables: dict[str, ResultsTable] = {}
    sections: list[str] = []
    all_rows: list[tuple[str, list[dict[str, Any]]]] = []
    labels: dict[str, str] = {}
    with EpisodeStore(cache / "main.sqlite") as main, EpisodeStore(cache / "long.sqlite") as lng:
        stores = {"main": main, "long": lng}
        for t in cfg.tables:
            runs = [av.runs[s] for s in dict.fromkeys(t.methods.values()) if s in av.runs]
            scen = [s for s in t.scenarios if s not in av.missing_scenarios]
            eps = long_eps if t.store == "long" else cfg.episodes
            runner = runner_long if t.store == "long" else runner_main
            logs.append(
                _run(
                    t.id,
                    stores[t.store],
                    scen,
                    eps,
                    runs,
                    runner,
                    n_workers,
                    executor,
                    cfg.seed,
                    progress,
                )
            )
            specs = [r.planner for r in runs]
            rows = _rows_for(stores[t.store], specs, scen, eps, cfg.seed)
            all_rows.append((t.store, rows))
            inv: dict[str, str] = {}
            for label, spec in t.methods.items():
                inv.setdefault(spec, label)
                labels.setdefault(spec, label)
            table = build_table(
                rows,
                scenarios=scen,
                planners=specs,
                metrics=_metric_specs(t.columns),
                n_resamples=cfg.n_resamples,
                seed=cfg.seed,
            )
            pw = None
            ref = t.methods.get("PathRL") or next(iter(t.methods.values()))
            if ref in specs and len(specs) > 1:
                pw = pairwise_tests(
                    rows,
                    ref,
                    scenarios=scen,
                    planners=specs,
                    metrics=_metric_specs(t.columns),
                    n_resamples=cfg.n_resamples,
                    seed=cfg.seed,
                )
                for p in pw:
                    p.planner, p.reference = (
                        inv.get(p.planner, p.planner),
                        inv.get(p.reference, p.reference),
                    )
            _relabel(table, inv)
            write_outputs(table, pw, out, stem=t.id, caption=t.title)
            tables[t.id] = table
            md, verdicts = table_markdown(t, table, av)
            sections.append(table_section(t, md, verdicts, bool(pw)))
        # speed robustness
        sp_runs = [av.runs[s] for s in cfg.speed_models.values() if s in av.runs]
        logs.append(
            _run(
                "speed",
                main,
                speed_variants,
                speed_eps,
                sp_runs,
                runner_main,
                n_workers,
                executor,
                cfg.seed,
                progress,
            )
        )
        sp_rows = _rows_for(main, [r.planner for r in sp_runs], speed_variants, speed_eps, cfg.seed)
        pts = speed_figure(
            sp_rows, cfg.speed_models, cfg.speed_scenarios, cfg.speeds, out / "speed_robustness.png"
        )
        _write_csv(out / "speed_robustness.csv", pts)
        sp_missing = [
            f"{m} (`{s}`): {av.missing[s]}" for m, s in cfg.speed_models.items() if s in av.missing
        ]
        sections.append(speed_section(cfg.speeds, speed_eps, sp_missing))
        # figures
        traj_md, gallery_md = "", ""
        mismatches = 0
        if figures and cfg.tables:
            t1 = cfg.tables[0]
            m1 = build_manifest(
                [s for s in t1.scenarios if s not in av.missing_scenarios],
                cfg.trajectory_seeds,
                cfg.seed,
            )
            made = trajectory_figures(
                t1, av, [(e.scenario, e.seed) for e in m1], out / "trajectories"
            )
            traj_md = _trajectory_md(made)
            fail_rows: list[dict[str, Any]] = []
            stop: dict[str, bool] = {}
            for store_name, rows in all_rows:
                for r in rows:
                    stop[r["planner"] + "|" + r["scenario"]] = store_name != "long"
                fail_rows += rows
            seen = set()
            uniq = []
            for r in fail_rows:
                k = (r["planner"], r["scenario"], r["seed"], r["episode"], r["robot"])
                if k not in seen:
                    seen.add(k)
                    uniq.append(r)
            listed, mismatches = failure_gallery(
                uniq, labels, cfg.gallery_max, out / "failures", stop
            )
            _write_csv(out / "failures.csv", listed)
            gallery_md = _gallery_md(listed, cfg.gallery_max, mismatches)
        sections.append(trajectory_section(traj_md))
        sections.append(gallery_section(gallery_md))
        prov = {
            "git": git_state(),
            "dependencies": dependency_versions(),
            "planners": {s: r.provenance.to_dict() for s, r in av.runs.items()},
        }
    total = time.perf_counter() - t_start
    timing = {
        "total_wall_s": total,
        "workers": n_workers,
        "episodes": cfg.episodes,
        "speed_episodes": speed_eps,
        "long_episodes": long_eps,
        "experiments": [vars(lg) for lg in logs],
        "estimated_wall_s": estimate_wall(all_rows, max(1, n_workers), (100, 1000)),
    }
    (out / "timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    (out / "provenance.json").write_text(json.dumps(prov, indent=2, default=repr) + "\n")
    page = _page(cfg, av, sections, claims(tables), timing, prov)
    (out / "README.md").write_text(page)
    return {
        "availability": av,
        "logs": logs,
        "tables": tables,
        "timing": timing,
        "replay_mismatches": mismatches,
    }


def _write_csv(path: Path, recs: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        if recs:
            w = csv.DictWriter(fh, fieldnames=list(recs[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(recs)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m navkit.evaluation.reports", description=(__doc__ or "").split("\n\n")[0]
    )
    ap.add_argument(
        "--episodes", type=positive_int, default=1000, help="episodes per scenario (1000)"
    )
    ap.add_argument("--speed-episodes", type=positive_int, default=None)
    ap.add_argument("--long-episodes", type=positive_int, default=None)
    ap.add_argument("--workers", type=positive_int, default=None, help="default: all cores")
    ap.add_argument("--out", default="reports")
    ap.add_argument("--cache", default="runs/reports")
    ap.add_argument("--seed", type=nonnegative_int, default=0)
    add_executor_arguments(ap)
    ap.add_argument("--gallery-max", type=nonnegative_int, default=8)
    ap.add_argument(
        "--skip",
        default="",
        help="comma-separated planner ids not to run in this build (e.g. one still training)",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)

    def build() -> int:
        executor = executor_from_args(args)
        cfg = ReportConfig(
            episodes=args.episodes,
            speed_episodes=args.speed_episodes,
            long_episodes=args.long_episodes,
            seed=args.seed,
            gallery_max=args.gallery_max,
            skip=tuple(s for s in args.skip.split(",") if s),
        )
        try:
            res = build_reports(
                cfg,
                Path(args.out),
                Path(args.cache),
                workers=args.workers,
                progress=not args.no_progress,
                executor=executor,
            )
        except KeyboardInterrupt:
            print(
                "navkit: interrupted; finished episodes are cached, rerun to resume",
                file=sys.stderr,
            )
            return 130
        av = res["availability"]
        print(
            f"report written to {args.out}/README.md in {res['timing']['total_wall_s']:.0f} s; "
            f"{len(av.missing)} planner spec(s) not available"
        )
        return 0

    return guarded("navkit", build, argv)


if __name__ == "__main__":
    sys.exit(main())
