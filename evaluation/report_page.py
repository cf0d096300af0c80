"""The report page: each table in Markdown with the paper's value beside ours, the check of
the paper's headline claims, and the assembly of ``README.md`` from the sections."""

from __future__ import annotations

import math
from typing import Any

from navkit.evaluation.report_experiments import Availability, ReportConfig, TableSpec
from navkit.evaluation.report_paper import PAPER_BY_TABLE, SCEN_LABELS, PaperCells
from navkit.evaluation.stats import Interval
from navkit.evaluation.tables import ResultsTable, TableRow, format_interval, format_n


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
    shown = list(dict.fromkeys(r.scenario for r in table.rows)) if spec.groups else []
    for s in shown or spec.columns_of():
        for label, pspec in spec.methods.items():
            paper = spec.paper.get((s, label), {})
            r = have.get((s, label))
            if r is None:
                if pspec not in av.runs and not paper:
                    continue
                why = av.missing.get(pspec) or av.missing_scenarios.get(s) or "no episodes"
                cells = [_label(spec, s), label, "0"] + ["not available"] * len(spec.columns)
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
            cells = [_label(spec, s), label, format_n(r)]
            cells += [format_interval(_iv(r, c), _digits(c), r.n_seeds) for c in spec.columns]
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
    seeded = sorted({r.n_seeds for r in table.rows if r.n_seeds > 1})
    if seeded:
        lines.append("")
        lines.append(
            "A row with N (k seeds) pools k training seeds of its method: each value is the mean "
            "of the seeds' own values and {low, high} the lowest and the highest seed's value (the "
            "spread between seeds, not a confidence interval); the paper agrees when its value "
            f"lies in that spread. Each seed's own row: `{spec.id}_seeds.md`."
        )
    return "\n".join(lines), verdicts


def _label(spec: TableSpec, scenario: str) -> str:
    return spec.labels.get(scenario) or SCEN_LABELS.get(scenario, scenario)


def _fmt_paper(v: float | None, col: str) -> str:
    if v is None:
        return "-"
    return f"{v:g}" if col == "NCOLL" else f"{v:.{_digits(col)}f}"


def routes_markdown(spec: TableSpec, per_route: ResultsTable, runs: int) -> str:
    """Per-scenario successes (``k/n``) and collision events of every method: the rows the
    pooled columns of ``spec`` are made of."""
    methods = list(dict.fromkeys(r.planner for r in per_route.rows))
    have = {(r.scenario, r.planner): r for r in per_route.rows}
    lines = [
        f"Per route ({runs} runs each; successes / runs, collision events in brackets; all "
        f"intervals in `{spec.id}_routes.md`):",
        "",
        "| route | group | " + " | ".join(methods) + " |",
        "|---|---|" + "|".join("---" for _ in methods) + "|",
    ]
    for s in spec.scenarios:
        cells = []
        for m in methods:
            r = have.get((s, m))
            if r is None:
                cells.append("-")
                continue
            k = round(r.succ.estimate * r.succ.n)
            nc = r.metrics.get("NCOLL")
            coll = "" if nc is None or nc.n == 0 else f" ({round(nc.estimate * nc.n)})"
            cells.append(f"{k}/{r.succ.n}{coll}")
        if any(c != "-" for c in cells):
            lines.append(f"| {s} | {_label(spec, spec.group_of(s))} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The paper's claims the page opens with: (claim, table id, column, reference label, labels
#: it is compared with, "high" or "low" is better). Each is checked per scenario on our point
#: estimates and on the paper's own numbers.
CLAIMS: tuple[tuple[str, str, str, str, tuple[str, ...], str], ...] = (
    (
        "PathRL has the highest success rate of the DRL methods (Table I)",
        "table1",
        "SUCC",
        "PathRL",
        ("PPO", "SAC", "PSD"),
        "high",
    ),
    (
        "PathRL drives the least curved paths of the DRL methods (Table I, CUR)",
        "table1",
        "CUR",
        "PathRL",
        ("PPO", "SAC", "PSD"),
        "low",
    ),
    (
        "PathRL steers the most smoothly of the DRL methods (Table II, delta-theta)",
        "table2",
        "dtheta",
        "PathRL",
        ("PPO", "SAC", "PSD"),
        "low",
    ),
    (
        "PathRL succeeds more often than TEB on long routes (Table III)",
        "table3",
        "SUCC",
        "PathRL",
        ("TEB",),
        "high",
    ),
    (
        "Path-based frames succeed more often than sensor-based frames (Table IV)",
        "table4",
        "SUCC",
        "PathRL, path-based frames",
        ("PathRL, sensor-based frames",),
        "high",
    ),
    (
        "The straightness reward lowers the curvature (Table V)",
        "table5",
        "CUR",
        "PathRL with r_straight",
        ("PathRL without r_straight",),
        "low",
    ),
)


def _pick(vals: dict[str, float], better: str) -> str:
    """The label with the best value (``better``: "high" or "low")."""
    return (max if better == "high" else min)(vals, key=vals.__getitem__)


def _value(row: TableRow, col: str) -> float:
    return _iv(row, col).estimate


def _compare(ref: float, rival: float, better: str, digits: int) -> str:
    """ "yes" if ``ref`` is better than ``rival`` at the shown precision, "tie" if they are
    equal there, else "no"."""
    a, b = round(ref, digits), round(rival, digits)
    if a == b:
        return "tie"
    return "yes" if (a > b) == (better == "high") else "no"


def _verdict(marks: list[str]) -> str:
    if not marks or all(m == "tie" for m in marks):
        return "is undecided (ties)"
    if "no" not in marks:
        return "holds"
    return "does not hold" if "yes" not in marks else "partly holds"


def claims(
    tables: dict[str, ResultsTable], paper: dict[str, PaperCells] | None = None
) -> list[str]:
    """The paper's claims (:data:`CLAIMS`), each checked per scenario on our point estimates
    (at the precision the tables show; equal values are a tie) beside the paper's own numbers:
    one line per claim that could be checked."""
    paper = PAPER_BY_TABLE if paper is None else paper
    out = []
    for claim, tid, col, ref, others, better in CLAIMS:
        t = tables.get(tid)
        if t is None:
            continue
        by_s: dict[str, dict[str, float]] = {}
        for r in t.rows:
            v = _value(r, col)
            if math.isfinite(v):
                by_s.setdefault(r.scenario, {})[r.planner] = v
        cells = paper.get(tid, {})
        d = _digits(col)
        frags: list[str] = []
        ours: list[str] = []
        theirs: list[str] = []
        for s, vals in by_s.items():
            rivals = {k: v for k, v in vals.items() if k in others}
            if ref not in vals or not rivals:
                continue
            best = _pick(rivals, better)
            mark = _compare(vals[ref], vals[best], better, d)
            ours.append(mark)
            pv = {k: cells[(s, k)][col] for k in (ref, *others) if col in cells.get((s, k), {})}
            p_txt = ""
            if ref in pv and len(pv) > 1:
                p_rivals = {k: v for k, v in pv.items() if k != ref}
                p_mark = _compare(pv[ref], pv[_pick(p_rivals, better)], better, d)
                theirs.append(p_mark)
                p_txt = f"; paper {p_mark}"
            frags.append(f"{s} {mark} ({ref} {vals[ref]:.{d}f}, {best} {vals[best]:.{d}f}{p_txt})")
        if ours:
            in_paper = (
                f"the paper's own numbers show it on {theirs.count('yes')} of {len(theirs)}"
                if theirs
                else "the paper reports none of these scenarios"
            )
            ties = ours.count("tie")
            out.append(
                f"**{claim}**: {_verdict(ours)} here, on {ours.count('yes')} of {len(ours)} "
                f"scenarios{f' ({ties} tied)' if ties else ''} ({in_paper}): "
                + "; ".join(frags)
                + "."
            )
    if not out:
        out.append(
            "No headline claim could be checked: PathRL or its comparators are not available."
        )
    return out


def _trajectory_md(made: list[tuple[str, int, str, str]], folder: str = "trajectories") -> str:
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
            cells.append(f"![{m}]({folder}/{f})" if f else "-")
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
        "## Which of the paper's claims hold here",
        "",
        "Each claim checked per scenario on our point estimates (yes/no), beside whether the "
        "paper's own numbers show it; the intervals are in the tables below and the paired "
        "tests on the shared seeds in `table1_pairwise.md` and `table2_pairwise.md`.",
        "",
        *[f"- {c}" for c in claim_lines],
        "",
        "## How these numbers were made",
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
    ]
    return "\n".join(head) + "\n" + "\n\n".join(sections) + "\n"


SECTION_MARK = "<!-- section: {} -->"
"""The first line of a table's section: what :func:`splice_sections` finds it by."""


def table_section(
    spec: TableSpec,
    md: str,
    verdicts: list[str],
    pairwise: bool,
    extra: str = "",
    built: str = "",
) -> str:
    """One table's section: the Markdown table, the agreement list, ``extra`` (per-route
    rows, figures), its files and, for a table rebuilt on its own, ``built`` (how)."""
    sec = [SECTION_MARK.format(spec.id), f"## {spec.title}", ""]
    if built:
        sec += [built, ""]
    sec += [md, ""]
    if verdicts:
        sec += (
            ["Against the paper (paper value inside our 95 % interval = agrees):", ""]
            + [f"- {v}" for v in verdicts]
            + [""]
        )
    if extra:
        sec += [extra, ""]
    sec.append(
        f"Files: `{spec.id}.csv`, `{spec.id}.md`, `{spec.id}.tex`"
        + (f", per route `{spec.id}_routes.md`" if spec.groups else "")
        + (f", paired tests against PathRL `{spec.id}_pairwise.md`" if pairwise else "")
        + "."
    )
    return "\n".join(sec)


def _chunks(page: str) -> list[str]:
    """The page cut before every ``## `` heading (a section mark stays with its heading)."""
    lines = page.split("\n")
    starts = [0]
    for i, line in enumerate(lines):
        if line.startswith("## ") and i > 0:
            starts.append(i - 1 if lines[i - 1].startswith("<!-- section: ") else i)
    starts = sorted(set(starts))
    return ["\n".join(lines[a:b]) for a, b in zip(starts, [*starts[1:], len(lines)], strict=True)]


def _section_of(chunk: str, table_id: str) -> bool:
    """Whether ``chunk`` is table ``table_id``'s section (its mark, or its files line)."""
    return SECTION_MARK.format(table_id) in chunk or (
        "<!-- section: " not in chunk and f"`{table_id}.csv`" in chunk
    )


def splice_sections(
    page: str, sections: dict[str, str], order: list[str], claim_lines: list[str]
) -> str:
    """``page`` with the sections of ``sections`` (table id -> section) replaced, or, when
    the page has none, inserted after the section of the table before it in ``order`` (else
    before *Speed robustness*, else at the end); and each claim of ``claim_lines`` replacing
    the page's line of the same claim. Nothing else of the page changes."""
    chunks = [c.rstrip("\n") for c in _chunks(page)] if page else []
    for tid, sec in sections.items():
        hit = next((i for i, c in enumerate(chunks) if _section_of(c, tid)), None)
        if hit is not None:
            chunks[hit] = sec
            continue
        before = order[: order.index(tid)] if tid in order else []
        at = next(
            (
                i + 1
                for i, c in reversed(list(enumerate(chunks)))
                for b in before[-1:]
                if _section_of(c, b)
            ),
            None,
        )
        if at is None:
            at = next(
                (i for i, c in enumerate(chunks) if c.startswith("## Speed robustness")),
                len(chunks),
            )
        chunks.insert(at, sec)
    out = "\n\n".join(chunks) + "\n"
    for line in claim_lines:
        head = line.split("**:", 1)[0] + "**:"
        new_lines = [f"- {line}" if old.startswith(f"- {head}") else old for old in out.split("\n")]
        out = "\n".join(new_lines)
    return out


def speed_section(speeds: tuple[float, ...], speed_eps: int, missing: list[str]) -> str:
    """The speed-robustness section (the figure and its CSV)."""
    return "\n".join(
        [
            "## Speed robustness",
            "",
            "Models trained at 0.2 m/s, tested with the robot's maximum speed raised "
            f"({', '.join(f'{v:g}' for v in speeds)} m/s) on the same scenes; "
            f"{speed_eps} episodes per point. Each policy's outputs scale to the "
            "tested maximum (planner option `speed_from_robot`: the velocity policies' "
            "speed action and observed speed, PathRL's path speed), as the paper's "
            "test.",
            "",
            "![speed robustness](speed_robustness.png)",
            "",
            ("Not available: " + "; ".join(missing)) if missing else "",
            "Numbers: `speed_robustness.csv`.",
        ]
    )


def trajectory_section(traj_md: str) -> str:
    return "## Trajectories (every method on the same seeds)\n\n" + (
        traj_md or "No figures (no method available)."
    )


def gallery_section(gallery_md: str) -> str:
    return "## Failure gallery\n\n" + (gallery_md or "No failures recorded.")
