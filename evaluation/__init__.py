"""Evaluation harness: paired episode manifests, a crash-safe results store, parallel runs,
the paper's tables with intervals, ``navkit compare`` and ``make reports``.

Modules: :mod:`~navkit.evaluation.stats` (intervals, paired tests),
:mod:`~navkit.evaluation.manifest`, :mod:`~navkit.evaluation.store`,
:mod:`~navkit.evaluation.provenance`, :mod:`~navkit.evaluation.harness`,
:mod:`~navkit.evaluation.tables`, :mod:`~navkit.evaluation.compare_cli`,
:mod:`~navkit.evaluation.reports`, :mod:`~navkit.evaluation.testing` (fake runners).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from navkit.evaluation.harness import CoreRunner, PlannerRun, run_harness
    from navkit.evaluation.manifest import Manifest, ManifestEntry, build_manifest
    from navkit.evaluation.provenance import collect_provenance
    from navkit.evaluation.report_paper import METHODS, PAPER_TABLE1
    from navkit.evaluation.store import EpisodeStore
    from navkit.evaluation.tables import DEFAULT_METRICS, MetricSpec, build_table, table_records

__all__ = [
    "DEFAULT_METRICS",
    "METHODS",
    "PAPER_TABLE1",
    "CoreRunner",
    "EpisodeStore",
    "Manifest",
    "ManifestEntry",
    "MetricSpec",
    "PlannerRun",
    "build_manifest",
    "build_table",
    "collect_provenance",
    "run_harness",
    "table_records",
]
"""The public API other packages (``navkit.learned``, users' scripts) may import from
``navkit.evaluation``; each name is imported from its module on first use, so importing the
package stays cheap (no pandas for ``navkit list``)."""

_WHERE = {
    "CoreRunner": "harness",
    "PlannerRun": "harness",
    "run_harness": "harness",
    "Manifest": "manifest",
    "ManifestEntry": "manifest",
    "build_manifest": "manifest",
    "collect_provenance": "provenance",
    "METHODS": "report_paper",
    "PAPER_TABLE1": "report_paper",
    "EpisodeStore": "store",
    "DEFAULT_METRICS": "tables",
    "MetricSpec": "tables",
    "build_table": "tables",
    "table_records": "tables",
}


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f"navkit.evaluation.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'navkit.evaluation' has no attribute {name!r}")
