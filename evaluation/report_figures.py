"""The report's figures: the speed-robustness plot, the trajectory figures (every method on
the same seeds) and the failure gallery (failed episodes replayed deterministically to PNG,
grouped by cause)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from navkit.evaluation.report_experiments import Availability, TableSpec, _metric_specs
from navkit.evaluation.seed_means import combine_seeds
from navkit.evaluation.store import ERROR_OUTCOME
from navkit.evaluation.tables import build_table

from navkit.scenarios import resolve_scenario

CAUSES = {
    "collision_static": "static collision",
    "collision_pedestrian": "pedestrian collision",
    "collision_robot": "robot collision",
    "timeout": "timeout",
    "planner_error": "planner failure",
    "invalid_command": "planner failure",
    "no_route": "no global route",
    ERROR_OUTCOME: "planner failure",
}


def speed_figure(
    rows: list[dict[str, Any]],
    models: dict[str, str],
    scenarios: Sequence[str],
    speeds: Sequence[float],
    out: Path,
    seeds: Mapping[str, Sequence[str]] | None = None,
) -> list[dict[str, Any]]:
    """SUCC and CUR against the maximum speed; returns the plotted numbers. ``seeds`` maps a
    model's spec to the specs of its training seeds: such a model's point is the mean over
    its seeds, its bar the lowest to the highest seed (``n_seeds`` in the numbers)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label_of = {v: k for k, v in models.items()}
    variants = [f"{s}@max_speed={v:g}" for s in scenarios for v in speeds]
    seeds = seeds or {}
    table = combine_seeds(
        build_table(
            rows,
            scenarios=variants,
            planners=[x for m in models.values() for x in seeds.get(m, (m,))],
            metrics=_metric_specs(("CUR",)),
        ),
        seeds,
    )
    pts = []
    for r in table.rows:
        base, _, opt = r.scenario.partition("@max_speed=")
        pts.append(
            {
                "method": label_of.get(r.planner, r.planner),
                "scenario": base,
                "max_speed": float(opt),
                "n": r.n,
                "n_seeds": r.n_seeds,
                "succ": r.succ.estimate,
                "succ_low": r.succ.low,
                "succ_high": r.succ.high,
                "cur": r.metrics["CUR"].estimate,
                "cur_low": r.metrics["CUR"].low,
                "cur_high": r.metrics["CUR"].high,
            }
        )
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), dpi=100)
    for (m, s), style in zip(
        sorted({(p["method"], p["scenario"]) for p in pts}),
        ["-o", "--s", "-^", "--v", "-D", "--x", "-+", "--*"] * 4,
        strict=False,
    ):
        ps = sorted(
            (p for p in pts if p["method"] == m and p["scenario"] == s),
            key=lambda p: p["max_speed"],
        )
        x = [p["max_speed"] for p in ps]
        tag = "static" if s.startswith("static") else "magent"
        for ax, k in zip(axes, ("succ", "cur"), strict=True):
            y = [p[k] for p in ps]
            err = [
                [max(0.0, p[k] - p[f"{k}_low"]) if math.isfinite(p[k]) else 0 for p in ps],
                [max(0.0, p[f"{k}_high"] - p[k]) if math.isfinite(p[k]) else 0 for p in ps],
            ]
            ax.errorbar(x, y, yerr=err, fmt=style, capsize=2, label=f"{m}-{tag}")
    spread = " or seeds' range" if any(p["n_seeds"] > 1 for p in pts) else ""
    titles = (f"SUCC (Wilson 95 %{spread})", f"CUR [1/m] (bootstrap 95 %{spread})")
    for ax, t in zip(axes, titles, strict=True):
        ax.set_xlabel("maximum speed at test [m/s]")
        ax.set_title(t, fontsize=9)
        ax.grid(alpha=0.3)
    if pts:
        axes[1].legend(fontsize=7)
    else:
        for ax in axes:
            ax.text(0.5, 0.5, "not available", ha="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return pts


def _replay(
    spec: str, follower: str, scenario: str, seed: int, stop_on_collision: bool
) -> tuple[Any, list[Any]]:
    from navkit.registry import make_follower, make_planner
    from navkit.sim import run_episode

    sc = resolve_scenario(scenario, seed)
    p = make_planner(spec)
    f = None if follower == "none" else make_follower(follower)
    eps = run_episode(
        sc,
        p,
        f,
        seed,
        stop_on_collision=stop_on_collision,
        planner_id=spec,
        follower_id=None if f is None else follower,
    )
    return sc, eps


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


@dataclass(frozen=True)
class ReplayFigure:
    """One figure of the report: an episode replayed deterministically and drawn to ``path``.
    ``title`` is the figure's title; with ``with_outcomes`` the replayed robots' outcomes are
    appended to it."""

    spec: str
    follower: str
    scenario: str
    seed: int
    stop_on_collision: bool
    path: Path
    title: str
    with_outcomes: bool = False


def _draw(job: ReplayFigure) -> list[str]:
    """Replay ``job``'s episode, draw it, return the robots' outcomes (module-level, so a
    worker process can run it)."""
    from navkit.render import plot_episodes

    sc, eps = _replay(job.spec, job.follower, job.scenario, job.seed, job.stop_on_collision)
    outcomes = [e.outcome.value for e in eps]
    title = job.title + (", ".join(sorted(set(outcomes))) if job.with_outcomes else "")
    job.path.parent.mkdir(parents=True, exist_ok=True)
    plot_episodes(sc, eps, job.path, title=title)
    return outcomes


_PRELOAD = ("navkit.sim", "navkit.render", "navkit.registry")
"""Modules the fork server imports once for every figure worker."""


def draw_figures(jobs: Sequence[ReplayFigure], workers: int = 0) -> list[list[str]]:
    """Replay and draw every job, in ``workers`` processes (0 or 1: in this process); returns
    each job's replayed outcomes in the jobs' order. A replay is deterministic and a figure
    depends only on its job, so the images are the same for any number of workers. The pool
    is the harness's (``forkserver`` or ``spawn``, one thread per worker); an exception in a
    job propagates, as it does in this process."""
    if workers <= 1 or len(jobs) <= 1:
        return [_draw(j) for j in jobs]
    from navkit.evaluation.harness import default_start_method, worker_pool

    pool = worker_pool(min(workers, len(jobs)), default_start_method(), _PRELOAD)
    try:
        return list(pool.map(_draw, jobs))
    finally:
        pool.shutdown()


def trajectory_figures(
    table: TableSpec,
    av: Availability,
    episodes_seeds: list[tuple[str, int]],
    out_dir: Path,
    stop_on_collision: bool = True,
    workers: int = 0,
) -> list[tuple[str, int, str, str]]:
    """One PNG per (scenario, seed, method): every method on the same seeds (a map scene
    with its occupancy grid and, when routed, the global route; :mod:`navkit.render`),
    drawn in ``workers`` processes (:func:`draw_figures`)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    made, jobs = [], []
    for s, seed in episodes_seeds:
        for label, spec in table.methods.items():
            run = av.runs.get(spec)
            if run is None:
                continue
            path = out_dir / f"{_safe(s)}_{seed}_{_safe(label)}.png"
            jobs.append(
                ReplayFigure(
                    spec,
                    run.follower,
                    s,
                    seed,
                    stop_on_collision,
                    path,
                    f"{s} seed {seed} - {label} - ",
                    with_outcomes=True,
                )
            )
            made.append((s, seed, label, path.name))
    draw_figures(jobs, workers)
    return made


def failure_gallery(
    rows: list[dict[str, Any]],
    labels: dict[str, str],
    gallery_max: int,
    out_dir: Path,
    stop_on_collision: dict[str, bool],
    workers: int = 0,
) -> tuple[list[dict[str, Any]], int]:
    """Replay failed episodes to PNG under ``out_dir/<cause>/`` (in ``workers`` processes,
    :func:`draw_figures`); returns the failure list (with whether each replay reproduced the
    stored outcome) and the replay mismatches. Images an earlier build left there that this
    one did not draw are removed, so the gallery shows exactly the listed failures."""
    failures: dict[tuple[str, int, int, str], list[dict[str, Any]]] = {}
    for r in rows:
        if not r["success"]:
            failures.setdefault((r["planner"], r["seed"], r["episode"], r["scenario"]), []).append(
                r
            )
    listed: list[dict[str, Any]] = []
    shown: dict[tuple[str, str, str], int] = {}
    jobs: list[ReplayFigure] = []
    job_items: list[tuple[dict[int, str], list[dict[str, Any]]]] = []
    for (planner, seed, ep, scen), rs in sorted(failures.items()):
        items = []
        for r in rs:
            cause = CAUSES.get(r["outcome"], r["outcome"])
            items.append(
                {
                    "cause": cause,
                    "outcome": r["outcome"],
                    "method": labels.get(planner, planner),
                    "planner": planner,
                    "follower": r["follower"],
                    "scenario": scen,
                    "seed": seed,
                    "episode": ep,
                    "robot": r["robot"],
                    "image": "",
                    "replay_matches": "",
                }
            )
        listed += items
        cause = CAUSES.get(rs[0]["outcome"], rs[0]["outcome"])
        k = (cause, planner, scen)
        if shown.get(k, 0) >= gallery_max or rs[0]["outcome"] == ERROR_OUTCOME:
            continue
        shown[k] = shown.get(k, 0) + 1
        stored = {r["robot"]: r["outcome"] for r in rs}
        label = labels.get(planner, planner)
        path = out_dir / _safe(cause.replace(" ", "_")) / f"{_safe(label)}_{_safe(scen)}_{seed}.png"
        jobs.append(
            ReplayFigure(
                planner,
                rs[0]["follower"],
                scen,
                seed,
                stop_on_collision.get(planner + "|" + scen, True),
                path,
                f"{label} {scen} seed {seed}: {', '.join(sorted(set(stored.values())))}",
            )
        )
        job_items.append((stored, items))
    mismatches = 0
    for job, outcomes, (stored, items) in zip(
        jobs, draw_figures(jobs, workers), job_items, strict=True
    ):
        ok = all(outcomes[i] == o for i, o in stored.items() if i < len(outcomes))
        mismatches += not ok
        for item in items:
            item["image"] = str(job.path.relative_to(out_dir.parent))
            item["replay_matches"] = ok
    drawn = {j.path for j in jobs}
    for stale in sorted(out_dir.glob("*/*.png")):
        if stale not in drawn:
            stale.unlink()
    for d in out_dir.glob("*/"):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    return listed, mismatches
