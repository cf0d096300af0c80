"""The paper's results table, with intervals, and paired tests against a reference planner.

Per scenario x planner (rows are robot-episodes: a multi-robot scene contributes one row per
robot):

============  =================================================  ==========================
column        what                                               interval (95 %)
============  =================================================  ==========================
N             robot-episodes                                     -
SUCC          fraction reaching the goal without collision       Wilson score
CUR [1/m]     mean path curvature, **successful** episodes       bootstrap (BCa) of the mean
LEN [m]       mean driven length, successful episodes            bootstrap (BCa)
TIME [s]      mean episode time, successful episodes             bootstrap (BCa)
dtheta [rad]  mean per-step steering change, successful eps.     bootstrap (BCa)
NCOLL         mean collision events per episode, **all** eps.    bootstrap (BCa)
lat [ms]      planning-call wall time: mean and 95th percentile  - (calls are not independent)
ERR           planner raised (``planner_error``), and episodes   -
              that ended in an error (``+k not counted``)
============  =================================================  ==========================

The paper averages LEN and TIME "at each success episode"; CUR is worded "at each episode"
(which may mean all episodes) and delta-theta is not specified. Here CUR and delta-theta are
averaged over successful episodes too, so every path metric describes the same episodes and
a planner that collides early is not credited with a short, straight stub; ``over="all"`` in
a custom :class:`MetricSpec` changes that.

Error rows are not results: an episode that ended in an error outside the planner (outcome
``error``: its scene could not be built, its worker died) says nothing about the planner, is
rerun by the next run of the same command, and is left out of every column, N and SUCC
included; the ERR column shows how many there were (``0 +3 not counted``). A planner that
raised mid-episode (``planner_error``) is a result of that planner: a failure in SUCC,
counted in ERR, its partial episode's metrics kept.

Paired tests (:func:`pairwise_tests`) compare each planner with a reference on the shared
(scenario, seed, episode, robot) keys: McNemar's exact test for SUCC; for the continuous
metrics the Wilcoxon signed-rank p-value and a paired-bootstrap CI of the mean difference
(other - reference) on the keys where both succeeded (all keys for NCOLL). p-values are not
corrected for multiple comparisons.

Caveat: the intervals treat robot-episodes as independent; the robots of one multi-robot
episode are not, so for ``agents8`` the intervals are somewhat too narrow.
"""

from __future__ import annotations

import csv
import io
import math
import os
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from navkit.evaluation.stats import (
    Interval,
    PairedTest,
    bootstrap_mean_ci,
    mcnemar_exact,
    paired_bootstrap,
    wilcoxon_signed_rank,
    wilson_interval,
)
from navkit.evaluation.store import ERROR_OUTCOME

from navkit.config import ConfigError


@dataclass(frozen=True)
class MetricSpec:
    """A bootstrapped column of the table."""

    label: str
    key: str
    """Key in the stored per-episode metrics."""
    over: Literal["success", "all"]
    unit: str = ""
    digits: int = 3
    latex: str = ""


SUCC_LABEL = "SUCC"
CRASH_OUTCOMES = (ERROR_OUTCOME, "planner_error")
"""Outcomes counted in the ERR column: the episode raised in the harness (no metrics) or
the planner raised mid-episode (``run_episode``'s ``planner_error``; metrics of the partial
episode are kept)."""

DEFAULT_METRICS: tuple[MetricSpec, ...] = (
    MetricSpec("CUR", "curvature", "success", "1/m", 3, "CUR"),
    MetricSpec("LEN", "length", "success", "m", 3, "LEN (m)"),
    MetricSpec("TIME", "time", "success", "s", 3, "TIME (s)"),
    MetricSpec("dtheta", "delta_theta", "success", "rad", 4, r"$\Delta\theta$ (rad)"),
    MetricSpec("NCOLL", "n_collisions", "all", "", 3, "NCOLL"),
)


@dataclass
class TableRow:
    """One scenario x planner cell group."""

    scenario: str
    planner: str
    follower: str
    n: int
    """Robot-episodes with a result (error rows excluded)."""
    n_errors: int
    """Of ``n``: robot-episodes in which the planner raised (``planner_error``)."""
    succ: Interval
    metrics: dict[str, Interval] = field(default_factory=dict)
    latency_mean_ms: float = math.nan
    latency_p95_ms: float = math.nan
    n_plans: int = 0
    n_not_counted: int = 0
    """Robot-episodes that ended in an error (outcome ``error``): not in ``n`` or any column."""
    n_seeds: int = 1
    """Training seeds pooled in this row (:mod:`navkit.evaluation.seed_means`). Above 1,
    every value is the mean of the seeds' own estimates and its interval is the lowest and
    the highest seed's (written ``{low, high}``), not a confidence interval."""


@dataclass
class ResultsTable:
    rows: list[TableRow]
    metrics: tuple[MetricSpec, ...]
    confidence: float


def _cell_seed(base: int, *parts: str) -> int:
    return (zlib.crc32("|".join(parts).encode()) ^ base) & 0x7FFFFFFF


def _metric_value(row: dict[str, Any], key: str) -> float | None:
    v = row["metrics"].get(key)
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v)
    return None


def build_table(
    rows: Iterable[dict[str, Any]],
    *,
    scenarios: Sequence[str] | None = None,
    planners: Sequence[str] | None = None,
    metrics: Sequence[MetricSpec] = DEFAULT_METRICS,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> ResultsTable:
    """Aggregate store rows (:meth:`EpisodeStore.iter_rows` dicts) into the table.

    ``scenarios``/``planners`` fix the row order (and filter); by default the order of first
    appearance. Bootstrap seeds are derived from ``seed`` and the cell's names, so a cell's
    interval does not depend on which other cells are in the table.
    """
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    followers: dict[tuple[str, str], set[str]] = {}
    for r in rows:
        k = (r["scenario"], r["planner"])
        groups.setdefault(k, []).append(r)
        followers.setdefault(k, set()).add(r["follower"])
    scen_order = (
        list(scenarios) if scenarios is not None else list(dict.fromkeys(s for s, _ in groups))
    )
    plan_order = (
        list(planners) if planners is not None else list(dict.fromkeys(p for _, p in groups))
    )
    out = []
    for s in scen_order:
        for p in plan_order:
            g = groups.get((s, p))
            if not g:
                continue
            if len(followers[(s, p)]) > 1:
                raise ConfigError(
                    f"table: planner {p!r} on {s!r} has rows with several "
                    f"followers {sorted(followers[(s, p)])}; filter first"
                )
            ok_rows = [r for r in g if r["outcome"] != ERROR_OUTCOME]
            succ_rows = [r for r in ok_rows if r["success"]]
            tr = TableRow(
                s,
                p,
                next(iter(followers[(s, p)])),
                n=len(ok_rows),
                n_errors=sum(1 for r in ok_rows if r["outcome"] in CRASH_OUTCOMES),
                succ=wilson_interval(len(succ_rows), len(ok_rows), confidence),
                n_not_counted=len(g) - len(ok_rows),
            )
            for m in metrics:
                src = succ_rows if m.over == "success" else ok_rows
                vals = [v for v in (_metric_value(r, m.key) for r in src) if v is not None]
                tr.metrics[m.label] = bootstrap_mean_ci(
                    vals, confidence, n_resamples=n_resamples, seed=_cell_seed(seed, s, p, m.label)
                )
            lat = [np.asarray(r["latencies"], dtype=float) for r in ok_rows]
            all_lat = np.concatenate(lat) if lat else np.zeros(0)
            if all_lat.size:
                tr.latency_mean_ms = float(all_lat.mean() * 1e3)
                tr.latency_p95_ms = float(np.percentile(all_lat, 95) * 1e3)
            tr.n_plans = int(all_lat.size)
            out.append(tr)
    return ResultsTable(out, tuple(metrics), confidence)


# -- paired tests ---------------------------------------------------------------------------


@dataclass
class PairwiseRow:
    scenario: str
    planner: str
    reference: str
    metric: str
    test: PairedTest


def pairwise_tests(
    rows: Iterable[dict[str, Any]],
    reference: str,
    *,
    scenarios: Sequence[str] | None = None,
    planners: Sequence[str] | None = None,
    metrics: Sequence[MetricSpec] = DEFAULT_METRICS,
    confidence: float = 0.95,
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[PairwiseRow]:
    """Paired tests of every other planner against ``reference``, per scenario.

    Differences are ``other - reference``. Keys are (scenario, seed, episode, robot); a key
    where either planner's episode ended in an error (outcome ``error``) is not a pair.
    """
    by: dict[tuple[str, str], dict[tuple[int, int, int], dict[str, Any]]] = {}
    for r in rows:
        if r["outcome"] == ERROR_OUTCOME:
            continue
        by.setdefault((r["scenario"], r["planner"]), {})[(r["seed"], r["episode"], r["robot"])] = r
    scen_order = list(scenarios) if scenarios is not None else list(dict.fromkeys(s for s, _ in by))
    plan_order = list(planners) if planners is not None else list(dict.fromkeys(p for _, p in by))
    if reference not in plan_order:
        raise ConfigError(f"reference: {reference!r} is not among the planners {plan_order}")
    out: list[PairwiseRow] = []
    for s in scen_order:
        ref = by.get((s, reference), {})
        for p in plan_order:
            if p == reference or (s, p) not in by:
                continue
            oth = by[(s, p)]
            shared = sorted(set(ref) & set(oth))
            a = [oth[k]["success"] for k in shared]
            b = [ref[k]["success"] for k in shared]
            out.append(PairwiseRow(s, p, reference, SUCC_LABEL, mcnemar_exact(a, b)))
            for m in metrics:
                xs, ys = [], []
                for k in shared:
                    ro, rr = oth[k], ref[k]
                    if m.over == "success" and not (ro["success"] and rr["success"]):
                        continue
                    vo, vr = _metric_value(ro, m.key), _metric_value(rr, m.key)
                    if vo is None or vr is None:
                        continue
                    xs.append(vo)
                    ys.append(vr)
                w = wilcoxon_signed_rank(xs, ys)
                bs = paired_bootstrap(
                    xs,
                    ys,
                    confidence,
                    n_resamples=n_resamples,
                    seed=_cell_seed(seed, s, p, reference, m.label),
                )
                out.append(
                    PairwiseRow(
                        s,
                        p,
                        reference,
                        m.label,
                        PairedTest(
                            "wilcoxon+paired-bootstrap",
                            w.n,
                            w.estimate,
                            w.p_value,
                            bs.low,
                            bs.high,
                            w.statistic,
                        ),
                    )
                )
    return out


# -- formatting -----------------------------------------------------------------------------


def _fmt(x: float, digits: int) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


def format_interval(iv: Interval, digits: int, seeds: int = 1) -> str:
    """``value [low, high]``; over several seeds ``value {low, high}`` (their spread)."""
    if iv.n == 0 or not math.isfinite(iv.estimate):
        return "n/a"
    a, b = ("{", "}") if seeds > 1 else ("[", "]")
    return f"{iv.estimate:.{digits}f} {a}{iv.low:.{digits}f}, {iv.high:.{digits}f}{b}"


def format_n(r: TableRow) -> str:
    """N of a row: robot-episodes, with the seeds a seed-mean row pools."""
    return f"{r.n} ({r.n_seeds} seeds)" if r.n_seeds > 1 else str(r.n)


def _headers(table: ResultsTable) -> list[str]:
    pct = round(table.confidence * 100)
    hs = ["scenario", "planner", "N", f"SUCC [{pct}% CI]"]
    for m in table.metrics:
        hs.append(f"{m.label} ({m.unit})" if m.unit else m.label)
    return [*hs, "lat mean/p95 (ms)", "ERR"]


def _cells(table: ResultsTable, r: TableRow) -> list[str]:
    cells = [r.scenario, r.planner, format_n(r), format_interval(r.succ, 3, r.n_seeds)]
    for m in table.metrics:
        iv = r.metrics[m.label]
        cells.append(
            format_interval(iv, m.digits, r.n_seeds) + (f" n={iv.n}" if m.over == "success" else "")
        )
    cells.append(f"{_fmt(r.latency_mean_ms, 2)} / {_fmt(r.latency_p95_ms, 2)}")
    cells.append(_err_cell(r))
    return cells


def _err_cell(r: TableRow) -> str:
    if r.n_not_counted:
        return f"{r.n_errors} +{r.n_not_counted} not counted"
    return str(r.n_errors)


def format_terminal(table: ResultsTable) -> str:
    """Fixed-width text table (what ``navkit compare`` prints)."""
    hs = _headers(table)
    body = [_cells(table, r) for r in table.rows]
    widths = [max(len(h), *(len(c[i]) for c in body)) if body else len(h) for i, h in enumerate(hs)]
    lines = ["  ".join(h.ljust(w) for h, w in zip(hs, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    prev = None
    for c in body:
        row = list(c)
        if row[0] == prev:
            row[0] = ""
        else:
            prev = row[0]
        lines.append("  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)).rstrip())
    return "\n".join(lines)


def format_markdown(table: ResultsTable) -> str:
    hs = _headers(table)
    lines = ["| " + " | ".join(hs) + " |", "|" + "|".join("---" for _ in hs) + "|"]
    for r in table.rows:
        lines.append("| " + " | ".join(_cells(table, r)) + " |")
    return "\n".join(lines)


def _tex(s: str) -> str:
    for a, b in (
        ("\\", r"\textbackslash{}"),
        ("_", r"\_"),
        ("%", r"\%"),
        ("&", r"\&"),
        ("#", r"\#"),
    ):
        s = s.replace(a, b)
    return s


def _tex_ci(iv: Interval, digits: int, seeds: int = 1) -> str:
    if iv.n == 0 or not math.isfinite(iv.estimate):
        return "--"
    a, b = (r"\{", r"\}") if seeds > 1 else ("[", "]")
    lo, hi = f"{iv.low:.{digits}f}", f"{iv.high:.{digits}f}"
    return f"{iv.estimate:.{digits}f} {{\\scriptsize{a}{lo}, {hi}{b}}}"


def format_latex(table: ResultsTable, caption: str = "Performance of the planners") -> str:
    """A booktabs ``table`` environment; intervals in small print after each value."""
    pct = round(table.confidence * 100)
    cols = ["Scenario", "Method", "N", "SUCC"] + [m.latex or _tex(m.label) for m in table.metrics]
    cols += ["lat. mean/p95 (ms)"]
    lines = [
        r"\begin{table}[htb]",
        r"\centering",
        f"\\caption{{{_tex(caption)} (values with {pct}\\,\\% intervals)}}",
        r"\resizebox{\columnwidth}{!}{",
        r"\begin{tabular}{ll" + "r" * (len(cols) - 2) + "}",
        r"\toprule",
        " & ".join(cols) + r" \\",
        r"\midrule",
    ]
    prev = None
    for r in table.rows:
        if prev is not None and r.scenario != prev:
            lines.append(r"\midrule")
        cells = [
            _tex(r.scenario) if r.scenario != prev else "",
            _tex(r.planner),
            format_n(r),
            _tex_ci(r.succ, 3, r.n_seeds),
        ]
        prev = r.scenario
        cells += [_tex_ci(r.metrics[m.label], m.digits, r.n_seeds) for m in table.metrics]
        cells.append(f"{_fmt(r.latency_mean_ms, 2)} / {_fmt(r.latency_p95_ms, 2)}")
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}}", r"\end{table}"]
    return "\n".join(lines)


def table_records(table: ResultsTable) -> list[dict[str, Any]]:
    """Flat numeric records (one per row) for CSV: value, low, high and n per metric."""
    recs = []
    for r in table.rows:
        d: dict[str, Any] = {
            "scenario": r.scenario,
            "planner": r.planner,
            "follower": r.follower,
            "n": r.n,
            "n_errors": r.n_errors,
            "n_not_counted": r.n_not_counted,
            "n_seeds": r.n_seeds,
            "succ": r.succ.estimate,
            "succ_low": r.succ.low,
            "succ_high": r.succ.high,
        }
        for m in table.metrics:
            iv = r.metrics[m.label]
            k = m.label.lower()
            d.update({k: iv.estimate, f"{k}_low": iv.low, f"{k}_high": iv.high, f"{k}_n": iv.n})
        d.update(
            {
                "latency_mean_ms": r.latency_mean_ms,
                "latency_p95_ms": r.latency_p95_ms,
                "n_plans": r.n_plans,
                "confidence": table.confidence,
            }
        )
        recs.append(d)
    return recs


def format_csv(table: ResultsTable) -> str:
    recs = table_records(table)
    buf = io.StringIO()
    if recs:
        w = csv.DictWriter(buf, fieldnames=list(recs[0]), lineterminator="\n")
        w.writeheader()
        for rec in recs:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in rec.items()})
    return buf.getvalue()


def pairwise_records(rows: Sequence[PairwiseRow]) -> list[dict[str, Any]]:
    return [
        {
            "scenario": r.scenario,
            "planner": r.planner,
            "reference": r.reference,
            "metric": r.metric,
            "test": r.test.test,
            "n_pairs": r.test.n,
            "diff": r.test.estimate,
            "diff_low": r.test.low,
            "diff_high": r.test.high,
            "p_value": r.test.p_value,
        }
        for r in rows
    ]


def format_pairwise(rows: Sequence[PairwiseRow], markdown: bool = False) -> str:
    """Text (or Markdown) table of :func:`pairwise_tests` results."""
    hs = ["scenario", "planner", "vs", "metric", "pairs", "diff (other-ref) [CI]", "p", "test"]
    body = []
    for r in rows:
        t = r.test
        if r.metric == SUCC_LABEL:
            b = int(t.statistic) if math.isfinite(t.statistic) else 0
            diff = _fmt(t.estimate, 3) + f" (b={b})"
        else:
            diff = f"{_fmt(t.estimate, 4)} [{_fmt(t.low, 4)}, {_fmt(t.high, 4)}]"
        p = "n/a" if not math.isfinite(t.p_value) else f"{t.p_value:.3g}"
        body.append(
            [
                r.scenario,
                r.planner,
                r.reference,
                r.metric,
                str(t.n),
                diff,
                p,
                "McNemar exact" if r.metric == SUCC_LABEL else "Wilcoxon; bootstrap CI",
            ]
        )
    if markdown:
        lines = ["| " + " | ".join(hs) + " |", "|" + "|".join("---" for _ in hs) + "|"]
        lines += ["| " + " | ".join(b) + " |" for b in body]
        return "\n".join(lines)
    widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(hs)]
    lines = [
        "  ".join(h.ljust(w) for h, w in zip(hs, widths, strict=True)),
        "  ".join("-" * w for w in widths),
    ]
    lines += ["  ".join(x.ljust(w) for x, w in zip(b, widths, strict=True)).rstrip() for b in body]
    return "\n".join(lines)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_outputs(
    table: ResultsTable,
    pairwise: Sequence[PairwiseRow] | None,
    out_dir: Path,
    stem: str = "table",
    caption: str = "Performance of the planners",
) -> list[Path]:
    """Write ``<stem>.csv``, ``.md``, ``.tex`` (and ``<stem>_pairwise.csv``/``.md``).

    Every file describes this table only: without paired tests (one planner) the
    ``<stem>_pairwise.*`` files of an earlier run are removed, not left beside the new table.
    Each file is written to a temporary name and renamed, so a crash never leaves half a
    table."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    files = [
        (".csv", format_csv(table)),
        (".md", format_markdown(table) + "\n"),
        (".tex", format_latex(table, caption) + "\n"),
    ]
    for suffix, text in files:
        p = out_dir / f"{stem}{suffix}"
        _write_atomic(p, text)
        written.append(p)
    pw_paths = [out_dir / f"{stem}_pairwise.csv", out_dir / f"{stem}_pairwise.md"]
    if pairwise:
        recs = pairwise_records(pairwise)
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(recs[0]), lineterminator="\n")
        w.writeheader()
        for rec in recs:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in rec.items()})
        _write_atomic(pw_paths[0], buf.getvalue())
        _write_atomic(pw_paths[1], format_pairwise(pairwise, markdown=True) + "\n")
        written += pw_paths
    else:
        for p in pw_paths:
            p.unlink(missing_ok=True)
    return written
