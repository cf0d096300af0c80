"""``navkit compare``: run planners on one paired episode manifest and print the paper's table.

::

    navkit compare --planners pathrl,teb:solver=ipopt,ppo \\
        [--scenarios static16,static24,dyn4x4,ped6,agents8] [--episodes N] \\
        [--follower pure_pursuit|mpc] [--workers N] [--out DIR] [--seed S] \\
        [--executor local|ray [--address auto|HOST:6379|local]]

Results go to ``DIR/episodes.sqlite`` as each episode finishes; the same command run again
resumes (only missing episodes run). The table is printed and written to ``DIR/table.csv``,
``.md`` and ``.tex``; paired tests against the reference planner (first planner unless
``--reference``) to ``DIR/table_pairwise.csv`` and ``.md``. ``--executor ray`` runs the
episodes on a Ray cluster (see ``docs/ray.md``).

``--planners`` is a comma-separated list of planner specs; a spec's own options are also
comma-separated (``teb:solver=ipopt,horizon=30``), so an item of the form ``key=value`` with
no ``:`` before its ``=`` continues the options of the planner before it.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navkit.evaluation.harness import (
    EpisodeRunner,
    Executor,
    HarnessSummary,
    PlannerRun,
    default_workers,
    episodes_per_second,
    run_harness,
)
from navkit.evaluation.manifest import Manifest, build_manifest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.store import EpisodeStore, StoreError
from navkit.evaluation.tables import (
    build_table,
    format_pairwise,
    format_terminal,
    pairwise_tests,
    write_outputs,
)

from navkit.config import ConfigError, NavkitError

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


def prepare(args: argparse.Namespace) -> ComparePlan:
    """Validate everything before any episode runs (unknown ids and options raise
    :class:`NavkitError` subclasses naming the known ones)."""
    from navkit.evaluation.manifest import resolve_variant

    from navkit.registry import follower_spec_for, make_follower, make_planner

    if args.episodes < 1:
        raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    if not 0.0 < args.confidence < 1.0:
        raise ConfigError(f"--confidence: must be in (0, 1), got {args.confidence}")
    if args.resamples < 100:
        raise ConfigError(f"--resamples: must be >= 100, got {args.resamples}")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers: must be >= 0, got {args.workers}")
    scenarios = _split_list(args.scenarios, "scenarios")
    manifest = build_manifest(scenarios, args.episodes, args.seed)
    for fam in scenarios:
        first = next(e for e in manifest if e.scenario == fam)
        resolve_variant(fam, first.seed)
    if args.follower is not None:
        make_follower(args.follower)  # an unknown follower or option fails before any planner
    specs = [canonical_spec(s) for s in split_planner_list(args.planners)]
    if len(set(specs)) != len(specs):
        raise ConfigError(f"--planners: a planner is listed twice: {specs}")
    runs = []
    for spec in specs:
        planner = make_planner(spec)
        follower = follower_spec_for(planner, args.follower)
        prov = collect_provenance(
            planner,
            None if follower == "none" else make_follower(follower),
            extra_config={"stop_on_collision": True},
        )
        planner.close()
        runs.append(PlannerRun(spec, follower, prov))
    reference = canonical_spec(args.reference) if args.reference else specs[0]
    if reference not in specs:
        raise ConfigError(f"--reference: {args.reference!r} is not one of --planners {specs}")
    return ComparePlan(manifest, runs, Path(args.out), reference)


def check_store_consistency(store: EpisodeStore, runs: Sequence[PlannerRun]) -> None:
    """Refuse to mix episodes made with another configuration or checkpoint into a table."""
    for r in runs:
        hashes = store.config_hashes(r.planner, r.follower)
        other = {h: n for h, n in hashes.items() if h != r.provenance.config_hash}
        if other:
            raise StoreError(
                f"store {store.path}: {sum(other.values())} stored episodes of {r.planner!r} "
                f"were made with another configuration or checkpoint (config hash "
                f"{sorted(other)}, now "
                f"{r.provenance.config_hash}); use another --out or delete the store"
            )


def manifest_rows(store: EpisodeStore, plan: ComparePlan) -> list[dict[str, Any]]:
    """Stored rows of this comparison's planners and manifest only."""
    keys = {(e.scenario, e.seed, e.episode) for e in plan.manifest}
    pf = {(r.planner, r.follower) for r in plan.runs}
    return [
        row
        for row in store.iter_rows([r.planner for r in plan.runs])
        if (row["planner"], row["follower"]) in pf
        and (row["scenario"], row["seed"], row["episode"]) in keys
    ]


def report(store: EpisodeStore, plan: ComparePlan, args: argparse.Namespace) -> None:
    """Print the table and the paired tests; write CSV/Markdown/LaTeX."""
    rows = manifest_rows(store, plan)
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
    written = write_outputs(table, pw, plan.out)
    print()
    print(
        "SUCC: Wilson interval; CUR, LEN, TIME, dtheta over successful episodes and NCOLL "
        "over all, bootstrap (BCa) intervals of the mean; N counts robot-episodes."
    )
    print("written: " + ", ".join(str(p) for p in written))


def _print_summary(s: HarnessSummary, workers: int, executor: str = "local") -> None:
    rate = episodes_per_second(s)
    per = ", ".join(f"{p} {v:.2f}" for p, v in rate.items())
    where = "on the Ray cluster" if executor == "ray" else f"with {workers} worker(s)"
    print(
        f"{s.ran} episodes run, {s.skipped} already in the store, {s.failed} failed"
        + (f", {s.worker_crashes} worker crashes" if s.worker_crashes else "")
        + f"; {s.wall_s:.1f} s {where}"
        + (f"; episodes/s per worker: {per}" if per else ""),
        file=sys.stderr,
    )


def run_compare(args: argparse.Namespace, runner: EpisodeRunner | None = None) -> int:
    """Entry point of ``navkit compare``. ``runner`` replaces the simulator (tests)."""
    try:
        plan = prepare(args)
        executor = executor_from_args(args)
        workers = default_workers() if args.workers is None else args.workers
        with EpisodeStore(plan.out / STORE_NAME) as store:
            check_store_consistency(store, plan.runs)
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
            _print_summary(summary, workers, getattr(args, "executor", "local"))
            if summary.interrupted:
                print(
                    "navkit: interrupted; finished episodes are stored, run the same "
                    "command again to resume",
                    file=sys.stderr,
                )
                return 130
            report(store, plan, args)
    except NavkitError as e:
        print(f"navkit: error: {e}", file=sys.stderr)
        return 2
    return 0


def add_compare_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``compare`` to ``navkit``'s sub-command parsers."""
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
    p.add_argument("--episodes", type=int, default=100, help="episodes per scenario (100)")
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
        help="worker processes (default: all cores; 0 = in this process)",
    )
    p.add_argument(
        "--out",
        default="runs/compare",
        help="results folder (default runs/compare); reused to resume",
    )
    p.add_argument("--seed", type=int, default=0, help="base seed of the manifest (0)")
    p.add_argument(
        "--reference",
        default=None,
        help="planner the paired tests compare against (default: the first)",
    )
    p.add_argument("--confidence", type=float, default=0.95, help="interval level (0.95)")
    p.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (2000)")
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
    return run_compare(args)


if __name__ == "__main__":
    sys.exit(main())
