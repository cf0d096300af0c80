"""``navkit compare``: run planners on one paired episode manifest and print the paper's table.

::

    navkit compare --planners pathrl,teb:solver=ipopt,ppo \\
        [--scenarios static16,static24,dyn4x4,ped6,agents8] [--episodes N] \\
        [--follower pure_pursuit|mpc] [--workers N] [--out DIR] [--seed S] \\
        [--executor local|ray [--address auto|HOST:6379|local]]

Results go to ``DIR/episodes.sqlite`` as each episode finishes; the same command run again
resumes: an episode is reused only if its scene (a scene file's content), planner and
follower configuration, checkpoint and code are unchanged and it did not end in an error;
the others run again and the summary says how many and why ("12 episodes rerun: scene file
my_scene.yaml changed"). The table is printed and written to ``DIR/table.csv``, ``.md`` and
``.tex``; paired tests against the reference planner (first planner unless ``--reference``)
to ``DIR/table_pairwise.csv`` and ``.md`` (removed when the run has a single planner, so
every file in ``DIR`` describes this run). ``--executor ray`` runs the episodes on a Ray
cluster (see ``docs/ray.md``).

Before the first episode every input is checked (each scene is built as ``navkit run``
builds it, every planner and follower is made, ``--out`` must be a creatable folder whose
store is not a folder); the first problem is one line, exit 2. ``--workers`` above the CPU
cores this process may use is lowered to that count, with a note (episodes are CPU-bound and
single-threaded: more processes only add memory). A store that cannot be written (read-only
file or folder) is read: if every episode is stored its table is printed (and written where
the folder allows), otherwise the command refuses with one line. Episodes that end in an
error are not counted in the table; their tracebacks go to ``DIR/errors.log``, and the
command says so and exits 1.

``--planners`` is a comma-separated list of planner specs; a spec's own options are also
comma-separated (``teb:solver=ipopt,horizon=30``), so an item of the form ``key=value`` with
no ``:`` before its ``=`` continues the options of the planner before it.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navkit.evaluation.harness import (
    CoreRunner,
    EpisodeRunner,
    Executor,
    HarnessSummary,
    PlannerRun,
    WorkPlan,
    default_workers,
    episodes_per_second,
    plan_work,
    run_harness,
)
from navkit.evaluation.manifest import Manifest, build_manifest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.store import (
    ERROR_OUTCOME,
    EpisodeStore,
    RunKey,
    StoreError,
    StoreReadOnlyError,
)
from navkit.evaluation.tables import (
    build_table,
    format_pairwise,
    format_terminal,
    pairwise_tests,
    write_outputs,
)

from navkit.config import ConfigError, NavkitError
from navkit.io import OutputPathError, check_output_dir
from navkit.seeds import seed_range

DEFAULT_SCENARIOS = "static16,static24,dyn4x4,ped6,agents8"
RAY_MODULE = "navkit.evaluation.ray_executor"
"""Optional executor module (Ray); when installed it provides ``--executor ray``."""


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor`` (and ``--address``) from the Ray executor module where it exists; else
    ``--executor local`` only."""
    if importlib.util.find_spec(RAY_MODULE) is not None:
        importlib.import_module(RAY_MODULE).add_executor_options(parser)
        return
    parser.add_argument(
        "--executor",
        default="local",
        choices=("local",),
        help="where episodes run: local worker processes",
    )


def executor_from_args(args: argparse.Namespace) -> Executor | None:
    """The executor ``--executor``/``--address`` ask for (None: the harness's default)."""
    kind = getattr(args, "executor", "local")
    if importlib.util.find_spec(RAY_MODULE) is not None:
        ex: Executor = importlib.import_module(RAY_MODULE).make_executor(
            kind, getattr(args, "address", None), args.workers
        )
        return ex
    if kind != "local":
        raise ConfigError(f"--executor: {kind!r} is not available; known executors are ['local']")
    return None


STORE_NAME = "episodes.sqlite"


def split_planner_list(text: str) -> list[str]:
    """Split ``"a,teb:solver=ipopt,horizon=3,b"`` into ``["a", "teb:solver=ipopt,horizon=3",
    "b"]`` (see the module docstring)."""
    out: list[str] = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise ConfigError(f"--planners: empty item in {text!r}")
        eq, colon = item.find("="), item.find(":")
        if eq >= 0 and (colon < 0 or colon > eq):
            if not out or ":" not in out[-1]:
                raise ConfigError(
                    f"--planners: option {item!r} does not follow a planner "
                    "spec of the form ID:key=value"
                )
            out[-1] += "," + item
        else:
            out.append(item)
    return out


def canonical_spec(spec: str) -> str:
    """``"teb: horizon=3 ,solver=ipopt"`` -> ``"teb:horizon=3,solver=ipopt"`` (options
    sorted), so the same planner always gets the same store key."""
    from navkit.registry import parse_spec

    pid, opts = parse_spec(spec)
    if not opts:
        return pid
    return pid + ":" + ",".join(f"{k}={opts[k]}" for k in sorted(opts))


def _split_list(text: str, what: str) -> list[str]:
    items = [s.strip() for s in text.split(",")]
    if not all(items):
        raise ConfigError(f"--{what}: empty item in {text!r}")
    return items


@dataclass
class ComparePlan:
    """A validated comparison: manifest, planner runs and output folder."""

    manifest: Manifest
    runs: list[PlannerRun]
    out: Path
    reference: str


def _store_readonly(out: Path) -> bool:
    """Whether ``out`` holds a store this process cannot write (it is then only read)."""
    store = out / STORE_NAME
    return store.is_file() and not (os.access(store, os.W_OK) and os.access(out, os.W_OK | os.X_OK))


def check_out(path: str) -> Path:
    """``--out``: a folder that exists or can be created, whose store path is not a folder.
    A folder holding a read-only store passes (its table can be printed)."""
    out = Path(path)
    if out.is_dir() and _store_readonly(out):
        return out
    check_output_dir(out, "--out", create=False)
    store = out / STORE_NAME
    if store.is_dir():
        raise OutputPathError(f"--out {str(out)!r}: {str(store)!r} is a directory, not a store")
    lock = store.with_name(store.name + ".lock")
    if lock.is_dir():
        raise OutputPathError(f"--out {str(out)!r}: {str(lock)!r} is a directory, not a file")
    return out


def _make(kind: str, spec: str, make: Any) -> Any:
    """``make(spec)``, with any failure that is not already a NavkitError (a broken
    checkpoint, a missing optional dependency) turned into one line naming the spec."""
    try:
        return make(spec)
    except NavkitError:
        raise
    except Exception as e:
        first = (str(e).strip().splitlines() or [""])[0]
        raise ConfigError(
            f"--{kind} {spec!r}: cannot be made ({type(e).__name__}: {first})"
        ) from None


def prepare(args: argparse.Namespace) -> ComparePlan:
    """Validate everything before any episode runs (unknown ids and options raise
    :class:`NavkitError` subclasses naming the known ones; scenes are built as ``navkit run``
    builds them; the output folder is checked, not yet created)."""
    from navkit.evaluation.manifest import validate_scenario

    from navkit.registry import follower_spec_for, make_follower, make_planner

    if args.episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    if not 0.0 < args.confidence < 1.0:
        raise ConfigError(f"--confidence: must be in (0, 1), got {args.confidence}")
    if args.resamples < 100:
        raise ConfigError(f"--resamples: must be >= 100, got {args.resamples}")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers: must be >= 0, got {args.workers}")
    out = check_out(args.out)
    scenarios = _split_list(args.scenarios, "scenarios")
    manifest = build_manifest(scenarios, args.episodes, args.seed)
    for fam in scenarios:
        first = next(e for e in manifest if e.scenario == fam)
        validate_scenario(fam, first.seed)
    if args.follower is not None:
        # an unknown follower or option fails before any planner
        _make("follower", args.follower, make_follower)
    specs = [canonical_spec(s) for s in split_planner_list(args.planners)]
    if len(set(specs)) != len(specs):
        raise ConfigError(f"--planners: a planner is listed twice: {specs}")
    runs = []
    for spec in specs:
        planner = _make("planners", spec, make_planner)
        follower = follower_spec_for(planner, args.follower)
        prov = collect_provenance(
            planner,
            None if follower == "none" else _make("follower", follower, make_follower),
            extra_config={"stop_on_collision": True},
        )
        planner.close()
        runs.append(PlannerRun(spec, follower, prov))
    reference = canonical_spec(args.reference) if args.reference else specs[0]
    if reference not in specs:
        raise ConfigError(f"--reference: {args.reference!r} is not one of --planners {specs}")
    return ComparePlan(manifest, runs, out, reference)


def manifest_rows(
    store: EpisodeStore, plan: ComparePlan, work: WorkPlan | None = None
) -> list[dict[str, Any]]:
    """Stored rows of this comparison's planners and manifest only; with ``work``, only rows
    whose identity is the current one (so a table never shows a stale episode)."""
    keys = {(e.scenario, e.seed, e.episode) for e in plan.manifest}
    pf = {(r.planner, r.follower) for r in plan.runs}
    current = None if work is None else {(k, i.identity) for k, i in work.identities.items()}
    out = []
    for row in store.iter_rows([r.planner for r in plan.runs]):
        if (row["planner"], row["follower"]) not in pf:
            continue
        if (row["scenario"], row["seed"], row["episode"]) not in keys:
            continue
        if current is not None:
            k = RunKey(
                row["planner"], row["follower"], row["scenario"], row["seed"], row["episode"]
            )
            if (k, row["identity"]) not in current:
                continue
        out.append(row)
    return out


def report(
    store: EpisodeStore,
    plan: ComparePlan,
    args: argparse.Namespace,
    work: WorkPlan | None = None,
    write: bool = True,
) -> tuple[list[dict[str, Any]], Path | None]:
    """Print the table and the paired tests; write CSV/Markdown/LaTeX and the error log
    (``write``). Returns the rows the table was built from and the error log written."""
    rows = manifest_rows(store, plan, work)
    scen, planners = list(plan.manifest.scenarios), [r.planner for r in plan.runs]
    table = build_table(
        rows,
        scenarios=scen,
        planners=planners,
        confidence=args.confidence,
        n_resamples=args.resamples,
        seed=args.seed,
    )
    print(format_terminal(table))
    pw = None
    if len(planners) > 1:
        pw = pairwise_tests(
            rows,
            plan.reference,
            scenarios=scen,
            planners=planners,
            confidence=args.confidence,
            n_resamples=args.resamples,
            seed=args.seed,
        )
        print()
        print(f"paired tests against {plan.reference} (shared seeds):")
        print(format_pairwise(pw))
    print()
    print(
        "SUCC: Wilson interval; CUR, LEN, TIME, dtheta over successful episodes and NCOLL "
        "over all, bootstrap (BCa) intervals of the mean; N counts robot-episodes with a "
        "result (episodes that ended in an error are not counted)."
    )
    log = None
    if write:
        try:
            written = write_outputs(table, pw, plan.out)
            log = write_error_log(rows, plan.out)
        except OSError as e:
            raise OutputPathError(
                f"--out {str(plan.out)!r}: cannot write the tables ({e.strerror or e})"
            ) from None
        print("written: " + ", ".join(str(p) for p in [*written, *([log] if log else [])]))
    else:
        print(f"not written: --out {plan.out} is read-only", file=sys.stderr)
    return rows, log


ERRORS_NAME = "errors.log"
"""Tracebacks of this run's episodes that ended in an error (absent when there are none)."""


def _error_episodes(rows: Sequence[dict[str, Any]]) -> dict[tuple[Any, ...], dict[str, Any]]:
    out: dict[tuple[Any, ...], dict[str, Any]] = {}
    for r in rows:
        if r["outcome"] == ERROR_OUTCOME:
            out.setdefault((r["planner"], r["follower"], r["scenario"], r["seed"], r["episode"]), r)
    return out


def write_error_log(rows: Sequence[dict[str, Any]], out: Path) -> Path | None:
    """Write ``out/errors.log`` (each error episode's key and traceback), or remove one an
    earlier run left when this run has none; the path written, or None."""
    path = out / ERRORS_NAME
    errs = _error_episodes(rows)
    if not errs:
        path.unlink(missing_ok=True)
        return None
    parts = []
    for (planner, follower, scenario, seed, episode), r in errs.items():
        head = f"{planner} / {follower} on {scenario}, seed {seed}, episode {episode}:"
        parts.append(head + "\n" + (r["error"] or "(no message)").rstrip() + "\n")
    path.write_text("\n".join(parts))
    return path


def _error_note(rows: Sequence[dict[str, Any]], log: Path | None) -> str | None:
    """One line about the episodes that ended in an error (None: there are none)."""
    errs = _error_episodes(rows)
    if not errs:
        return None
    first = next(iter(errs.values()))
    last = ((first["error"] or "").strip().splitlines() or ["(no message)"])[-1]
    return (
        f"navkit compare: {len(errs)} episode(s) ended in an error and are not counted in the "
        f"table (first: {first['planner']} on {first['scenario']} seed {first['seed']}: "
        f"{last}){f'; tracebacks in {log}' if log else ''}; the same command runs them again"
    )


def resolve_workers(requested: int | None, executor: str = "local") -> int:
    """``--workers``: all cores when not given; above the cores this process may use, lowered
    to them with a note on stderr (local executor; a Ray cluster has its own CPUs)."""
    cores = default_workers()
    if requested is None:
        return cores
    if executor == "local" and requested > cores:
        print(
            f"navkit compare: note: --workers {requested} is more than the {cores} CPU cores "
            f"this process may use; episodes are CPU-bound, so at most {cores} workers run",
            file=sys.stderr,
        )
        return cores
    return requested


def _print_summary(s: HarnessSummary, executor: str = "local") -> None:
    rate = episodes_per_second(s)
    per = ", ".join(f"{p} {v:.2f}" for p, v in rate.items())
    if executor == "ray":
        where = " on the Ray cluster"
    elif s.ran == 0:
        where = ""
    elif s.workers_used == 0:
        where = " in this process"
    else:
        where = f" with {s.workers_used} worker(s)"
    for why, n in sorted(s.reruns.items()):
        print(f"{n} episodes rerun: {why}", file=sys.stderr)
    print(
        f"{s.ran} episodes run, {s.skipped} already in the store, {s.failed} failed"
        + (f", {s.worker_crashes} worker crashes" if s.worker_crashes else "")
        + f"; {s.wall_s:.1f} s{where}"
        + (f"; episodes/s per worker: {per}" if per else ""),
        file=sys.stderr,
    )


def _report_readonly(
    plan: ComparePlan, args: argparse.Namespace, runner: EpisodeRunner | None
) -> tuple[list[dict[str, Any]], Path | None]:
    """The table of a store this process cannot write; refused if episodes are missing."""
    path = plan.out / STORE_NAME
    with EpisodeStore(path, readonly=True) as store:
        work = plan_work(plan.manifest, plan.runs, store, runner)
        if work.todo:
            reasons = work.reasons()
            missing = len(work.todo) - sum(reasons.values())
            why = [f"{n} {w}" for w, n in sorted(reasons.items())]
            if missing:
                why.insert(0, f"{missing} not stored")
            raise StoreError(
                f"store {path} is read-only and {len(work.todo)} of "
                f"{len(work.todo) + work.done} episodes must run ({'; '.join(why)}); make it "
                "writable or use another --out"
            )
        print(
            f"navkit compare: store {path} is read-only; every episode is stored, "
            "showing its table",
            file=sys.stderr,
        )
        return report(store, plan, args, work, write=os.access(plan.out, os.W_OK | os.X_OK))


@dataclass(frozen=True)
class RoutedRunner(CoreRunner):
    """:class:`CoreRunner` with every scene's global route set to ``route`` (``--route``,
    :mod:`navkit.routes`). The setting is part of each episode's scene identity, so a store
    never mixes routed and unrouted episodes of one scene."""

    route: str = "auto"

    def _scenario(self, key: RunKey) -> Any:
        import dataclasses

        return dataclasses.replace(super()._scenario(key), route=self.route)

    def scene_hash(self, scenario: str) -> str:
        """The scene's own hash where ``route`` is the scene's own setting (the episodes are
        the same), else that hash combined with ``route``."""
        import hashlib

        from navkit.evaluation.manifest import scene_hash

        from navkit.scenarios import resolve_scenario

        base = scene_hash(scenario)
        try:
            own = resolve_scenario(scenario, 0).route
        except NavkitError:
            own = None
        if own == self.route:
            return base
        return hashlib.sha256(f"{base}\0route={self.route}".encode()).hexdigest()[:16]


def run_compare(args: argparse.Namespace, runner: EpisodeRunner | None = None) -> int:
    """Entry point of ``navkit compare``. ``runner`` replaces the simulator (tests)."""
    route = getattr(args, "route", None)
    if runner is None and route is not None:
        runner = RoutedRunner(route=route)
    try:
        plan = prepare(args)
        executor = executor_from_args(args)
        kind = getattr(args, "executor", "local")
        workers = resolve_workers(args.workers, kind)
        if _store_readonly(plan.out):
            rows, log = _report_readonly(plan, args, runner)
        else:
            check_output_dir(plan.out, "--out", create=True)
            try:
                store = EpisodeStore(plan.out / STORE_NAME)
            except StoreReadOnlyError:
                rows, log = _report_readonly(plan, args, runner)
            else:
                with store:
                    summary = run_harness(
                        plan.manifest,
                        plan.runs,
                        store,
                        runner,
                        workers=workers,
                        progress=not args.no_progress,
                        desc="navkit compare",
                        executor=executor,
                    )
                    _print_summary(summary, kind)
                    if summary.interrupted:
                        print(
                            "navkit: interrupted; finished episodes are stored, run the same "
                            "command again to resume",
                            file=sys.stderr,
                        )
                        return 130
                    work = plan_work(plan.manifest, plan.runs, store, runner)
                    rows, log = report(store, plan, args, work)
    except NavkitError as e:
        print(f"navkit: error: {e}", file=sys.stderr)
        return 2
    note = _error_note(rows, log)
    if note is not None:
        print(note, file=sys.stderr)
        return 1
    return 0


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``compare`` to ``navkit``'s sub-command parsers."""
    test = seed_range("test")
    p: argparse.ArgumentParser = subparsers.add_parser(
        "compare",
        help="compare planners on the same episodes; print the paper's table",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    p.add_argument(
        "--planners",
        required=True,
        help="comma-separated planner specs, e.g. pathrl,teb:solver=ipopt,ppo",
    )
    p.add_argument(
        "--scenarios",
        default=DEFAULT_SCENARIOS,
        help=f"comma-separated scenario families or YAML files (default {DEFAULT_SCENARIOS})",
    )
    p.add_argument(
        "--episodes",
        type=int,
        default=100,
        help=f"episodes per scenario (100, at most {len(test)}: the test seeds)",
    )
    p.add_argument(
        "--follower",
        default=None,
        help="follower of the path planners (default: each planner's own, "
        "pure_pursuit unless it names one)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default: all cores; 0 = in this process; more than the "
        "cores is lowered to the cores, with a note)",
    )
    p.add_argument(
        "--out",
        default="runs/compare",
        help="results folder (default runs/compare); reused to resume",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="base seed of the manifest (0): fixes the order in which each family's test seeds "
        f"({test.start}-{test.stop - 1}) are drawn",
    )
    p.add_argument(
        "--reference",
        default=None,
        help="planner the paired tests compare against (default: the first)",
    )
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (0.95)")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (2000)")
    p.add_argument(
        "--route",
        choices=("auto", "none"),
        default=None,
        help="global route of every scene: auto (planners get sub-goals on it) or none; "
        "default: each scenario's own route setting",
    )
    add_executor_arguments(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_compare)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Standalone entry point (``python -m navkit.evaluation.compare_cli``)."""
    parser = argparse.ArgumentParser(prog="navkit")
    sub = parser.add_subparsers(dest="command", required=True)
    add_compare_parser(sub)
    args = parser.parse_args(["compare", *(sys.argv[1:] if argv is None else argv)])
    from navkit.cli import guarded

    return guarded("navkit", lambda: run_compare(args), argv)


if __name__ == "__main__":
    sys.exit(main())
