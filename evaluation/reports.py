"""``make reports``: regenerate ``reports/`` (the paper's tables and figures) from scratch.

::

    python -m navkit.evaluation.reports [--episodes 1000] [--workers N] [--out reports]
                                        [--cache runs/reports] [--executor local|ray]
                                        [--address auto|HOST:6379|local] [--only table3,...]

Experiments (each a paired manifest run through the harness, cached in SQLite stores under
``--cache``; a second run finds every episode stored and only redraws):

* Table I: SUCC, CUR, LEN, TIME of PPO, SAC, PSD, PathRL (+ TEB, OMPL) on static16,
  static24, dyn4x4, ped6, agents8.
* Table II: delta-theta on static24, dyn4x4, agents8 (the same episodes as Table I).
* Speed robustness: SUCC and CUR of each learned method's 0.2 m/s model tested with the
  robot's maximum speed at 0.2, 0.4, 0.6, 0.8 m/s (scenario variants
  ``family@max_speed=v``, same scenes at every speed; the policies' outputs scale to the
  tested maximum, planner option ``speed_from_robot``), static16 and agents8.
* Table III: every method under the same global routes through the shipped building maps,
  8 static routes and 4 with 25-35 social-force pedestrians, 5 runs (seeds) per route,
  collisions counted and the run continued (``stop_on_collision=False``): SUCC, NCOLL,
  TIME pooled over the static and over the crowded routes, per route in
  ``table3_routes.*``, and PathRL and TEB drawn on every route. Beside it, ours: PathRL vs
  TEB on the open-arena ``long_routes`` families (``table3_open``).
* Tables IV and V, ablations: path- vs sensor-based frames (dyn4x4); with and without
  the straightness reward (static24, dyn4x4).
* Tables VI and VII, ours: PathRL's Bézier action maps and followers (static16, static24,
  dyn4x4); the default policy with and without the host-side path shield, beside TEB
  (static16, static24, dyn4x4, agents8).
* Trajectory figures: every method on the same first seeds of each Table I scenario.
* Failure gallery: failed episodes replayed deterministically to PNG, grouped by cause
  (at most ``--gallery-max`` per cause x planner x scenario; ``failures.csv`` lists all).

``--only table3`` (table ids, comma-separated) rebuilds just those tables: it runs what the
cache lacks, rewrites their files and their sections of the existing ``README.md`` (each
section then names the command, the commit and the wall time that built it, and
``<id>.provenance.json`` holds the rest), and leaves every other section as it was.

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
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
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
    routes_markdown,
    speed_section,
    splice_sections,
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
from navkit.evaluation.seed_means import combine_seeds
from navkit.evaluation.store import EpisodeStore
from navkit.evaluation.tables import ResultsTable, build_table, pairwise_tests, write_outputs

from navkit.cli import guarded, nonnegative_int, positive_int
from navkit.config import NavkitError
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
    only: Sequence[str] = (),
    command: str = "",
) -> dict[str, Any]:
    """Run (or resume) every experiment and write the report to ``out``.

    ``only`` (table ids): run just those tables and rewrite their files and their sections
    of an existing ``out/README.md``, leaving the rest of the page as it is
    (:func:`build_only`); ``command`` is the command line the page then names."""
    if only:
        return build_only(
            cfg,
            out,
            cache,
            only,
            workers=workers,
            runner_long=runner_long,
            runner_main=runner_main,
            executor=executor,
            progress=progress,
            figures=figures,
            command=command,
        )
    t_start = time.perf_counter()
    n_workers = default_workers() if workers is None else workers
    speed_eps = cfg.speed_episodes or max(20, cfg.episodes // 5)
    long_eps = _long_episodes(cfg)
    all_specs = cfg.with_seeds(
        [*(s for t in cfg.tables for s in t.methods.values()), *cfg.speed_models.values()]
    )
    speed_variants = [f"{s}@max_speed={v:g}" for s in cfg.speed_scenarios for v in cfg.speeds]
    all_scen = [s for t in cfg.tables for s in t.scenarios] + speed_variants
    for path, flag in ((out, "--out"), (cache, "--cache")):
        check_output_dir(path, flag, create=False)
    _check_cache(cache)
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
            res = _table_experiment(
                t,
                cfg,
                av,
                stores,
                out,
                n_workers,
                executor,
                progress,
                runner_main,
                runner_long,
                figures=figures,
            )
            logs.append(res.log)
            all_rows.append((t.store, res.rows))
            for label, spec in t.methods.items():
                for j, sp in enumerate(cfg.model_seeds.get(spec, (spec,))):
                    labels.setdefault(sp, f"{label} (seed {j})" if j else label)
            tables[t.id] = res.table
            sections.append(res.section)
        # speed robustness
        sp_seeds = cfg.seeds_of(cfg.speed_models.values())
        sp_runs = [av.runs[s] for s in cfg.with_seeds(sp_seeds) if s in av.runs]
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
            sp_rows,
            cfg.speed_models,
            cfg.speed_scenarios,
            cfg.speeds,
            out / "speed_robustness.png",
            seeds=sp_seeds,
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
                t1,
                av,
                [(e.scenario, e.seed) for e in m1],
                out / "trajectories",
                workers=n_workers,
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
                uniq, labels, cfg.gallery_max, out / "failures", stop, workers=n_workers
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
        "estimated_wall_s": estimate_wall(
            all_rows,
            max(1, n_workers),
            (100, 1000),
            {s: t.episodes for t in cfg.tables if t.episodes for s in t.scenarios},
        ),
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


def _long_episodes(cfg: ReportConfig) -> int:
    """Episodes per long-route family of a table that does not fix its own."""
    return cfg.long_episodes or max(20, cfg.episodes // 10)


def _table_episodes(t: TableSpec, cfg: ReportConfig) -> int:
    """Episodes per scenario of table ``t``: ``--long-episodes`` if given for a long-route
    table, else the table's own count (Table III: 5 runs per route), else the report's."""
    if t.store == "long":
        return cfg.long_episodes or t.episodes or _long_episodes(cfg)
    return t.episodes or cfg.episodes


def _check_cache(cache: Path) -> None:
    for name in ("main.sqlite", "long.sqlite"):
        if (cache / name).is_dir():
            raise OutputPathError(f"--cache {str(cache)!r}: {name} is a directory, not a store")


@dataclass
class TableResult:
    """One table experiment: its run log, store rows, (pooled) table and page section."""

    log: ExperimentLog
    rows: list[dict[str, Any]]
    table: ResultsTable
    section: str


def _pooled(t: TableSpec, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with each scenario replaced by its group (:attr:`TableSpec.groups`); the episode
    index is made unique per scenario, so pairs stay (scenario, seed, episode, robot)."""
    if not t.groups:
        return rows
    index = {s: i for i, s in enumerate(t.scenarios)}
    return [
        {
            **r,
            "scenario": t.group_of(r["scenario"]),
            "episode": index.get(r["scenario"], 0) * 100_000 + int(r["episode"]),
        }
        for r in rows
    ]


def _table_experiment(
    t: TableSpec,
    cfg: ReportConfig,
    av: Availability,
    stores: dict[str, EpisodeStore],
    out: Path,
    n_workers: int,
    executor: Executor | None,
    progress: bool,
    runner_main: EpisodeRunner,
    runner_long: EpisodeRunner,
    figures: bool = False,
    built: str = "",
) -> TableResult:
    """Run (or resume) table ``t``, write its files and return its page section. With
    ``figures``, the methods of :attr:`TableSpec.figures` are drawn on every scenario's first
    seed; ``built`` is a line naming how the section was made (a partial rebuild)."""
    seeds = cfg.seeds_of(t.methods.values())
    runs = [av.runs[s] for s in cfg.with_seeds(seeds) if s in av.runs]
    scen = [s for s in t.scenarios if s not in av.missing_scenarios]
    eps = _table_episodes(t, cfg)
    runner = runner_long if t.store == "long" else runner_main
    log = _run(
        t.id, stores[t.store], scen, eps, runs, runner, n_workers, executor, cfg.seed, progress
    )
    specs = [r.planner for r in runs]
    rows = _rows_for(stores[t.store], specs, scen, eps, cfg.seed)
    inv: dict[str, str] = {}
    seed_inv: dict[str, str] = {}
    for label, spec in t.methods.items():
        inv.setdefault(spec, label)
        for k, s in enumerate(seeds[spec]):
            seed_inv.setdefault(s, f"{label} (seed {k})" if len(seeds[spec]) > 1 else label)
    several = any(len(v) > 1 for v in seeds.values())
    methods = [s for s in seeds if s in specs]  # seed-0 specs: paired tests pair these
    pooled = _pooled(t, rows)
    cols = [c for c in t.columns_of() if c not in av.missing_scenarios]
    if t.groups:
        cols = [c for c in cols if c in t.groups or c in scen]
    metrics = _metric_specs(t.columns)
    per_seed = build_table(
        pooled,
        scenarios=cols,
        planners=specs,
        metrics=metrics,
        n_resamples=cfg.n_resamples,
        seed=cfg.seed,
    )
    table = combine_seeds(per_seed, seeds)
    pw = None
    ref = t.methods.get("PathRL") or next(iter(t.methods.values()))
    if ref in methods and len(methods) > 1:
        pw = pairwise_tests(
            pooled,
            ref,
            scenarios=cols,
            planners=methods,
            metrics=metrics,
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
    if several:
        _relabel(per_seed, seed_inv)
        write_outputs(per_seed, None, out, stem=f"{t.id}_seeds", caption=t.title + ", per seed")
    extra = ""
    if t.groups:
        per_route = build_table(
            rows,
            scenarios=scen,
            planners=specs,
            metrics=metrics,
            n_resamples=cfg.n_resamples,
            seed=cfg.seed,
        )
        _relabel(per_route, inv)
        write_outputs(per_route, None, out, stem=f"{t.id}_routes", caption=t.title + ", per route")
        extra = routes_markdown(t, per_route, eps)
    if figures and t.figures:
        extra += "\n\n" + _route_figures(t, av, scen, cfg.seed, out)
    md, verdicts = table_markdown(t, table, av)
    section = table_section(t, md, verdicts, bool(pw), extra=extra.strip(), built=built)
    return TableResult(log, rows, table, section)


def _route_figures(
    t: TableSpec, av: Availability, scenarios: Sequence[str], seed: int, out: Path
) -> str:
    """The methods of :attr:`TableSpec.figures` on the first seed of every scenario, drawn
    to ``<id>_routes/`` (images an earlier build left there are removed); their Markdown."""
    import dataclasses

    sub = dataclasses.replace(t, methods={m: t.methods[m] for m in t.figures if m in t.methods})
    first = [(s, build_manifest([s], 1, seed).entries[0].seed) for s in scenarios]
    d = out / f"{t.id}_routes"
    made = trajectory_figures(sub, av, first, d, stop_on_collision=t.store != "long")
    keep = {name for *_, name in made}
    for stale in d.glob("*.png"):
        if stale.name not in keep:
            stale.unlink()
    return (
        f"The first seed of every route, {' and '.join(sub.methods)} (the map, the global "
        "route dashed, the driven path):\n\n" + _trajectory_md(made, f"{t.id}_routes")
    )


def build_only(
    cfg: ReportConfig,
    out: Path,
    cache: Path,
    only: Sequence[str],
    *,
    workers: int | None = None,
    runner_main: EpisodeRunner | None = None,
    runner_long: EpisodeRunner | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    figures: bool = True,
    command: str = "",
) -> dict[str, Any]:
    """Rebuild only the tables ``only`` (ids of ``cfg.tables``): run what the cache lacks,
    rewrite their files (``<id>.*``, ``<id>_routes.*``, ``<id>.provenance.json``) and
    replace their sections, and their lines among the paper's claims, in ``out/README.md``
    (:func:`splice_sections`); every other part of the page and of ``out`` is left as it
    is. Each rebuilt section names the command, the commit and the wall time."""
    t_start = time.perf_counter()
    ids = [t.id for t in cfg.tables]
    unknown = [i for i in only if i not in ids]
    if unknown:
        raise NavkitError(f"--only: unknown experiment(s) {unknown}; known: {ids}")
    chosen = [t for t in cfg.tables if t.id in only]
    for path, flag in ((out, "--out"), (cache, "--cache")):
        check_output_dir(path, flag, create=False)
    _check_cache(cache)
    specs = cfg.with_seeds(s for t in chosen for s in t.methods.values())
    av = check_availability(specs, [s for t in chosen for s in t.scenarios], cfg.follower, cfg.skip)
    check_output_dir(out, "--out")
    check_output_dir(cache, "--cache")
    n_workers = default_workers() if workers is None else workers
    runner_main = runner_main or CoreRunner(stop_on_collision=True)
    runner_long = runner_long or CoreRunner(stop_on_collision=False)
    commit, dirty = git_state()
    code = f"git {commit or 'unknown'}" + (" (uncommitted changes)" if dirty else "")
    results: dict[str, TableResult] = {}
    sections: dict[str, str] = {}
    with EpisodeStore(cache / "main.sqlite") as main, EpisodeStore(cache / "long.sqlite") as lng:
        stores = {"main": main, "long": lng}
        for t in chosen:
            t0 = time.perf_counter()
            res = _table_experiment(
                t,
                cfg,
                av,
                stores,
                out,
                n_workers,
                executor,
                progress,
                runner_main,
                runner_long,
                figures=figures,
                built="{built}",
            )
            wall = time.perf_counter() - t0
            cmd = command or f"python -m navkit.evaluation.reports --only {','.join(only)}"
            built = (
                f"Built on its own by `{cmd}` at {code} in {wall:.0f} s wall time "
                f"with {n_workers} worker process(es) ({res.log.ran} episodes run, "
                f"{res.log.skipped} found in the cache; `{t.id}.provenance.json`); the other "
                "sections of this page come from the build named at its top."
            )
            sections[t.id] = res.section.replace("{built}", built)
            results[t.id] = res
            prov = {
                "command": command,
                "git": [commit, dirty],
                "wall_s": wall,
                "workers": n_workers,
                "episodes_per_scenario": _table_episodes(t, cfg),
                "experiment": vars(res.log),
                "dependencies": dependency_versions(),
                "planners": {
                    s: av.runs[s].provenance.to_dict()
                    for s in cfg.with_seeds(t.methods.values())
                    if s in av.runs
                },
                "not_available": {
                    s: av.missing[s] for s in cfg.with_seeds(t.methods.values()) if s in av.missing
                },
            }
            (out / f"{t.id}.provenance.json").write_text(
                json.dumps(prov, indent=2, default=repr) + "\n"
            )
    page_path = out / "README.md"
    page = page_path.read_text() if page_path.exists() else ""
    tables = {i: r.table for i, r in results.items()}
    claim_lines = claims(tables, {t.id: t.paper for t in chosen})
    page = splice_sections(page, sections, ids, claim_lines)
    page_path.write_text(page)
    return {
        "availability": av,
        "logs": [r.log for r in results.values()],
        "tables": tables,
        "timing": {"total_wall_s": time.perf_counter() - t_start, "workers": n_workers},
        "replay_mismatches": 0,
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
    ap.add_argument(
        "--only",
        default="",
        help="comma-separated table ids (e.g. table3): rebuild only those tables and their "
        "sections of an existing report page, leaving the rest of it as it is",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    given = list(sys.argv[1:] if argv is None else argv)
    command = shlex.join(["python", "-m", "navkit.evaluation.reports", *given])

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
                only=tuple(s for s in args.only.split(",") if s),
                command=command,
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
