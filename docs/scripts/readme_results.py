"""The README's headline results table, from the generated report's CSVs.

::

    python docs/scripts/readme_results.py            # print the table
    python docs/scripts/readme_results.py --write    # replace it in README.md

Reads ``reports/table1.csv`` (SUCC and CUR per scenario and method) and
``reports/table2.csv`` (delta-theta), both written by ``make reports``, and writes the rows
between the ``<!-- results:start -->`` and ``<!-- results:end -->`` markers of README.md, so
the front page shows exactly the report's numbers.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("static16", "static24", "dyn4x4", "ped6", "agents8")
METHODS = {
    "PathRL": "PathRL (path output)",
    "SAC": "SAC (velocity output)",
    "PPO": "PPO (velocity output)",
    "PSD": "PSD (velocity output)",
    "TEB": "TEB (trajectory optimiser)",
    "OMPL": "OMPL (sampling planner + pure pursuit)",
}
START, END = "<!-- results:start -->", "<!-- results:end -->"


def _rows(path: Path) -> dict[tuple[str, str], dict[str, str]]:
    with path.open() as fh:
        return {(r["scenario"], r["planner"]): r for r in csv.DictReader(fh)}


def _cell(row: dict[str, str] | None, key: str, digits: int) -> str:
    if row is None or row.get(key) in (None, "", "nan"):
        return "n/a"
    return f"{float(row[key]):.{digits}f}"


def table(reports: Path) -> str:
    t1, t2 = _rows(reports / "table1.csv"), _rows(reports / "table2.csv")
    lines = [
        "| method | " + " | ".join(SCENARIOS) + " | CUR static24 | delta-theta static24 |",
        "|---|" + "---|" * (len(SCENARIOS) + 2),
    ]
    for m, label in METHODS.items():
        cells = [_cell(t1.get((s, m)), "succ", 2) for s in SCENARIOS]
        cells.append(_cell(t1.get(("static24", m)), "cur", 2))
        cells.append(_cell(t2.get(("static24", m)), "dtheta", 3))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--reports", type=Path, default=ROOT / "reports")
    ap.add_argument("--write", action="store_true", help="replace the table in README.md")
    a = ap.parse_args(argv)
    for name in ("table1.csv", "table2.csv"):
        if not (a.reports / name).is_file():
            print(f"readme_results: --reports: no {a.reports / name}", file=sys.stderr)
            return 2
    text = table(a.reports)
    if not a.write:
        print(text)
        return 0
    readme = ROOT / "README.md"
    page = readme.read_text()
    if START not in page or END not in page:
        print(f"readme_results: {readme} has no {START} ... {END} markers", file=sys.stderr)
        return 2
    head, rest = page.split(START, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{START}\n{text}\n{END}{tail}")
    print(f"wrote the results table into {readme}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
