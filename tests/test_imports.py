"""Import direction between navkit's packages, read from the source with ``ast``.

Packages (one distribution; ``planners/``, ``learned/`` and ``evaluation/`` install as
``navkit.planners``, ``navkit.learned`` and ``navkit.evaluation``): the **core** is every
module under ``navkit/``. Its command-line entry point :mod:`navkit.cli` is the one core
module whose imports are exempt: it dispatches to the sub-commands that other packages
define (:data:`navkit.cli.SUBCOMMANDS`, each imported only when it runs); those sub-command
modules may use its helpers (the error boundary ``guarded``, the argparse types).

What counts as an import of a module:

* every ``import`` and ``from ... import`` statement at any depth: at module level, inside a
  function (a lazy import is an import all the same) or under ``if TYPE_CHECKING``; relative
  imports are resolved, and ``from package import name`` imports ``package.name`` when that
  is a module;
* ``importlib.import_module(...)``, ``__import__(...)`` and ``importlib.util.find_spec(...)``
  with a literal module name;
* a ``"module:Class"`` string in the core that names a module of another package: an import
  in disguise. One exception, the registry's built-in table (``register_planner(id,
  "module:Class", ...)`` in ``navkit/registry.py``): it is a plug-in table as gymnasium's
  ``register(id, entry_point="module:Class")``, the same path by which another installed
  package's entry point adds a planner. The core never imports such a module to import or
  run itself; the module is imported only when a user asks for that id, and one that cannot
  be imported stays listed with its import error. Every entry must name a module that exists
  (tested below).

Rules:

1. the core imports nothing from ``navkit.learned``, ``navkit.planners`` or
   ``navkit.evaluation``;
2. ``navkit.learned`` uses only the public API of ``navkit.evaluation``: the names in the
   ``__all__`` of ``evaluation/__init__.py``, imported from ``navkit.evaluation`` itself;
3. no package outside the core imports a private core module (``navkit._kernels``); the
   core gives what others need a public home;
4. no import cycle between the packages (the entry point's dispatch left out);
5. no core module serves only ``navkit.learned`` (imported by it and by no other package or
   core module): such a module belongs to ``navkit.learned``.

:data:`KNOWN_VIOLATIONS` names each violation that is on the way out, with its issue: the test
fails on any other violation, and on an entry of the list that no longer occurs (so the list
only shrinks).

Why not import-linter: its contracts cannot express rule 2 (names re-exported by a package's
``__init__``) or the string imports, and the parse is thirty lines of ``ast``.
"""

from __future__ import annotations

import ast
import graphlib
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PACKAGES: dict[str, str] = {
    "navkit": "navkit",
    "planners": "navkit.planners",
    "learned": "navkit.learned",
    "evaluation": "navkit.evaluation",
}
"""Source folder -> the package it installs as."""

CORE = "navkit"
OTHERS = ("navkit.planners", "navkit.learned", "navkit.evaluation")
ENTRY_POINTS = frozenset({"navkit.cli"})
"""Core modules whose imports are exempt: they dispatch to every package's sub-commands."""

REGISTRY_CALLS = frozenset({"register_planner", "register_follower"})
"""Calls in navkit/registry.py whose "module:Class" argument is a plug-in entry, not an import."""

IMPORT_CALLS = frozenset({"import_module", "__import__", "find_spec"})

KNOWN_VIOLATIONS: dict[tuple[str, str], str] = {}
"""(importer, imported module) -> the issue that removes it."""


@dataclass(frozen=True)
class Import:
    importer: str
    module: str
    """The imported module (``package.name`` for ``from package import name`` when that is
    a module)."""
    names: tuple[str, ...]
    """For ``from module import a, b``: the names; else empty."""
    line: int
    how: str
    """``statement``, ``call`` (import_module and friends) or ``string`` ("module:Class")."""


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT)
    parts = [PACKAGES[rel.parts[0]], *rel.with_suffix("").parts[1:]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def source_modules() -> dict[str, Path]:
    out = {}
    for folder in PACKAGES:
        for p in sorted((ROOT / folder).rglob("*.py")):
            if "__pycache__" not in p.parts:
                out[module_name(p)] = p
    return out


MODULES = source_modules()


def package_of(module: str) -> str | None:
    """The package a module belongs to (None: not navkit's)."""
    for pkg in OTHERS:
        if module == pkg or module.startswith(pkg + "."):
            return pkg
    return CORE if module == CORE or module.startswith(CORE + ".") else None


def _call_name(node: ast.Call) -> str | None:
    f = node.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else None


def imports_of(module: str, source: str, is_package: bool = False) -> list[Import]:
    """Every import of ``module`` (its ``source``), as the module docstring defines them."""
    tree = ast.parse(source)
    out: list[Import] = []
    registry_args: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and _call_name(node) in REGISTRY_CALLS:
            if module == "navkit.registry":
                registry_args.update(id(a) for a in node.args)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(module, a.name, (), node.lineno, "statement") for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_package else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            plain = tuple(a.name for a in node.names if f"{target}.{a.name}" not in MODULES)
            out += [
                Import(module, f"{target}.{a.name}", (), node.lineno, "statement")
                for a in node.names
                if f"{target}.{a.name}" in MODULES
            ]
            if plain:
                out.append(Import(module, target, plain, node.lineno, "statement"))
        elif isinstance(node, ast.Call) and _call_name(node) in IMPORT_CALLS:
            arg = node.args[0] if node.args else None
            if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
                out.append(Import(module, arg.value, (), node.lineno, "call"))
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and id(node) not in registry_args
        ):
            mod, sep, attr = node.value.partition(":")
            if sep and attr.isidentifier() and package_of(mod) in OTHERS:
                out.append(Import(module, mod, (attr,), node.lineno, "string"))
    return out


def all_imports() -> list[Import]:
    out = []
    for mod, path in MODULES.items():
        out += imports_of(mod, path.read_text(), path.name == "__init__.py")
    return out


IMPORTS = all_imports()


def public_api() -> frozenset[str]:
    """The names in ``__all__`` of evaluation/__init__.py (read from its source)."""
    tree = ast.parse((ROOT / "evaluation" / "__init__.py").read_text())
    for node in tree.body:
        value: ast.expr | None
        if isinstance(node, ast.Assign):
            targets, value = node.targets, node.value
        elif isinstance(node, ast.AnnAssign):
            targets, value = [node.target], node.value
        else:
            continue
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            assert isinstance(value, ast.List | ast.Tuple), "__all__ must be a literal list"
            return frozenset(ast.literal_eval(value))
    return frozenset()


def _is_private(module: str) -> bool:
    return any(p.startswith("_") and not p.startswith("__") for p in module.split("."))


def violations() -> dict[tuple[str, str], str]:
    """(importer, imported) -> the rule it breaks, over the whole source."""
    api = public_api()
    out: dict[tuple[str, str], str] = {}
    for imp in IMPORTS:
        if imp.importer in ENTRY_POINTS:
            continue
        src, dst = package_of(imp.importer), package_of(imp.module)
        where = f"{imp.importer}:{imp.line} ({imp.how})"
        if src == CORE and dst in OTHERS:
            out[(imp.importer, imp.module)] = f"rule 1: {where} imports {imp.module}"
        elif src == "navkit.learned" and dst == "navkit.evaluation":
            public = imp.module == "navkit.evaluation" and set(imp.names) <= api
            if not public:
                what = f"{imp.module} {list(imp.names) or ''}".strip()
                out[(imp.importer, imp.module)] = f"rule 2: {where} imports {what}"
        elif src in OTHERS and dst == CORE and _is_private(imp.module):
            out[(imp.importer, imp.module)] = f"rule 3: {where} imports {imp.module}"
    users: dict[str, set[str]] = {}
    for imp in IMPORTS:
        if package_of(imp.module) == CORE and imp.importer != imp.module:
            users.setdefault(imp.module, set()).add(imp.importer)
    for mod, who in users.items():
        if mod in MODULES and all(package_of(u) == "navkit.learned" for u in who):
            out[(mod, "navkit.learned")] = (
                f"rule 5: {mod} is a core module that only navkit.learned imports ({sorted(who)})"
            )
    return out


# -- the rules over navkit's source --------------------------------------------------------


def test_no_new_import_violation() -> None:
    found = violations()
    new = {k: v for k, v in found.items() if k not in KNOWN_VIOLATIONS}
    assert not new, "import direction:\n" + "\n".join(sorted(new.values()))


def test_known_violations_still_occur() -> None:
    # an entry that no longer occurs is removed from the list, so the list only shrinks
    gone = sorted(set(KNOWN_VIOLATIONS) - set(violations()))
    assert not gone, f"fixed, remove from KNOWN_VIOLATIONS: {gone}"


def test_no_cycle_between_packages() -> None:
    graph: dict[str, set[str]] = {p: set() for p in (CORE, *OTHERS)}
    for imp in IMPORTS:
        src, dst = package_of(imp.importer), package_of(imp.module)
        known = (imp.importer, imp.module) in KNOWN_VIOLATIONS  # reported by the rules
        if imp.importer in ENTRY_POINTS or known or src is None or dst is None or src == dst:
            continue
        graph[src].add(dst)
    try:
        order = list(graphlib.TopologicalSorter(graph).static_order())
    except graphlib.CycleError as e:
        pytest.fail(f"import cycle between packages: {' -> '.join(e.args[1])}")
    assert order[0] == CORE  # everything rests on the core, and it rests on nothing


def test_registry_entries_name_existing_modules() -> None:
    tree = ast.parse((ROOT / "navkit" / "registry.py").read_text())
    entries = [
        node.args[1].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and _call_name(node) in REGISTRY_CALLS
        and len(node.args) > 1
        and isinstance(node.args[1], ast.Constant)
        and isinstance(node.args[1].value, str)
    ]
    assert len(entries) >= 8
    for entry in entries:
        assert isinstance(entry, str)
        mod, _, cls = entry.partition(":")
        assert mod in MODULES, f"registry entry {entry!r}: no module {mod}"
        defined = {
            n.name for n in ast.parse(MODULES[mod].read_text()).body if isinstance(n, ast.ClassDef)
        }
        assert cls in defined, f"registry entry {entry!r}: {mod} defines no class {cls}"


def test_every_source_file_is_seen() -> None:
    assert {"navkit.sim", "navkit.cli", "navkit.planners.teb", "navkit.evaluation.harness"} <= set(
        MODULES
    )
    assert any(m.startswith("navkit.learned.") for m in MODULES)
    assert any(i.importer == "navkit.cli" and i.how == "statement" for i in IMPORTS)


# -- the parser on known sources (what it must catch) --------------------------------------


def _parse(module: str, src: str, is_package: bool = False) -> list[tuple[str, tuple, str]]:
    return [
        (i.module, i.names, i.how) for i in imports_of(module, textwrap.dedent(src), is_package)
    ]


def test_parser_sees_lazy_relative_and_disguised_imports() -> None:
    src = """
        import numpy as np
        from . import sim
        from .geometry import wrap_angle
        from .. import planners
        import importlib

        def later():
            from navkit.learned.sac import SharedEncoderSAC
            importlib.import_module("navkit.evaluation.harness")
            return "navkit.planners.teb:TebPlanner", "navkit.planners"
    """
    got = _parse("navkit.x", src)
    assert ("numpy", (), "statement") in got
    assert ("navkit.sim", (), "statement") in got  # ``from . import sim``: the module
    assert ("navkit.geometry", ("wrap_angle",), "statement") in got
    assert ("navkit.learned.sac", ("SharedEncoderSAC",), "statement") in got  # lazy
    assert ("navkit.evaluation.harness", (), "call") in got
    assert ("navkit.planners.teb", ("TebPlanner",), "string") in got
    # a plain dotted string (an entry-point group's name) is not an import
    assert not any(m == "navkit.planners" and how == "string" for m, _, how in got)
    # the package's own __init__ resolves ``from . import`` against itself
    assert ("navkit.evaluation.harness", (), "statement") in _parse(
        "navkit.evaluation", "from . import harness", is_package=True
    )


def test_rules_flag_what_they_forbid(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = [
        *imports_of("navkit.sim", "def f():\n    from navkit.planners.teb import TebPlanner\n"),
        *imports_of("navkit.learned.card", "from navkit.evaluation.harness import run_harness\n"),
        *imports_of("navkit.learned.card2", "from navkit.evaluation import no_such_name\n"),
        *imports_of("navkit.learned.card3", "from navkit._kernels import laser_scan\n"),
        *imports_of("navkit.cli", "from navkit.learned.train_cli import add_train_parser\n"),
        *imports_of("navkit.world", "from navkit import _kernels\n"),  # _kernels: core too
        *imports_of("navkit.learned.card4", "from navkit.metrics import summarise\n"),
    ]
    monkeypatch.setattr(sys.modules[__name__], "IMPORTS", fake)
    found = violations()
    assert sorted(v.split(":")[0] for v in found.values()) == [
        "rule 1",
        "rule 2",
        "rule 2",
        "rule 3",
        "rule 5",
    ]
    assert ("navkit.metrics", "navkit.learned") in found
    assert ("navkit.cli", "navkit.learned.train_cli") not in found  # the entry point
