"""MkDocs hook: the pages generated from the code and the repository, so they cannot drift.

* ``options.md``: every registered planner's and follower's options, from
  :func:`navkit.registry.config_fields` (what ``navkit list --options`` prints) with each
  option's description taken from the attribute docstring under its field in the option
  dataclass.
* ``models/<algorithm>/<name>.md``: the model card of every shipped model
  (``learned/checkpoints/<algorithm>/<name>/MODEL_CARD.md``, :mod:`navkit.learned.model_store`),
  added to the navigation under *Models*.
* the scenario families table of ``scenarios.md`` (the ``<!-- families ... -->`` marker), from
  :data:`navkit.scenarios.FAMILIES` and ``MAP_FAMILIES``, what ``navkit list`` prints.
* ``cli.md``: ``navkit --help`` and every subcommand's ``--help``, from
  :func:`navkit.cli.build_parser`.
* ``results/``: the generated report ``reports/README.md`` with the figures it shows.

The API reference (mkdocstrings) reads the sources statically, but navkit installs
``planners/``, ``learned/`` and ``evaluation/`` as ``navkit.planners``, ``navkit.learned`` and
``navkit.evaluation`` (a package-dir mapping a static finder cannot follow), so
:func:`on_config` lays out the import tree as symlinks in a temporary folder and points the
handler there.

Nothing here is written into ``docs/``: the files exist only in the built site.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import itertools
import re
import tempfile
import textwrap
from pathlib import Path
from typing import Any

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
CHECKPOINTS = ROOT / "learned" / "checkpoints"
REPORTS = ROOT / "reports"


ALGORITHMS = ("pathrl", "ppo", "sac", "psd")
"""The order of the model pages: PathRL's first, then the velocity baselines."""


def model_cards() -> list[tuple[str, Path]]:
    """(model name ``<algorithm>/<name>``, card file) of every shipped model, PathRL's first
    and each algorithm's ``default`` first."""
    cards = []
    for algo in ALGORITHMS:
        found = sorted(CHECKPOINTS.glob(f"{algo}/*/MODEL_CARD.md"))
        found.sort(key=lambda p: p.parent.name != "default")
        cards += [(f"{algo}/{p.parent.name}", p) for p in found]
    return cards


def _field_docs(cls: type) -> dict[str, str]:
    """Attribute docstrings of a dataclass's fields (the string literal under each field),
    over its bases too."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object:
            continue
        try:
            src = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        body = ast.parse(src).body[0]
        if not isinstance(body, ast.ClassDef):
            continue
        stmts = body.body
        for a, b in itertools.pairwise(stmts):
            if (
                isinstance(a, ast.AnnAssign)
                and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)
            ):
                docs[a.target.id] = " ".join(inspect.cleandoc(b.value.value).split())
    return docs


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _option_table(cls: type) -> list[str]:
    from navkit.registry import config_fields

    fields = config_fields(cls)
    if not fields:
        return ["No options."]
    conf = cls.Config  # type: ignore[attr-defined]
    docs = _field_docs(conf) if dataclasses.is_dataclass(conf) else {}
    lines = ["| option | default | type | meaning |", "|---|---|---|---|"]
    for name, default, tp in fields:
        lines.append(f"| `{name}` | `{default!r}` | `{_cell(tp)}` | {_cell(docs.get(name, ''))} |")
    return lines


def options_page() -> str:
    """The options reference (Markdown)."""
    from navkit.registry import follower_class, follower_entries, planner_class, planner_entries

    out = [
        "# Options reference",
        "",
        "Generated when the site is built, from the option dataclasses of every registered "
        "planner and follower (`navkit.registry.config_fields`, the function behind "
        "`navkit list --options`), so it always matches the installed code. Give options in a "
        "spec: `ID:key=value,key=value`, e.g. `pathrl:shield=true,shield_margin=0.15` or "
        "`pure_pursuit:lookahead_min=0.45,lookahead_max=1.0`. A value is parsed as the "
        "option's type; an unknown key or a bad value is an error that names it.",
        "",
        "## Planners",
        "",
    ]
    for e in planner_entries():
        out += [f"### `{e.id}`", "", e.summary(), ""]
        try:
            out += _option_table(planner_class(e.id))
        except ImportError as exc:
            out.append(f"Not importable on this install: {exc}")
        out.append("")
    out += ["## Followers", ""]
    for e in follower_entries():
        out += [f"### `{e.id}`", "", e.summary(), ""]
        try:
            out += _option_table(follower_class(e.id))
        except ImportError as exc:
            out.append(f"Not importable on this install: {exc}")
        out.append("")
    return "\n".join(out)


#: navkit's subpackages that live outside ``navkit/`` (see pyproject.toml's package-dir).
MAPPED = {"planners": "planners", "learned": "learned", "evaluation": "evaluation"}


def import_tree() -> Path:
    """A temporary folder holding ``navkit/`` as it is imported: every entry of the
    repository's ``navkit/`` plus the mapped subpackages, all as symlinks."""
    top = Path(tempfile.mkdtemp(prefix="navkit_docs_"))
    pkg = top / "navkit"
    pkg.mkdir()
    for entry in (ROOT / "navkit").iterdir():
        if entry.name != "__pycache__":
            (pkg / entry.name).symlink_to(entry)
    for name, folder in MAPPED.items():
        (pkg / name).symlink_to(ROOT / folder)
    return top


@event_priority(100)  # before mkdocstrings reads its handler options
def on_config(config: Any) -> Any:
    """Point the API reference at the import tree, and put every model card under
    *Models* in the navigation."""
    handlers = config["plugins"]["mkdocstrings"].config["handlers"]
    handlers.setdefault("python", {})["paths"] = [str(import_tree())]
    cards = [{name: f"models/{name}.md"} for name, _ in model_cards()]
    for i, item in enumerate(config["nav"] or []):
        if isinstance(item, dict) and "Models" in item:
            overview = item["Models"]
            config["nav"][i] = {"Models": [{"Overview": overview}, *cards]}
    return config


def _help(parser: Any) -> str:
    import os

    os.environ.setdefault("COLUMNS", "100")
    return str(parser.format_help())


def cli_page() -> str:
    """The command-line reference (Markdown): every ``--help`` text as the code prints it."""
    import argparse

    from navkit.cli import build_parser

    parser = build_parser()
    out = [
        "# Command-line reference",
        "",
        "Generated when the site is built from the argument parsers themselves "
        "(`navkit.cli.build_parser`), so it is exactly what `--help` prints.",
        "",
        "## `navkit`",
        "",
        "```text",
        _help(parser).rstrip(),
        "```",
        "",
    ]
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, sub in subs.choices.items():
        out += [f"## `navkit {name}`", "", "```text", _help(sub).rstrip(), "```", ""]
    return "\n".join(out)


FAMILIES_MARKER = re.compile(r"<!-- families:[^>]*-->")


def families_table() -> str:
    """Every scenario family with its description, as ``navkit list`` prints them (the
    generated families, then the shipped building maps' route families)."""
    import navkit.scenarios as scenarios

    fams = {**scenarios.FAMILIES, **getattr(scenarios, "MAP_FAMILIES", {})}
    rows = [f"| `{name}` | {_cell(desc)} |" for name, desc in fams.items()]
    return "\n".join(["| family | scene |", "|---|---|", *rows])


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """Fill the generated tables into hand-written pages."""
    if FAMILIES_MARKER.search(markdown):
        markdown = FAMILIES_MARKER.sub(lambda _: families_table(), markdown)
    return markdown


_IMG = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def on_files(files: Files, config: Any) -> Files:
    files.append(File.generated(config, "options.md", content=options_page()))
    files.append(File.generated(config, "cli.md", content=cli_page()))
    for name, path in model_cards():
        files.append(File.generated(config, f"models/{name}.md", content=path.read_text()))
    report = REPORTS / "README.md"
    text = report.read_text() if report.exists() else "# Results\n\nNo report built yet.\n"
    files.append(File.generated(config, "results/index.md", content=text))
    for rel in dict.fromkeys(_IMG.findall(text)):
        src = REPORTS / rel
        if src.is_file():
            files.append(File.generated(config, f"results/{rel}", abs_src_path=str(src)))
    return files
