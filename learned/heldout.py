"""Held-out evaluation of a learned model on the test seeds: what the model cards report.

The episodes run through the evaluation harness (:func:`navkit.evaluation.harness.run_harness`
with its :class:`~navkit.evaluation.harness.CoreRunner`, the runner of ``navkit compare`` and
``make reports``) and are aggregated by :func:`navkit.evaluation.tables.build_table`, so a card's
SUCC, CUR, LEN, TIME and delta-theta are the tables' numbers: SUCC with its Wilson interval,
CUR, LEN, TIME and delta-theta means over the **successful** episodes, collision rate over all
episodes, each with the tables' bootstrap interval. The seeds are the first ``episodes`` test
seeds of the seed plan (:func:`navkit.seeds.split_seeds`), the same for every family; each
robot of a multi-robot scene is an episode.

Results per family are flat records (:func:`navkit.evaluation.tables.table_records`, keys
``n``, ``succ``, ``succ_low``, ``succ_high``, ``cur``, ``len``, ``time``, ``dtheta``,
``collision`` with their ``_low`` / ``_high``, ``latency_mean_ms``, ...), what a card stores.
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

CARD_COLUMNS = ("CUR", "LEN", "TIME", "dtheta", "collision")
"""The table metrics a card shows beside SUCC (``collision``: rate over all episodes)."""


def card_metrics() -> tuple[Any, ...]:
    """The tables' metric columns (:data:`navkit.evaluation.tables.DEFAULT_METRICS`: CUR,
    LEN, TIME, delta-theta over successful episodes) and the collision rate over all."""
    from navkit.evaluation import DEFAULT_METRICS, MetricSpec

    by_label = {m.label: m for m in DEFAULT_METRICS}
    collision = MetricSpec("collision", "collision", "all", "", 3, "COLL")
    return (*(by_label[c] for c in CARD_COLUMNS if c in by_label), collision)


def heldout_manifest(
    families: Sequence[str], episodes: int, start: int = 0, split: str = "test"
) -> Any:
    """The manifest of ``episodes`` seeds of ``split`` (``test`` or ``validation``) for each
    family from offset ``start`` of that split (episode-major)."""
    from navkit.evaluation import Manifest, ManifestEntry

    from navkit.seeds import split_seeds

    seeds = {f: split_seeds(split, episodes, f, start) for f in families}
    entries = tuple(ManifestEntry(f, i, seeds[f][i]) for i in range(episodes) for f in families)
    return Manifest(tuple(families), episodes, 0, entries)


def evaluate(
    spec: str,
    families: Sequence[str],
    episodes: int,
    *,
    start: int = 0,
    follower: str | None = None,
    workers: int = 0,
    store: str | Path | None = None,
    progress: bool = False,
    split: str = "test",
) -> dict[str, dict[str, Any]]:
    """Run planner ``spec`` (e.g. ``pathrl:checkpoint=sensor-frames``) on the test seeds of
    ``families`` through the harness and aggregate as the tables do (module docstring).
    ``start``: offset of the first seed in the split (0: its first ``episodes`` seeds);
    ``split``: ``test`` (what cards report) or ``validation`` (what model selection uses).

    ``follower`` None: the planner's own (``preferred_follower``). ``workers``: harness worker
    processes (0: this process). ``store``: an episode store to keep (and resume from); None:
    a temporary one. Returns family -> record."""
    from navkit.evaluation import (
        EpisodeStore,
        PlannerRun,
        build_table,
        collect_provenance,
        run_harness,
        table_records,
    )

    from navkit.registry import follower_spec_for, make_follower, make_planner

    planner = make_planner(spec)
    follower_id = follower_spec_for(planner, follower)
    prov = collect_provenance(
        planner,
        None if follower_id == "none" else make_follower(follower_id),
        extra_config={"stop_on_collision": True},
    )
    planner.close()
    run = PlannerRun(spec, follower_id, prov)
    manifest = heldout_manifest(families, episodes, start, split)
    with tempfile.TemporaryDirectory(prefix="navkit-heldout-") as tmp:
        path = Path(store) if store is not None else Path(tmp) / "episodes.sqlite"
        with EpisodeStore(path) as st:
            run_harness(manifest, [run], st, workers=workers, progress=progress)
            rows = [r for r in st.iter_rows([spec]) if r["follower"] == follower_id]
        table = build_table(
            (r for r in rows if r["scenario"] in families and r["seed"] in _seeds(manifest)),
            scenarios=list(families),
            planners=[spec],
            metrics=card_metrics(),
        )
    out: dict[str, dict[str, Any]] = {}
    for rec in table_records(table):
        fam = rec.pop("scenario")
        for k in ("planner", "follower", "confidence"):
            rec.pop(k)
        out[fam] = rec
    return out


def _seeds(manifest: Any) -> set[int]:
    return {e.seed for e in manifest}
