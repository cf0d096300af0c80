"""Reading checkpoint files, with one clear error per problem.

Every learned planner reads a stable-baselines3 ``.zip`` and a JSON metadata file beside it.
What can be wrong with those files is the same for all of them (missing, a folder, empty,
truncated, not a zip, a metadata file that is not a JSON object, a checkpoint of another
planner), so the checks live here once and every refusal is one line naming the file.

SB3's own loader reports these cases as ``ValueError("... wasn't a zip-file")``,
``IsADirectoryError`` or a ``KeyError`` deep in ``zipfile``; the checks below run before it.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

from navkit.config import ConfigError


class CheckpointError(ConfigError):
    """A checkpoint that cannot be read: missing, a folder, empty, truncated, broken metadata."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint that reads but does not fit the planner (another algorithm, another
    observation or action layout)."""


PATHRL_MARKER = "pathrl"
VELOCITY_MARKER = "velocity"


def checkpoint_kind(path: Path) -> str | None:
    """What a checkpoint path looks like: ``"pathrl"`` (``X.zip`` with ``X.json`` beside it
    holding ``env`` and ``layout``), ``"velocity"`` (a folder, or a ``model.zip`` in a folder,
    with ``env_config.json`` naming its ``algo``), or ``None``. Used to tell a user which
    planner a wrongly given checkpoint belongs to; never raises."""
    try:
        folder = path if path.is_dir() else path.parent
        if (folder / "env_config.json").is_file():
            return VELOCITY_MARKER
        side = path.with_suffix(".json")
        if path.is_file() and side.is_file():
            meta = json.loads(side.read_text())
            if isinstance(meta, dict) and "env" in meta and "layout" in meta:
                return PATHRL_MARKER
    except (OSError, ValueError):
        return None
    return None


def check_sb3_zip(path: Path, who: str) -> Path:
    """Refuse, with one line, a weights file that SB3 could not load (see module docstring)."""
    if not path.exists():
        raise CheckpointError(f"{who}: checkpoint {str(path)!r} does not exist")
    if path.is_dir():
        raise CheckpointError(f"{who}: checkpoint {str(path)!r} is a directory, not a .zip file")
    size = path.stat().st_size
    if size == 0:
        raise CheckpointError(f"{who}: checkpoint {str(path)!r} is empty (0 bytes)")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError):
        raise CheckpointError(
            f"{who}: checkpoint {str(path)!r} is not a readable zip file "
            f"({size} bytes: truncated or not a checkpoint)"
        ) from None
    if bad is not None:
        raise CheckpointError(f"{who}: checkpoint {str(path)!r} is corrupt (member {bad!r})")
    if "data" not in names or "policy.pth" not in names:
        raise CheckpointError(
            f"{who}: {str(path)!r} is a zip file but not a stable-baselines3 checkpoint "
            "(no 'data' and 'policy.pth' inside)"
        )
    return path


def read_json_object(path: Path, who: str, what: str = "metadata file") -> dict[str, Any]:
    """The JSON object in ``path``, or one :class:`CheckpointError` naming the file."""
    if not path.is_file():
        state = "is a directory" if path.is_dir() else "does not exist"
        raise CheckpointError(f"{who}: {what} {str(path)!r} {state}")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{who}: {what} {str(path)!r} is not valid JSON ({exc})") from None
    if not isinstance(data, dict):
        raise CheckpointError(
            f"{who}: {what} {str(path)!r} must hold a JSON object, got {type(data).__name__}"
        )
    return data


def load_sb3_data(path: Path, who: str) -> dict[str, Any]:
    """SB3's ``data`` dict of a checked zip (spaces, policy kwargs), one line on failure."""
    from stable_baselines3.common.save_util import load_from_zip_file

    check_sb3_zip(path, who)
    try:
        data, _, _ = load_from_zip_file(path, device="cpu", load_data=True)
    except Exception as exc:  # SB3 raises ValueError/KeyError/RuntimeError for broken content
        raise CheckpointError(
            f"{who}: checkpoint {str(path)!r} cannot be read ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(data, dict) or "observation_space" not in data:
        raise CheckpointError(f"{who}: {str(path)!r} is not a stable-baselines3 checkpoint")
    return data
