"""Provenance of an evaluation record: code, dependencies, planner configuration.

Recorded with every episode so a number in a table can be traced to the code and settings
that produced it: navkit version and git commit (with a dirty flag), Python and platform,
versions of the numerical dependencies, the planner's resolved configuration and its hash,
and the planner's checkpoint hash where it exposes one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

from navkit.config import to_mapping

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


def stable_hash(obj: Any) -> str:
    """SHA-256 (first 16 hex digits) of the canonical JSON form of ``obj``."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def dependency_versions() -> dict[str, str | None]:
    """Installed version of each of :data:`TRACKED_DISTRIBUTIONS` (None if absent)."""
    out: dict[str, str | None] = {}
    for name in TRACKED_DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_state(path: Path | None = None) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the git checkout containing ``path`` (default: this package);
    ``(None, None)`` outside a checkout or without git."""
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
            ["git", "status", "--porcelain", "--untracked-files=no"],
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
    )
