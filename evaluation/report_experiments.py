"""The report's experiments: which methods run on which scenarios, with which settings.

A :class:`TableSpec` is one table (methods x scenarios x columns, with the paper's cells
beside ours); :class:`ReportConfig` is everything ``make reports`` runs. Availability
checking (a planner that cannot be made is listed, not a crash), running one experiment
through the harness and reading its rows back live here too.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from navkit.evaluation.harness import EpisodeRunner, Executor, PlannerRun, run_harness
from navkit.evaluation.manifest import build_manifest, validate_scenario
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.report_paper import (
    LEARNED,
    METHODS,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    PAPER_TABLE4,
    PAPER_TABLE5,
    PaperCells,
)
from navkit.evaluation.store import EpisodeStore
from navkit.evaluation.tables import DEFAULT_METRICS, MetricSpec, ResultsTable

from navkit.config import NavkitError
from navkit.registry import seed_specs
from navkit.scenarios import MAP_FAMILIES, MAP_ROUTES

#: The 0.2 m/s models of the speed-robustness figure (planner option naming the checkpoint).
SPEED_MODELS: dict[str, str] = {
    m: f"{METHODS[m]}:checkpoint=speed02,speed_from_robot=true" for m in LEARNED
}
"""The 0.2 m/s models, each commanding fractions of the tested robot's ``max_speed`` (the
variant ``family@max_speed=v``), not of its training speed."""
SPEEDS = (0.2, 0.4, 0.6, 0.8)

#: Ablation variants of PathRL. The ablation models were trained with the config of the
#: second-difference-map model ``sd74k`` and one change, for its 74,070 env steps, so the
#: reference row is that model, not the shipped default (another action map).
ABLATION_FRAMES: dict[str, str] = {
    "PathRL, path-based frames": "pathrl:checkpoint=sd74k",
    "PathRL, sensor-based frames": "pathrl:checkpoint=sensor_frames",
}
ABLATION_REWARD: dict[str, str] = {
    "PathRL with r_straight": "pathrl:checkpoint=sd74k",
    "PathRL without r_straight": "pathrl:checkpoint=no_straight",
}
#: Our own ablation (not in the paper): how the action maps to the control points.
ABLATION_ACTION_MAP: dict[str, str] = {
    "PathRL, box map": "pathrl:checkpoint=box",
    "PathRL, second-difference map": "pathrl:checkpoint=sd_final",
    "PathRL, second-difference map, 74k snapshot": "pathrl:checkpoint=sd74k",
    "PathRL, steering-relative map + arc extension, 110k": "pathrl:checkpoint=relative110k",
    "PathRL, same, fine-tuned: 0.75 m look-ahead, steering penalty": "pathrl:checkpoint=la45_ft",
    "PathRL, same recipe from scratch in self-play, continued on a static-weighted mix "
    "(shipped default)": "pathrl",
}
"""The first two rows are the final checkpoints of two runs that differ only in the map; the
third is a snapshot of the second run chosen on validation seeds; the fourth is the final
model of a run that differs from the second only in the map (steering-relative), the steering
observation and the arc extension of its paths (110k env steps instead of 214k); the fifth
fine-tunes the fourth for 90k env steps under pure pursuit with a 0.75 m look-ahead, with the
steering-change penalty and static24 in the scene mix; the sixth, the shipped default,
trains the fourth's and fifth's recipe again from scratch in self-play (every robot of
agents8 driven by the policy) and continues it for 87k env steps with static16 and static24
at 0.35 each of the mix. Each row runs with its own follower (``preferred_follower``: the
fourth with the 0.75 m look-ahead chosen for it on validation seeds)."""

#: Ours, not the paper's method: the default policy with the host-side path shield
#: (navkit.learned.shield), beside the policy alone and TEB (a classical planner that checks
#: its own trajectories against the same obstacles).
SHIELD: dict[str, str] = {
    "PathRL (policy alone)": "pathrl",
    "PathRL + path shield": "pathrl:shield=true",
    "TEB": "teb:jit=true",
}


def _route_families(crowd: bool) -> tuple[str, ...]:
    """One ``<family>_route<k>`` scenario per route of the shipped maps' static (or crowd)
    families (:data:`navkit.scenarios.MAP_ROUTES`)."""
    return tuple(
        f"{fam}_route{k}"
        for fam in MAP_FAMILIES
        if fam.endswith("_crowd") == crowd
        for k in range(len(MAP_ROUTES[fam]))
    )


#: Table III's routes: every route of the shipped building maps, one scenario each (a
#: route's episodes differ only by seed: pedestrians, noise). 8 static, 4 with 25-35
#: social-force pedestrians, as the paper's 8 + 4 "global paths".
TABLE3_STATIC_ROUTES: tuple[str, ...] = _route_families(crowd=False)
TABLE3_CROWD_ROUTES: tuple[str, ...] = _route_families(crowd=True)
TABLE3_RUNS = 5
"""Runs (seeds) per route, as the paper's 5."""
TABLE3_GROUPS: dict[str, tuple[str, ...]] = {
    "map_routes_static": TABLE3_STATIC_ROUTES,
    "map_routes_crowd": TABLE3_CROWD_ROUTES,
}
"""Table III's columns: the static routes pooled, the crowded routes pooled."""

#: The paper's Table III with NCOLL as collision events per run (its counts over 40 static
#: and 20 crowded runs), so that it compares with our mean over the same number of runs.
PAPER_TABLE3_MAP: PaperCells = {
    (group, method): {
        **cells,
        "NCOLL": cells["NCOLL"] / (TABLE3_RUNS * len(TABLE3_GROUPS[group])),
    }
    for (paper_scen, method), cells in PAPER_TABLE3.items()
    for group in TABLE3_GROUPS
    if paper_scen == ("long_routes_static" if group == "map_routes_static" else "long_routes")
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
    episodes: int | None = None
    """Episodes per scenario when the table fixes it (Table III: 5 runs per route), unless
    ``ReportConfig.long_episodes`` is given; None: the report's own count."""
    groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Table columns that pool several scenarios (group name -> its scenarios); the
    per-scenario rows go to ``<id>_routes.*`` beside the pooled table."""
    labels: dict[str, str] = field(default_factory=dict)
    """Display names of scenarios and groups (else ``report_paper.SCEN_LABELS``)."""
    figures: tuple[str, ...] = ()
    """Method labels drawn on the first seed of every scenario (``<id>_routes/*.png``)."""

    def columns_of(self) -> tuple[str, ...]:
        """The table's columns: its groups (in order), then scenarios in no group."""
        grouped = {s for g in self.groups.values() for s in g}
        present = [g for g, members in self.groups.items() if set(members) & set(self.scenarios)]
        return tuple(present) + tuple(s for s in self.scenarios if s not in grouped)

    def group_of(self, scenario: str) -> str:
        return next((g for g, m in self.groups.items() if scenario in m), scenario)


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
    model_seeds: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """Method spec -> the specs of its training seeds, seed 0 (the spec itself) first. A
    method not given here gets the shipped seeds of its model
    (:func:`navkit.registry.seed_specs`); a method with several seeds is
    reported as the mean over them (:func:`navkit.evaluation.seed_means.combine_seeds`)."""

    def __post_init__(self) -> None:
        if not self.tables:
            self.tables = default_tables()
        methods = [s for t in self.tables for s in t.methods.values()]
        for spec in dict.fromkeys([*methods, *self.speed_models.values()]):
            if spec not in self.model_seeds:
                self.model_seeds[spec] = seed_specs(spec)

    def seeds_of(self, specs: Iterable[str]) -> dict[str, tuple[str, ...]]:
        """``specs`` (deduplicated, in order) -> the specs of their training seeds."""
        return {s: self.model_seeds.get(s, (s,)) for s in dict.fromkeys(specs)}

    def with_seeds(self, specs: Iterable[str]) -> list[str]:
        """Every seed spec of ``specs``: the specs the harness runs."""
        return list(dict.fromkeys(x for ss in self.seeds_of(specs).values() for x in ss))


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
            note="The methods: PathRL outputs a short Bézier path every decision, driven by "
            "its pure-pursuit follower; PPO, SAC and PSD output speed and steering every 0.1 s "
            "(PSD with a pedestrian map); TEB is a timed-elastic-band trajectory optimiser and "
            "OMPL a sampling planner (BIT*) whose paths pure pursuit drives, neither learned. "
            "Every learned method is its shipped checkpoint (model cards on the documentation's "
            "*Models* page).",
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
            "Table III: global routes through building maps (collisions counted, run continued)",
            dict(METHODS),
            TABLE3_STATIC_ROUTES + TABLE3_CROWD_ROUTES,
            ("SUCC", "NCOLL", "TIME"),
            PAPER_TABLE3_MAP,
            store="long",
            episodes=TABLE3_RUNS,
            groups=dict(TABLE3_GROUPS),
            labels={
                "map_routes_static": f"Map routes, static ({len(TABLE3_STATIC_ROUTES)} routes)",
                "map_routes_crowd": f"Map routes, 25-35 pedestrians "
                f"({len(TABLE3_CROWD_ROUTES)} routes)",
            },
            figures=("PathRL", "TEB"),
            note="Every route of the shipped building maps (office, warehouse, hall; "
            "`docs/maps.md`), each a scenario `<map>_route<k>` run with "
            f"{TABLE3_RUNS} seeds (the seed varies the pedestrians and the sensor noise, not the "
            "route), every method under the same global route (`route: auto`: A* on the known "
            "map, the sub-goal 2 m ahead on it, `navkit.routes`). A collision is counted and "
            "the run goes on. NCOLL is the mean number of collision events per run; the "
            "paper's column is its total count divided by its runs (40 static, 20 crowded). "
            "The paper's routes are Gazebo buildings; ours are the three shipped maps.",
        ),
        TableSpec(
            "table3_open",
            "Table III, open arena (ours): PathRL vs TEB on long routes without a map",
            {"PathRL": METHODS["PathRL"], "TEB": METHODS["TEB"]},
            ("long_routes_static", "long_routes"),
            ("SUCC", "NCOLL", "TIME"),
            PAPER_TABLE3,
            store="long",
            not_comparable=("NCOLL",),
            note="Not the paper's setting: the `long_routes` families are open 20 m x 20 m "
            "arenas with 8 obstacles and 12-16 m routes, where no global route is needed. The "
            "paper's NCOLL is a total count over its runs; ours is the mean per episode, shown "
            "beside it but not compared.",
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
            "fifth fine-tunes the fourth for 90k env steps under pure pursuit with a 0.75 m "
            "look-ahead (instead of 0.45 m at 0.6 m/s), with a steering-change penalty of 40 per "
            "rad and static24 in the scenes; the shipped default is the fourth's and fifth's "
            "recipe trained again from scratch with self-play in every stage, continued for "
            "87k env steps with static16 and static24 at 0.35 each of the scene mix. The fourth "
            "runs here with the 0.75 m look-ahead too, chosen for it on validation seeds. All "
            "trained here (see their model cards in the documentation's *Models* page).",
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
            "policy alone. Settings chosen on validation seeds (docs/NOTES.md, *The path shield*).",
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
            validate_scenario(sc, 0)  # built as navkit run builds it, agents included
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


def estimate_wall(
    all_rows: list[tuple[str, list[dict[str, Any]]]],
    workers: int,
    sizes: tuple[int, ...],
    fixed: dict[str, int] | None = None,
) -> dict[str, float]:
    """Wall time [s] a run of ``--episodes E`` would take for each ``E`` in ``sizes``: the
    mean stored wall time of an episode of every (table store, planner, scenario) cell times
    the episodes that cell gets at size ``E`` (E for the main tables, ``max(20, E // 10)``
    for the long routes, ``fixed[scenario]`` for a scenario of a table that fixes its count,
    as Table III's 5 runs per route), over ``workers``. Cached episodes are what it
    measures, so the estimate inherits the load of the machine that ran them; the speed sweep
    is left out."""
    fixed = fixed or {}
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
        for (store_name, _, scenario), eps in walls.items():
            n = max(20, e // 10) if store_name == "long" else e
            n = fixed.get(scenario, n)
            cpu += sum(eps.values()) / len(eps) * n
        out[str(e)] = cpu / workers
    return out
