"""Several training seeds of one method: which models they are, and their mean row.

The paper reports the mean of 3 trained models per learned method. A method of the report is
one planner spec (``pathrl``, ``pathrl:checkpoint=sensor_frames``); its training seeds are
the shipped models ``<algorithm>/<name>`` (seed 0, the model the spec names) and
``<algorithm>/<name>-seed<k>`` (k = 1, 2, ...), made by the same config with ``--seed k``
(``navkit train ALGO --config C --seeds 0,1,2``; naming in
:func:`navkit.learned.model_store.seed_model_name`). :func:`navkit.registry.seed_specs`
lists the specs of the seeds that are shipped (each planner's ``seed_options`` hook);
:func:`combine_seeds` turns a table with one row per seed into one
row per method:

* each column's estimate is the mean over the seeds of each seed's own estimate (every seed
  weighs the same, as "the mean of 3 models");
* its interval is the spread between the seeds, the lowest and the highest seed's estimate
  (not a confidence interval: with 3 seeds a between-seed interval would be mostly width);
* ``N`` is the robot-episodes of all seeds together, ``n_seeds`` how many seeds the row has.

A method with one shipped seed keeps its per-episode confidence intervals. Paired tests
against the reference method pair episodes of the seed-0 models.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from navkit.evaluation.stats import Interval
from navkit.evaluation.tables import ResultsTable, TableRow


def _spread(values: Sequence[Interval]) -> Interval:
    """Mean of the seeds' finite estimates; interval: their lowest and highest; n: all."""
    est = [v.estimate for v in values if v.n > 0 and math.isfinite(v.estimate)]
    n = sum(v.n for v in values)
    if not est:
        return Interval(math.nan, math.nan, math.nan, n)
    return Interval(sum(est) / len(est), min(est), max(est), n)


def combine_seeds(table: ResultsTable, seeds: Mapping[str, Sequence[str]]) -> ResultsTable:
    """One row per (scenario, method) from a table with one row per (scenario, seed spec).

    ``seeds`` maps a method's spec (its seed-0 spec) to all its seed specs (seed 0 first,
    :func:`navkit.registry.seed_specs`); a method with one spec keeps its row as it is. A
    method's row combines the seeds that have rows in that scenario (``n_seeds`` says how many); its
    follower is seed 0's. Row order: the table's order of the methods' seed-0 rows."""
    owner = {s: method for method, specs in seeds.items() for s in specs}
    rows_of: dict[tuple[str, str], list[TableRow]] = {}
    order: list[tuple[str, str]] = []
    for r in table.rows:
        method = owner.get(r.planner, r.planner)
        key = (r.scenario, method)
        if key not in rows_of:
            rows_of[key] = []
            order.append(key)
        rows_of[key].append(r)
    out: list[TableRow] = []
    for scenario, method in order:
        group = rows_of[(scenario, method)]
        if len(seeds.get(method, ())) <= 1 or len(group) == 1:  # one seed: its own intervals
            out.extend(group)
            continue
        lat = [r.latency_mean_ms for r in group if math.isfinite(r.latency_mean_ms)]
        p95 = [r.latency_p95_ms for r in group if math.isfinite(r.latency_p95_ms)]
        first = next((r for r in group if r.planner == method), group[0])
        out.append(
            TableRow(
                scenario,
                method,
                first.follower,
                n=sum(r.n for r in group),
                n_errors=sum(r.n_errors for r in group),
                succ=_spread([r.succ for r in group]),
                metrics={
                    m.label: _spread([r.metrics[m.label] for r in group]) for m in table.metrics
                },
                latency_mean_ms=sum(lat) / len(lat) if lat else math.nan,
                latency_p95_ms=max(p95) if p95 else math.nan,
                n_plans=sum(r.n_plans for r in group),
                n_not_counted=sum(r.n_not_counted for r in group),
                n_seeds=len(group),
            )
        )
    return ResultsTable(out, table.metrics, table.confidence)
