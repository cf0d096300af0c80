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
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navkit.evaluation.compare_cli import add_executor_arguments, executor_from_args
from navkit.evaluation.harness import (
    CoreRunner,
    EpisodeRunner,
    Executor,
    PlannerRun,
    default_workers,
    run_harness,
)
from navkit.evaluation.manifest import build_manifest, resolve_variant
from navkit.evaluation.provenance import collect_provenance, dependency_versions, git_state
from navkit.evaluation.stats import Interval
from navkit.evaluation.store import ERROR_OUTCOME, EpisodeStore
from navkit.evaluation.tables import (
    DEFAULT_METRICS,
    MetricSpec,
    ResultsTable,
    TableRow,
    build_table,
    pairwise_tests,
    write_outputs,
)

from navkit.config import ConfigError, NavkitError

# -- what the paper reports --------------------------------------------------------------

#: Method label -> planner spec. Learned planners load their shipped checkpoints.
METHODS: dict[str, str] = {
    "PPO": "ppo",
    "SAC": "sac",
    "PSD": "psd",
    "PathRL": "pathrl",
    "TEB": "teb",
    "OMPL": "ompl",
}
LEARNED = ("PPO", "SAC", "PSD", "PathRL")

#: The 0.2 m/s models of the speed-robustness figure (planner option naming the checkpoint).
SPEED_MODELS: dict[str, str] = {
    m: f"{METHODS[m]}:checkpoint=speed02,speed_from_robot=true" for m in LEARNED
}
"""The 0.2 m/s models, each commanding fractions of the tested robot's ``max_speed`` (the
variant ``family@max_speed=v``), not of its training speed."""
SPEEDS = (0.2, 0.4, 0.6, 0.8)

#: Ablation variants of PathRL. The ablation models were trained with the session-4 default's
#: config (second-difference map) and one change, for its 74,070 env steps, so the reference
#: row is that model (``sd74k``), not the current default (another action map).
ABLATION_FRAMES: dict[str, str] = {
    "path-based frames": "pathrl:checkpoint=sd74k",
    "sensor-based frames": "pathrl:checkpoint=sensor_frames",
}
ABLATION_REWARD: dict[str, str] = {
    "PathRL": "pathrl:checkpoint=sd74k",
    "PathRL w/o r_straight": "pathrl:checkpoint=no_straight",
}
#: Our own ablation (not in the paper): how the action maps to the control points.
ABLATION_ACTION_MAP: dict[str, str] = {
    "PathRL, box map (session 2)": "pathrl:checkpoint=box",
    "PathRL, second-difference map": "pathrl:checkpoint=sd_final",
    "PathRL, second-difference map, 74k snapshot": "pathrl:checkpoint=sd74k",
    "PathRL, steering-relative map + arc extension, 110k": "pathrl:checkpoint=relative110k",
    "PathRL, same, fine-tuned: 0.75 m look-ahead, steering penalty": "pathrl:checkpoint=la45_ft",
    "PathRL, same, continued on a static-weighted mix (default)": "pathrl",
}
"""The first two rows are the final checkpoints of two runs that differ only in the map; the
third is a snapshot of the second run chosen on validation seeds (the session-4 default); the
fourth (the session-5 default) is the final model of a run that differs from the second only
in the map (steering-relative), the steering observation and the arc extension of its paths
(110k env steps instead of 214k); the fifth (the session-6 default) fine-tunes the fourth for
90k env steps under pure pursuit with a 0.75 m look-ahead, with the steering-change penalty and
static24 in the scene mix; the sixth, the shipped default, continues the fifth's run for 87k
env steps with static16 and static24 at 0.35 each of the mix. Each row runs with its own
follower (``preferred_follower``: the fourth with the 0.75 m look-ahead chosen for it on
validation seeds)."""

#: Ours, not the paper's method: the default policy with the host-side path shield
#: (navkit.learned.shield), beside the policy alone and TEB (a classical planner that checks
#: its own trajectories against the same obstacles).
SHIELD: dict[str, str] = {
    "PathRL (policy alone)": "pathrl",
    "PathRL + path shield": "pathrl:shield=true",
    "TEB": "teb",
}

SCEN_LABELS = {
    "static16": "Static (16 obstacles)",
    "static24": "Static (24 obstacles)",
    "dyn4x4": "4 obstacles + 4 pedestrians",
    "ped6": "6 pedestrians",
    "agents8": "8 agents",
    "long_routes": "Long routes, 25-35 pedestrians",
    "long_routes_static": "Long routes, static",
}

PaperCells = dict[tuple[str, str], dict[str, float]]


def _t1(**rows: tuple[float, float, float, float]) -> dict[str, dict[str, float]]:
    return {m: dict(zip(("SUCC", "CUR", "LEN", "TIME"), v, strict=True)) for m, v in rows.items()}


_TABLE1_BY_SCEN = {
    "static16": _t1(
        PPO=(0.979, 1.237, 5.209, 9.177),
        SAC=(0.972, 1.418, 5.486, 9.474),
        PSD=(0.975, 1.219, 5.136, 9.164),
        PathRL=(0.985, 0.691, 4.804, 7.522),
    ),
    "static24": _t1(
        PPO=(0.960, 1.454, 5.292, 9.113),
        SAC=(0.941, 1.571, 5.761, 10.004),
        PSD=(0.958, 1.405, 5.307, 9.154),
        PathRL=(0.968, 0.772, 5.281, 8.249),
    ),
    "dyn4x4": _t1(
        PPO=(0.850, 2.519, 6.921, 11.850),
        SAC=(0.889, 1.538, 6.858, 11.533),
        PSD=(0.911, 1.584, 7.483, 12.988),
        PathRL=(0.889, 0.904, 8.431, 12.632),
    ),
    "ped6": _t1(
        PPO=(0.769, 2.027, 7.587, 14.103),
        SAC=(0.894, 1.462, 8.452, 14.224),
        PSD=(0.926, 1.387, 9.094, 15.867),
        PathRL=(0.875, 0.836, 14.41, 20.268),
    ),
    "agents8": _t1(
        PPO=(0.879, 2.197, 6.171, 11.832),
        SAC=(0.947, 3.869, 7.004, 12.702),
        PSD=(0.909, 1.928, 7.409, 12.364),
        PathRL=(0.998, 0.705, 7.567, 11.642),
    ),
}
PAPER_TABLE1: PaperCells = {
    (s, m): v for s, rows in _TABLE1_BY_SCEN.items() for m, v in rows.items()
}
PAPER_TABLE2: PaperCells = {
    (s, m): {"dtheta": v}
    for s, rows in {
        "static24": {"PPO": 0.5527, "SAC": 0.5584, "PSD": 0.5498, "PathRL": 0.0093},
        "dyn4x4": {"PPO": 0.8983, "SAC": 0.5047, "PSD": 0.4763, "PathRL": 0.0114},
        "agents8": {"PPO": 1.2490, "SAC": 1.1156, "PSD": 1.0271, "PathRL": 0.0023},
    }.items()
    for m, v in rows.items()
}
#: The paper's NCOLL in Table III is a count over its 40 (static) / 20 (dynamic) runs.
PAPER_TABLE3: PaperCells = {
    ("long_routes_static", "PathRL"): {"SUCC": 0.900, "NCOLL": 3, "TIME": 65.326},
    ("long_routes_static", "TEB"): {"SUCC": 0.825, "NCOLL": 5, "TIME": 77.368},
    ("long_routes", "PathRL"): {"SUCC": 0.850, "NCOLL": 5, "TIME": 76.331},
    ("long_routes", "TEB"): {"SUCC": 0.750, "NCOLL": 8, "TIME": 79.606},
}
PAPER_TABLE4: PaperCells = {
    ("dyn4x4", "path-based frames"): {"SUCC": 0.889, "CUR": 0.993, "LEN": 8.758, "TIME": 12.632},
    ("dyn4x4", "sensor-based frames"): {"SUCC": 0.837, "CUR": 1.469, "LEN": 7.905, "TIME": 11.590},
}
PAPER_TABLE5: PaperCells = {
    ("static24", "PathRL"): {"SUCC": 0.968, "CUR": 0.772, "LEN": 5.281, "TIME": 8.249},
    ("static24", "PathRL w/o r_straight"): {
        "SUCC": 0.936,
        "CUR": 2.014,
        "LEN": 7.227,
        "TIME": 11.460,
    },
    ("dyn4x4", "PathRL"): {"SUCC": 0.889, "CUR": 0.904, "LEN": 8.758, "TIME": 12.632},
    ("dyn4x4", "PathRL w/o r_straight"): {
        "SUCC": 0.847,
        "CUR": 2.461,
        "LEN": 9.408,
        "TIME": 15.079,
    },
}

CAUSES = {
    "collision_static": "static collision",
    "collision_pedestrian": "pedestrian collision",
    "collision_robot": "robot collision",
    "timeout": "timeout",
    "planner_error": "planner failure",
    "invalid_command": "planner failure",
    ERROR_OUTCOME: "planner failure",
}


@dataclass(frozen=True)
class TableSpec:
    """One table of the report: methods (label -> spec) x scenarios, selected columns."""

    id: str
    title: str
    methods: dict[str, str]
    scenarios: tuple[str, ...]
    columns: tuple[str, ...]
    paper: PaperCells
    store: str = "main"
    """Which cache store: ``main`` (episode ends at first collision) or ``long``."""
    not_comparable: tuple[str, ...] = ()
    """Columns whose paper value measures something else (shown, not compared)."""
    note: str = ""


@dataclass
class ReportConfig:
    """Everything ``make reports`` does; tests shrink it."""

    episodes: int = 1000
    speed_episodes: int | None = None
    """Per speed and scenario (default: episodes // 5, at least 20)."""
    long_episodes: int | None = None
    """Per long-route family (default: episodes // 10, at least 20)."""
    seed: int = 0
    follower: str | None = None
    """Follower of every path planner; None = each planner's own (``preferred_follower``)."""
    skip: tuple[str, ...] = ()
    """Planner ids not run in this build (their rows read 'not available: skipped'); a
    later build without it runs only what the cache lacks."""
    tables: tuple[TableSpec, ...] = ()
    speed_models: dict[str, str] = field(default_factory=lambda: dict(SPEED_MODELS))
    speed_scenarios: tuple[str, ...] = ("static16", "agents8")
    speeds: tuple[float, ...] = SPEEDS
    trajectory_seeds: int = 2
    gallery_max: int = 8
    n_resamples: int = 2000

    def __post_init__(self) -> None:
        if not self.tables:
            self.tables = default_tables()


def default_tables() -> tuple[TableSpec, ...]:
    t1_scen = ("static16", "static24", "dyn4x4", "ped6", "agents8")
    return (
        TableSpec(
            "table1",
            "Table I: performance of the navigation methods",
            dict(METHODS),
            t1_scen,
            ("SUCC", "CUR", "LEN", "TIME"),
            PAPER_TABLE1,
        ),
        TableSpec(
            "table2",
            "Table II: average change of the steering angle",
            dict(METHODS),
            ("static24", "dyn4x4", "agents8"),
            ("dtheta",),
            PAPER_TABLE2,
        ),
        TableSpec(
            "table3",
            "Table III: PathRL vs TEB on long routes (collisions counted, run continued)",
            {"PathRL": METHODS["PathRL"], "TEB": METHODS["TEB"]},
            ("long_routes_static", "long_routes"),
            ("SUCC", "NCOLL", "TIME"),
            PAPER_TABLE3,
            store="long",
            not_comparable=("NCOLL",),
            note="The paper's NCOLL is a total count over its runs (8 static routes x 5, 4 "
            "crowded routes x 5); ours is the mean number of collision events per episode, so "
            "the two are shown side by side but not compared. The paper's routes were Gazebo "
            "worlds; ours are the `long_routes` family (20 m x 20 m, 12-16 m routes).",
        ),
        TableSpec(
            "table4",
            "Table IV: path-based vs sensor-based frames",
            ABLATION_FRAMES,
            ("dyn4x4",),
            ("SUCC", "CUR", "LEN", "TIME"),
            PAPER_TABLE4,
        ),
        TableSpec(
            "table5",
            "Table V: with and without the straightness reward",
            ABLATION_REWARD,
            ("static24", "dyn4x4"),
            ("SUCC", "CUR", "LEN", "TIME"),
            PAPER_TABLE5,
        ),
        TableSpec(
            "table6",
            "Table VI (ours, not in the paper): the Bézier action map, and the follower",
            ABLATION_ACTION_MAP,
            ("static16", "static24", "dyn4x4"),
            ("SUCC", "CUR", "LEN", "TIME", "dtheta"),
            {},
            note="The box map (h = a h_max, the paper's semi-discrete action with the "
            "largest box whose paths all stay within the robot's curvature limit) turns at "
            "most 39 degrees per path; the second-difference map (navkit.learned.bezier) keeps "
            "the same bound and turns up to 67; the steering-relative map keeps that bound and "
            "starts every path at the robot's current curvature (within 0.75 1/m), and its "
            "paths are continued past their end along their end curvature. The first four: "
            "same reward, curriculum and SAC settings, seed 0, pure pursuit in training. The "
            "default fine-tunes the fourth for 90k env steps under pure pursuit with a 0.75 m "
            "look-ahead (instead of 0.45 m at 0.6 m/s), with a steering-change penalty of 40 per "
            "rad and static24 in the scenes; the fourth runs here with that look-ahead too, "
            "chosen for it on validation seeds. All trained here (see their model cards).",
        ),
        TableSpec(
            "table7",
            "Table VII (ours, not in the paper): a host-side path shield",
            SHIELD,
            ("static16", "static24", "dyn4x4", "agents8"),
            ("SUCC", "CUR", "LEN", "TIME", "dtheta"),
            {},
            note="The shield checks each path the policy outputs, continued 0.6 m along its "
            "end curvature, against the observed static obstacles and walls (moving agents "
            "are left to the policy: `shield_agents=false`); a path whose "
            "footprint comes within 0.1 m is replaced by the candidate (64 draws from the "
            "policy's Gaussian and a 27-action grid) the critic values most among those that "
            "stay clear. It is not the paper's method: the PathRL rows of Tables I-II are the "
            "policy alone. Settings chosen on validation seeds (docs/NOTES.md, eighth session).",
        ),
    )


# -- availability ---------------------------------------------------------------------------


@dataclass
class Availability:
    runs: dict[str, PlannerRun] = field(default_factory=dict)
    """Spec -> run, for planners that could be made."""
    missing: dict[str, str] = field(default_factory=dict)
    """Spec -> why it is not available."""
    missing_scenarios: dict[str, str] = field(default_factory=dict)


def check_availability(
    specs: Sequence[str],
    scenarios: Sequence[str],
    follower: str | None,
    skip: Sequence[str] = (),
) -> Availability:
    """Try to make every planner and scenario; record what fails and why (one line).
    ``follower`` None gives each path planner its own (``preferred_follower``). Specs whose
    planner id is in ``skip`` are not made and are listed as skipped."""
    from navkit.registry import (
        UnknownIdError,
        follower_spec_for,
        make_follower,
        make_planner,
        parse_spec,
        planner_ids,
    )

    av = Availability()
    if follower is not None:
        make_follower(follower)  # an unknown follower is an error, not a missing planner
    unknown = sorted(set(skip) - set(planner_ids()))
    if unknown:
        raise UnknownIdError(f"--skip: unknown planner(s) {unknown}; known: {planner_ids()}")
    for spec in dict.fromkeys(specs):
        if parse_spec(spec)[0] in skip:
            av.missing[spec] = "skipped (--skip): not run in this build; cached rows stay cached"
            continue
        try:
            p = make_planner(spec)
        except Exception as e:  # any failure to build = not available, with the reason
            av.missing[spec] = f"{type(e).__name__}: {str(e).strip().splitlines()[0]}"
            continue
        f = follower_spec_for(p, follower)
        av.runs[spec] = PlannerRun(
            spec,
            f,
            collect_provenance(
                p,
                None if f == "none" else make_follower(f),
                extra_config={"stop_on_collision": True},
            ),
        )
        p.close()
    for sc in dict.fromkeys(scenarios):
        try:
            resolve_variant(sc, 0)
        except NavkitError as e:
            av.missing_scenarios[sc] = str(e).splitlines()[0]
    return av


# -- running ----------------------------------------------------------------------------------


@dataclass
class ExperimentLog:
    name: str
    episodes: int
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    wall_s: float = 0.0


def _run(
    name: str,
    store: EpisodeStore,
    scenarios: Sequence[str],
    episodes: int,
    runs: Sequence[PlannerRun],
    runner: EpisodeRunner,
    workers: int,
    executor: Executor | None,
    seed: int,
    progress: bool,
) -> ExperimentLog:
    log = ExperimentLog(name, episodes)
    if not runs or not scenarios:
        return log
    for r in runs:  # the cache is only valid for the planner's current config and weights
        n = store.drop_other_configs(r.planner, r.follower, r.provenance.config_hash)
        if n:
            print(
                f"reports: {name}: {n} cached robot-episodes of {r.planner!r} came from "
                "another configuration or checkpoint; running them again",
                file=sys.stderr,
            )
    m = build_manifest(list(scenarios), episodes, seed)
    s = run_harness(
        m,
        list(runs),
        store,
        runner,
        workers=workers,
        progress=progress,
        desc=name,
        executor=executor,
    )
    if s.interrupted:
        raise KeyboardInterrupt
    log.ran, log.skipped, log.failed, log.wall_s = s.ran, s.skipped, s.failed, s.wall_s
    return log


def _rows_for(
    store: EpisodeStore, specs: Sequence[str], scenarios: Sequence[str], episodes: int, seed: int
) -> list[dict[str, Any]]:
    keys = {
        (e.scenario, e.seed, e.episode) for e in build_manifest(list(scenarios), episodes, seed)
    }
    return [
        r for r in store.iter_rows(list(specs)) if (r["scenario"], r["seed"], r["episode"]) in keys
    ]


def _metric_specs(columns: Sequence[str]) -> tuple[MetricSpec, ...]:
    return tuple(m for m in DEFAULT_METRICS if m.label in columns)


def _relabel(table: ResultsTable, labels: dict[str, str]) -> None:
    for r in table.rows:
        r.planner = labels.get(r.planner, r.planner)


# -- report page ----------------------------------------------------------------------------


def _iv(row: TableRow, col: str) -> Interval:
    return row.succ if col == "SUCC" else row.metrics[col]


def _agree(iv: Interval, paper: float | None) -> str:
    if paper is None or iv.n == 0 or not math.isfinite(iv.estimate):
        return ""
    if iv.low <= paper <= iv.high:
        return "agrees"
    return "ours higher" if iv.estimate > paper else "ours lower"


def _digits(col: str) -> int:
    return 4 if col == "dtheta" else 3


def table_markdown(
    spec: TableSpec, table: ResultsTable, av: Availability, counts_note: str = ""
) -> tuple[str, list[str]]:
    """Markdown with ours [95% CI] beside the paper's value, and the agreement list."""
    hs = (
        ["Scenario", "Method", "N"]
        + [f"{c} ours [95% CI]" for c in spec.columns]
        + [f"{c} paper" for c in spec.columns]
    )
    lines = ["| " + " | ".join(hs) + " |", "|" + "|".join("---" for _ in hs) + "|"]
    verdicts: list[str] = []
    have = {(r.scenario, r.planner): r for r in table.rows}
    for s in spec.scenarios:
        for label, pspec in spec.methods.items():
            paper = spec.paper.get((s, label), {})
            r = have.get((s, label))
            if r is None:
                if pspec not in av.runs and not paper:
                    continue
                why = av.missing.get(pspec) or av.missing_scenarios.get(s) or "no episodes"
                cells = [SCEN_LABELS.get(s, s), label, "0"] + ["not available"] * len(spec.columns)
                cells += [_fmt_paper(paper.get(c), c) for c in spec.columns]
                lines.append("| " + " | ".join(cells) + " |")
                if paper:
                    # The reason is listed once under "Not available"; repeat only others.
                    listed = pspec in av.missing
                    verdicts.append(
                        f"{label} on {s}: not available"
                        + (" (see *Not available*)." if listed else f" ({why}).")
                    )
                continue
            cells = [SCEN_LABELS.get(s, s), label, str(r.n)]
            for c in spec.columns:
                iv, d = _iv(r, c), _digits(c)
                cells.append(
                    "n/a"
                    if iv.n == 0 or not math.isfinite(iv.estimate)
                    else f"{iv.estimate:.{d}f} [{iv.low:.{d}f}, {iv.high:.{d}f}]"
                )
            cells += [_fmt_paper(paper.get(c), c) for c in spec.columns]
            lines.append("| " + " | ".join(cells) + " |")
            parts = []
            for c in spec.columns:
                if c in paper and c not in spec.not_comparable:
                    v = _agree(_iv(r, c), paper[c])
                    if v:
                        parts.append(f"{c} {v}")
            if parts:
                verdicts.append(f"{label} on {s}: " + ", ".join(parts) + ".")
    note = counts_note or spec.note
    if note:
        lines.append("")
        lines.append(note)
    return "\n".join(lines), verdicts


def _fmt_paper(v: float | None, col: str) -> str:
    if v is None:
        return "-"
    return f"{v:g}" if col == "NCOLL" else f"{v:.{_digits(col)}f}"


def claims(tables: dict[str, ResultsTable]) -> list[str]:
    """The paper's headline claims, checked on our numbers."""
    out = []
    t1 = tables.get("table1")
    if t1 is not None:
        by_s: dict[str, list[TableRow]] = {}
        for r in t1.rows:
            by_s.setdefault(r.scenario, []).append(r)
        for col, name in (("CUR", "lowest CUR"),):
            for s, rows in by_s.items():
                vals = {
                    r.planner: r.metrics[col].estimate
                    for r in rows
                    if math.isfinite(r.metrics[col].estimate) and r.planner in LEARNED
                }
                if "PathRL" in vals and len(vals) > 1:
                    best = min(vals, key=lambda k: vals[k])
                    ok = vals["PathRL"] <= vals[best]
                    out.append(
                        f"PathRL has the {name} of the DRL methods on {s}: "
                        + (
                            "yes"
                            if ok
                            else f"no ({best} {vals[best]:.3f} < PathRL {vals['PathRL']:.3f})"
                        )
                        + "."
                    )
    t2 = tables.get("table2")
    if t2 is not None:
        by_s2: dict[str, dict[str, float]] = {}
        for r in t2.rows:
            v = r.metrics["dtheta"].estimate
            if math.isfinite(v) and r.planner in LEARNED:
                by_s2.setdefault(r.scenario, {})[r.planner] = v
        for s, vals in by_s2.items():
            if "PathRL" in vals and len(vals) > 1:
                best = min(vals, key=lambda k: vals[k])
                out.append(
                    f"PathRL has the lowest delta-theta of the DRL methods on {s}: "
                    + ("yes" if vals["PathRL"] <= vals[best] else f"no ({best} is lower)")
                    + "."
                )
    if not out:
        out.append(
            "No headline claim could be checked: PathRL or its comparators are not available."
        )
    return out


# -- figures --------------------------------------------------------------------------------


def speed_figure(
    rows: list[dict[str, Any]],
    models: dict[str, str],
    scenarios: Sequence[str],
    speeds: Sequence[float],
    out: Path,
) -> list[dict[str, Any]]:
    """SUCC and CUR against the maximum speed; returns the plotted numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    label_of = {v: k for k, v in models.items()}
    variants = [f"{s}@max_speed={v:g}" for s in scenarios for v in speeds]
    table = build_table(
        rows, scenarios=variants, planners=list(models.values()), metrics=_metric_specs(("CUR",))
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
    for ax, t in zip(axes, ("SUCC (Wilson 95 %)", "CUR [1/m] (bootstrap 95 %)"), strict=True):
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

    sc = resolve_variant(scenario, seed)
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


def trajectory_figures(
    table: TableSpec, av: Availability, episodes_seeds: list[tuple[str, int]], out_dir: Path
) -> list[tuple[str, int, str, str]]:
    """One PNG per (scenario, seed, method): every method on the same seeds."""
    from navkit.render import plot_episodes

    out_dir.mkdir(parents=True, exist_ok=True)
    made = []
    for s, seed in episodes_seeds:
        for label, spec in table.methods.items():
            run = av.runs.get(spec)
            if run is None:
                continue
            sc, eps = _replay(spec, run.follower, s, seed, True)
            path = out_dir / f"{_safe(s)}_{seed}_{_safe(label)}.png"
            outs = ", ".join(sorted({e.outcome.value for e in eps}))
            plot_episodes(sc, eps, path, title=f"{s} seed {seed} - {label} - {outs}")
            made.append((s, seed, label, path.name))
    return made


def failure_gallery(
    rows: list[dict[str, Any]],
    labels: dict[str, str],
    gallery_max: int,
    out_dir: Path,
    stop_on_collision: dict[str, bool],
) -> tuple[list[dict[str, Any]], int]:
    """Replay failed episodes to PNG under ``out_dir/<cause>/``; returns the failure list
    (with whether each replay reproduced the stored outcome) and the replay mismatches.
    Images an earlier build left there that this one did not draw are removed, so the gallery
    shows exactly the listed failures."""
    from navkit.render import plot_episodes

    failures: dict[tuple[str, int, int, str], list[dict[str, Any]]] = {}
    for r in rows:
        if not r["success"]:
            failures.setdefault((r["planner"], r["seed"], r["episode"], r["scenario"]), []).append(
                r
            )
    listed: list[dict[str, Any]] = []
    shown: dict[tuple[str, str, str], int] = {}
    mismatches = 0
    drawn: set[Path] = set()
    for (planner, seed, ep, scen), rs in sorted(failures.items()):
        for r in rs:
            cause = CAUSES.get(r["outcome"], r["outcome"])
            listed.append(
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
        cause = CAUSES.get(rs[0]["outcome"], rs[0]["outcome"])
        k = (cause, planner, scen)
        if shown.get(k, 0) >= gallery_max or rs[0]["outcome"] == ERROR_OUTCOME:
            continue
        shown[k] = shown.get(k, 0) + 1
        sc, eps = _replay(
            planner,
            rs[0]["follower"],
            scen,
            seed,
            stop_on_collision.get(planner + "|" + scen, True),
        )
        stored = {r["robot"]: r["outcome"] for r in rs}
        ok = all(eps[i].outcome.value == o for i, o in stored.items() if i < len(eps))
        mismatches += not ok
        d = out_dir / _safe(cause.replace(" ", "_"))
        d.mkdir(parents=True, exist_ok=True)
        path = d / f"{_safe(labels.get(planner, planner))}_{_safe(scen)}_{seed}.png"
        plot_episodes(
            sc,
            eps,
            path,
            title=f"{labels.get(planner, planner)} {scen} seed "
            f"{seed}: {', '.join(sorted(set(stored.values())))}",
        )
        drawn.add(path)
        for item in listed[-len(rs) :]:
            item["image"] = str(path.relative_to(out_dir.parent))
            item["replay_matches"] = ok
    for stale in sorted(out_dir.glob("*/*.png")):
        if stale not in drawn:
            stale.unlink()
    for d in out_dir.glob("*/"):
        if d.is_dir() and not any(d.iterdir()):
            d.rmdir()
    return listed, mismatches


# -- main -----------------------------------------------------------------------------------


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
    av = check_availability(all_specs, all_scen, cfg.follower, cfg.skip)
    out.mkdir(parents=True, exist_ok=True)
    cache.mkdir(parents=True, exist_ok=True)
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
            sec = [f"## {t.title}", "", md, ""]
            if verdicts:
                sec += (
                    ["Against the paper (paper value inside our 95 % interval = agrees):", ""]
                    + [f"- {v}" for v in verdicts]
                    + [""]
                )
            sec.append(
                f"Files: `{t.id}.csv`, `{t.id}.md`, `{t.id}.tex`"
                + (f", paired tests against PathRL `{t.id}_pairwise.md`" if pw else "")
                + "."
            )
            sections.append("\n".join(sec))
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
        sections.append(
            "\n".join(
                [
                    "## Speed robustness",
                    "",
                    "Models trained at 0.2 m/s, tested with the robot's maximum speed raised "
                    f"({', '.join(f'{v:g}' for v in cfg.speeds)} m/s) on the same scenes; "
                    f"{speed_eps} episodes per point. Each policy's outputs scale to the "
                    "tested maximum (planner option `speed_from_robot`: the velocity policies' "
                    "speed action and observed speed, PathRL's path speed), as the paper's "
                    "test; before session 7 they kept their 0.2 m/s and every curve was flat.",
                    "",
                    "![speed robustness](speed_robustness.png)",
                    "",
                    ("Not available: " + "; ".join(sp_missing)) if sp_missing else "",
                    "Numbers: `speed_robustness.csv`.",
                ]
            )
        )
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
        sections.append(
            "## Trajectories (every method on the same seeds)\n\n"
            + (traj_md or "No figures (no method available).")
        )
        sections.append("## Failure gallery\n\n" + (gallery_md or "No failures recorded."))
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


def estimate_wall(
    all_rows: list[tuple[str, list[dict[str, Any]]]], workers: int, sizes: tuple[int, ...]
) -> dict[str, float]:
    """Wall time [s] a run of ``--episodes E`` would take for each ``E`` in ``sizes``: the
    mean stored wall time of an episode of every (table store, planner, scenario) cell times
    the episodes that cell gets at size ``E`` (E for the main tables, ``max(20, E // 10)``
    for the long routes), over ``workers``. Cached episodes are what it measures, so the
    estimate inherits the load of the machine that ran them; the speed sweep is left out."""
    walls: dict[tuple[str, str, str], dict[tuple[int, int], float]] = {}
    for store_name, rows in all_rows:
        for r in rows:
            w = r.get("wall_s")
            if w is None or not math.isfinite(float(w)):
                continue
            cell = walls.setdefault((store_name, r["planner"], r["scenario"]), {})
            cell[(int(r["seed"]), int(r["episode"]))] = float(w)  # one per episode
    out: dict[str, float] = {}
    for e in sizes:
        cpu = 0.0
        for (store_name, _, _), eps in walls.items():
            n = max(20, e // 10) if store_name == "long" else e
            cpu += sum(eps.values()) / len(eps) * n
        out[str(e)] = cpu / workers
    return out


def _write_csv(path: Path, recs: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as fh:
        if recs:
            w = csv.DictWriter(fh, fieldnames=list(recs[0]), lineterminator="\n")
            w.writeheader()
            w.writerows(recs)


def _trajectory_md(made: list[tuple[str, int, str, str]]) -> str:
    if not made:
        return ""
    methods = list(dict.fromkeys(m for _, _, m, _ in made))
    lines = [
        "| scenario, seed | " + " | ".join(methods) + " |",
        "|---|" + "|".join("---" for _ in methods) + "|",
    ]
    for s, seed in dict.fromkeys((s, seed) for s, seed, _, _ in made):
        cells = []
        for m in methods:
            f = next((f for s2, sd, m2, f in made if (s2, sd, m2) == (s, seed, m)), None)
            cells.append(f"![{m}](trajectories/{f})" if f else "-")
        lines.append(f"| {s}, {seed} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _gallery_md(listed: list[dict[str, Any]], cap: int, mismatches: int) -> str:
    if not listed:
        return ""
    counts: dict[tuple[str, str], int] = {}
    for item in listed:
        k = (item["cause"], item["method"])
        counts[k] = counts.get(k, 0) + 1
    causes = sorted({c for c, _ in counts})
    methods = sorted({m for _, m in counts})
    lines = [
        f"Failed robot-episodes by cause (all {len(listed)} listed in `failures.csv`; at "
        f"most {cap} replayed per cause x method x scenario, images under `failures/`). "
        f"Replays that did not reproduce the stored outcome: {mismatches}.",
        "",
        "| cause | " + " | ".join(methods) + " |",
        "|---|" + "|".join("---" for _ in methods) + "|",
    ]
    for c in causes:
        lines.append(f"| {c} | " + " | ".join(str(counts.get((c, m), 0)) for m in methods) + " |")
    imgs = list(dict.fromkeys(i["image"] for i in listed if i["image"]))[:24]
    if imgs:
        lines += ["", " ".join(f"![]({p})" for p in imgs)]
    return "\n".join(lines)


def _page(
    cfg: ReportConfig,
    av: Availability,
    sections: list[str],
    claim_lines: list[str],
    timing: dict[str, Any],
    prov: dict[str, Any],
) -> str:
    commit, dirty = prov["git"]
    na = [f"- `{s}`: {why}" for s, why in av.missing.items()]
    na += [f"- scenario `{s}`: {why}" for s, why in av.missing_scenarios.items()]
    head = [
        "# navkit: the PathRL paper's experiments, reproduced",
        "",
        "Generated by `make reports` (`python -m navkit.evaluation.reports`) from the "
        "repository and its shipped checkpoints; every number below comes from the episode "
        "stores it writes, and rerunning it with the same seeds and checkpoints gives the same "
        "numbers.",
        "",
        f"- Episodes per scenario: {cfg.episodes} (speed sweep {timing['speed_episodes']} "
        f"per point, long routes {timing['long_episodes']} per family); base seed {cfg.seed}; "
        "every method runs the same seeds (paired).",
        f"- Code: git {commit or 'unknown'}{' (uncommitted changes)' if dirty else ''}; "
        f"navkit {prov['dependencies'].get('navkit')}; full versions and each planner's "
        "config and checkpoint hashes in `provenance.json`.",
        f"- Wall time of this run: {timing['total_wall_s']:.0f} s with {timing['workers']} "
        "worker process(es) (`timing.json`; cached episodes are not rerun, so a second run "
        "only redraws)."
        + (
            " Estimated from the stored episode times: "
            + ", ".join(
                f"{float(v) / 3600:.1f} h for `--episodes {k}`"
                for k, v in timing["estimated_wall_s"].items()
            )
            + "."
            if timing.get("estimated_wall_s")
            else ""
        ),
        "- Intervals: SUCC Wilson 95 %; CUR, LEN, TIME, delta-theta over successful "
        "episodes and NCOLL over all, BCa bootstrap 95 % of the mean. N counts "
        "robot-episodes (agents8 has 8 robots per episode; its intervals treat them as "
        "independent and are somewhat too narrow).",
        "- Metrics as defined in `navkit.metrics`: CUR is the arc-length-weighted mean "
        "absolute curvature of the driven path [1/m]; delta-theta the mean absolute change "
        "of the front-wheel angle per 0.1 s step [rad]. The paper gives no formula for "
        "either, so agreement in absolute value is not expected to be exact. LEN and TIME "
        "average over successful episodes as in the paper; CUR and delta-theta do too here "
        "(the paper's wording for CUR, 'at each episode', may mean all episodes).",
        "",
        "## Not available",
        "",
        *(na or ["Every method and scenario was available."]),
        "",
        "## Headline claims of the paper, checked",
        "",
        "Point estimates; the paired tests on the shared seeds are in `table1_pairwise.md` "
        "and `table2_pairwise.md`.",
        "",
        *[f"- {c}" for c in claim_lines],
        "",
    ]
    return "\n".join(head) + "\n" + "\n\n".join(sections) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m navkit.evaluation.reports", description=(__doc__ or "").split("\n\n")[0]
    )
    ap.add_argument("--episodes", type=int, default=1000, help="episodes per scenario (1000)")
    ap.add_argument("--speed-episodes", type=int, default=None)
    ap.add_argument("--long-episodes", type=int, default=None)
    ap.add_argument("--workers", type=int, default=None, help="default: all cores")
    ap.add_argument("--out", default="reports")
    ap.add_argument("--cache", default="runs/reports")
    ap.add_argument("--seed", type=int, default=0)
    add_executor_arguments(ap)
    ap.add_argument("--gallery-max", type=int, default=8)
    ap.add_argument(
        "--skip",
        default="",
        help="comma-separated planner ids not to run in this build (e.g. one still training)",
    )
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    try:
        executor = executor_from_args(args)
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
        cfg = ReportConfig(
            episodes=args.episodes,
            speed_episodes=args.speed_episodes,
            long_episodes=args.long_episodes,
            seed=args.seed,
            gallery_max=args.gallery_max,
            skip=tuple(s for s in args.skip.split(",") if s),
        )
        res = build_reports(
            cfg,
            Path(args.out),
            Path(args.cache),
            workers=args.workers,
            progress=not args.no_progress,
            executor=executor,
        )
    except NavkitError as e:
        print(f"navkit: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("navkit: interrupted; finished episodes are cached, rerun to resume", file=sys.stderr)
        return 130
    av = res["availability"]
    print(
        f"report written to {args.out}/README.md in {res['timing']['total_wall_s']:.0f} s; "
        f"{len(av.missing)} planner spec(s) not available"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
