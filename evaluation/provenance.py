"""Provenance of an evaluation record: code, dependencies, planner configuration.

Recorded with every episode so a number in a table can be traced to the code and settings
that produced it: navkit version and git commit (with a dirty flag), Python and platform,
versions of the numerical dependencies, the planner's resolved configuration and its hash,
the planner's checkpoint hash where it exposes one, and the *code hash* of the sources that
run the episode (:func:`code_hash`).

Code version: hash of the sources, not a version constant
----------------------------------------------------------
A stored episode is reused only while the code that produced it is unchanged. Two ways to
say "unchanged" were possible: a version constant per planner and for the simulator, bumped
by hand when behaviour changes, or a hash of the source files. A constant that someone forgets
to bump silently reuses results of the old code (the stale-results failure this store exists
to prevent), and nothing can test that it was bumped. A source hash cannot be forgotten; its
cost is a rerun after a change that did not alter any number (a refactor), which is the safe
direction. So the code version is :func:`code_hash`: the SHA-256 of the *syntax trees* of the
navkit modules an episode of the planner and follower can execute, with docstrings removed,
so comments, docstrings and formatting do not count, and of the installed versions of the
numerical dependencies (:data:`TRACKED_DISTRIBUTIONS`). The modules are the static import
closure of the planner's and follower's modules and of the simulator
(:data:`CODE_ROOTS`): every ``import`` statement (function-level ones included) and every
string naming a navkit module (the lazy ``"module:Class"`` tables of agent models) is
followed. Not followed: :data:`CODE_EXCLUDED` (the registry, whose table names every planner:
a new planner must not rerun the others; the command line; the evaluation package).
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import hashlib
import importlib.util
import json
import platform
import re
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from navkit.config import to_mapping
from navkit.io import tree_digest

#: Distributions whose versions can change numerical results.
TRACKED_DISTRIBUTIONS = (
    "navkit",
    "numpy",
    "scipy",
    "casadi",
    "ompl",
    "control",
    "torch",
    "stable-baselines3",
    "gymnasium",
    "pysocialforce",
)


CODE_ROOTS = ("navkit.sim", "navkit.metrics", "navkit.scenarios", "navkit.agents")
"""Modules every episode runs, whatever the planner (the simulator, scenes, metrics)."""

CODE_EXCLUDED = (
    "navkit.registry",
    "navkit.cli",
    "navkit.learned.train_cli",
    "navkit.demo",
    "navkit.check",
    "navkit.render",
    "navkit.evaluation",
)
"""Modules (and packages) not followed by :func:`code_hash`: they do not change an episode's
numbers. The evaluation package runs episodes through the modules above and stores them; the
run options it passes (``stop_on_collision``) are part of the configuration hash instead."""

_MODULE_STRING = re.compile(r"^(navkit(?:\.[A-Za-z_]\w*)+)(?::[A-Za-z_][\w.]*)?$")


def stable_hash(obj: Any) -> str:
    """SHA-256 (first 16 hex digits) of the canonical JSON form of ``obj``."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _excluded(name: str) -> bool:
    return any(name == e or name.startswith(e + ".") for e in CODE_EXCLUDED)


@functools.cache
def _module_path(name: str) -> Path | None:
    """Source file of navkit module ``name`` without importing it (None: not found)."""
    parts = name.split(".")
    if parts[0] != "navkit" or len(parts) < 2:
        return None
    if len(parts) == 2:
        # Direct children may live outside navkit/ (package-dir mapping: navkit.planners is
        # planners/); find_spec imports only the parent package navkit, which is empty.
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            return None
        if spec is None or spec.origin in (None, "built-in", "frozen"):
            return None
        origin = Path(spec.origin)
        return origin if origin.suffix == ".py" else None
    parent = _module_path(".".join(parts[:-1]))
    if parent is None or parent.name != "__init__.py":
        return None
    for cand in (parent.parent / f"{parts[-1]}.py", parent.parent / parts[-1] / "__init__.py"):
        if cand.is_file():
            return cand
    return None


@functools.cache
def _module_digest(name: str) -> tuple[str, tuple[str, ...]]:
    """(hash of the docstring-free syntax tree, navkit modules it refers to) of ``name``."""
    path = _module_path(name)
    if path is None:
        return "<missing>", ()
    tree = ast.parse(path.read_bytes(), filename=str(path))
    digest = tree_digest(tree)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    refs: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            refs.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[: len(base_parts) - (node.level - 1)]
                mod = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            refs.add(mod)
            refs.update(f"{mod}.{a.name}" for a in node.names)  # submodules imported by name
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = _MODULE_STRING.match(node.value)
            if m:
                refs.add(m.group(1))
    return digest, tuple(sorted(r for r in refs if r.startswith("navkit.")))


def code_modules(roots: tuple[str, ...]) -> dict[str, str]:
    """Module -> source digest for the static import closure of ``roots`` (navkit modules
    only, :data:`CODE_EXCLUDED` not followed, names that are not modules dropped)."""
    seen: dict[str, str] = {}
    stack = [r for r in roots if r.startswith("navkit.")]
    while stack:
        name = stack.pop()
        if name in seen or _excluded(name) or _module_path(name) is None:
            continue
        digest, refs = _module_digest(name)
        seen[name] = digest
        # a package's __init__ runs before any of its modules
        parent = name.rpartition(".")[0]
        stack.extend([*refs, parent])
    return dict(sorted(seen.items()))


def code_hash(*objects: Any) -> str:
    """The code version of episodes run with ``objects`` (planner, follower instances): hash
    of :func:`code_modules` of their modules plus :data:`CODE_ROOTS`, and of the tracked
    dependency versions. See the module docstring for why a source hash."""
    roots = tuple(
        dict.fromkeys([*CODE_ROOTS, *(type(o).__module__ for o in objects if o is not None)])
    )
    return stable_hash({"modules": code_modules(roots), "dependencies": dependency_versions()})


def dependency_versions() -> dict[str, str | None]:
    """Installed version of each of :data:`TRACKED_DISTRIBUTIONS` (None if absent)."""
    out: dict[str, str | None] = {}
    for name in TRACKED_DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


GENERATED_OUTPUTS = ("reports",)
"""Folders of the checkout written by navkit's own commands (``make reports``), not code."""


def git_state(path: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout containing ``path`` (default: this package);
    ``(None, None)`` outside a checkout or without git. Dirty: a tracked file differs from
    the commit, other than under the checkout's ``reports/`` (:data:`GENERATED_OUTPUTS`):
    a report build rewrites those files itself, so they must not mark its own later
    episodes as made by uncommitted code."""
    where = path or Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ":/",
                *(f":(top,exclude){d}" for d in GENERATED_OUTPUTS),
            ],
            cwd=where,
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit or None, bool(status.strip())


def config_mapping(obj: Any) -> Any:
    """Plain-data form of a planner/follower config (dataclass or None)."""
    cfg = getattr(obj, "config", None)
    if cfg is None:
        return None
    if dataclasses.is_dataclass(cfg):
        return to_mapping(cfg)
    return repr(cfg)


def checkpoint_hash(planner: Any) -> str | None:
    """The planner's ``checkpoint_hash`` (attribute, property or zero-argument method), if
    it exposes one; learned planners should return a hash of their weights file."""
    h = getattr(planner, "checkpoint_hash", None)
    if callable(h):
        h = h()
    return None if h is None else str(h)


@dataclasses.dataclass(frozen=True)
class Provenance:
    """Everything about how records of one planner were produced (JSON-able)."""

    navkit_version: str | None
    git_commit: str | None
    git_dirty: bool | None
    python: str
    platform: str
    dependencies: dict[str, str | None]
    planner_config: Any
    follower_config: Any
    config_hash: str
    checkpoint_hash: str | None
    code_hash: str = ""
    """:func:`code_hash` of the planner and follower (the code version of the records)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @property
    def hash(self) -> str:
        return stable_hash(self.to_dict())


def collect_provenance(planner: Any, follower: Any, extra_config: Any = None) -> Provenance:
    """Provenance for records of ``planner`` driven with ``follower``.

    ``config_hash`` covers the planner's and follower's resolved configs (defaults included,
    so a changed default changes it), ``extra_config`` (e.g. the robot config) and, for
    planners that load weights, the checkpoint hash: a retrained model at the same path is
    another configuration, so stored episodes of the old one are never taken for its own.
    """
    deps = dependency_versions()
    commit, dirty = git_state()
    pc, fc = config_mapping(planner), config_mapping(follower)
    ck = checkpoint_hash(planner)
    identity: dict[str, Any] = {
        "planner": type(planner).__qualname__,
        "planner_config": pc,
        "follower": type(follower).__qualname__,
        "follower_config": fc,
        "extra": extra_config,
    }
    if ck is not None:  # planners without weights keep the hashes they always had
        identity["checkpoint"] = ck
    return Provenance(
        navkit_version=deps.get("navkit"),
        git_commit=commit,
        git_dirty=dirty,
        python=sys.version.split()[0],
        platform=platform.platform(),
        dependencies=deps,
        planner_config=pc,
        follower_config=fc,
        config_hash=stable_hash(identity),
        checkpoint_hash=ck,
        code_hash=code_hash(planner, follower),
    )
