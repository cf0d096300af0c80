"""Reading inputs and checking outputs, with one clear error per problem.

Two jobs that every command repeats, kept in one place so that each refusal reads the same:

* :func:`load_yaml` / :func:`parse_yaml`: strict YAML. PyYAML's ``safe_load`` keeps the last of
  two equal keys without a word (``max_speed: 0.2`` then ``max_speed: 0.6`` gives 0.6); the
  loader here refuses duplicate keys, non-text files and files that are not YAML, naming the
  file, the line and the key. PyYAML has no option for this, so a small ``SafeLoader``
  subclass does it.
* :func:`check_output_file` / :func:`check_output_dir`: an output path is checked before any
  work starts (parent folder exists and is writable, the suffix is one the writer knows, the
  path is not a folder), so a long episode or run is never lost to a typo in ``--plot``.
"""

from __future__ import annotations

import ast
import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml

from navkit.config import ConfigError, NavkitError


class InputError(ConfigError):
    """An input file cannot be read as what it should be; the message names the file."""


class OutputPathError(NavkitError):
    """An output path cannot be written; the message names the flag and the path."""


class _StrictLoader(yaml.SafeLoader):
    """``SafeLoader`` that refuses a mapping with the same key twice."""


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode, deep: bool = False) -> Any:
    seen: dict[Any, int] = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, f"unhashable key {key!r}", key_node.start_mark
            ) from None
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None,
                None,
                f"duplicate key {key!r} (first on line {seen[key] + 1})",
                key_node.start_mark,
            )
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


_StrictLoader.add_constructor(
    yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
    _construct_mapping,
)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    return f"{where}{problem}"


def parse_yaml(text: str, source: str) -> Any:
    """Parse YAML ``text`` strictly (duplicate keys refused); ``source`` names it in errors."""
    if "\x00" in text:
        raise InputError(f"{source}: not a text file (it contains NUL bytes)")
    try:
        return yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        raise InputError(f"{source}: not valid YAML ({_yaml_problem(exc)})") from None
    except RecursionError:
        raise InputError(f"{source}: YAML nested too deeply") from None


def read_text(path: str | os.PathLike[str], what: str = "file") -> str:
    """The UTF-8 text of ``path``, or one :class:`InputError` naming the path and the problem."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"{what} {str(p)!r} is a directory, not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{what} {str(p)!r} cannot be read ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{what} {str(p)!r} is not a UTF-8 text file") from None


def load_yaml(path: str | os.PathLike[str], what: str = "YAML file") -> Any:
    """Read and strictly parse the YAML file ``path`` (see :func:`parse_yaml`)."""
    return parse_yaml(read_text(path, what), f"{what} {str(path)!r}")


def load_yaml_mapping(path: str | os.PathLike[str], what: str = "YAML file") -> dict[str, Any]:
    """:func:`load_yaml` for files whose top level must be a mapping (empty file: ``{}``)."""
    data = load_yaml(path, what)
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise InputError(
            f"{what} {str(path)!r}: the top level must be a mapping of keys, "
            f"got {type(data).__name__}"
        )
    return dict(data)


def _check_parent(p: Path, flag: str) -> None:
    parent = p.parent if str(p.parent) else Path(".")
    # the nearest existing ancestor decides: a path under a file can never be created
    anc = parent
    while not anc.exists():
        if anc.parent == anc:
            break
        anc = anc.parent
    if not anc.is_dir():
        raise OutputPathError(f"{flag} {str(p)!r}: {str(anc)!r} is a file, not a directory")
    if anc != parent:
        raise OutputPathError(f"{flag} {str(p)!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputPathError(f"{flag} {str(p)!r}: directory {str(parent)!r} is not writable")


def check_output_file(
    path: str | os.PathLike[str], flag: str, suffixes: Iterable[str] | None = None
) -> Path:
    """Check that ``path`` can be written as a file before the work that produces it runs.

    ``flag`` names the option in the message (``--plot``); ``suffixes`` (lower case, with the
    dot) are the extensions the writer supports. The parent folder must already exist: a
    typo is refused, never silently turned into a new tree of folders.
    """
    p = Path(path)
    if str(path) == "" or p.name in ("", ".", ".."):
        raise OutputPathError(f"{flag} {str(path)!r}: not a file name")
    if p.is_dir():
        raise OutputPathError(f"{flag} {str(p)!r} is a directory; give a file name")
    if suffixes is not None:
        allowed = sorted(suffixes)
        if p.suffix.lower() not in allowed:
            raise OutputPathError(
                f"{flag} {str(p)!r}: unknown file type {p.suffix or '(none)'!r}; "
                f"use one of {', '.join(allowed)}"
            )
    _check_parent(p, flag)
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputPathError(f"{flag} {str(p)!r} exists and is not writable")
    return p


def check_output_dir(path: str | os.PathLike[str], flag: str, create: bool = True) -> Path:
    """Check (and with ``create``, make, parents included) the output folder ``path``.

    Refused with one line: a path that is a file, a path under a file, an ancestor folder that
    is not writable, a folder that is not writable.
    """
    p = Path(path)
    if str(path) == "":
        raise OutputPathError(f"{flag}: empty path")
    if p.exists():
        if not p.is_dir():
            raise OutputPathError(f"{flag} {str(p)!r} is a file, not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise OutputPathError(f"{flag} {str(p)!r}: directory is not writable")
        return p
    anc = p.parent
    while not anc.exists() and anc.parent != anc:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputPathError(f"{flag} {str(p)!r}: {str(anc)!r} is a file, not a directory")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise OutputPathError(f"{flag} {str(p)!r}: directory {str(anc)!r} is not writable")
    if create:
        try:
            p.mkdir(parents=True)
        except OSError as exc:
            raise OutputPathError(
                f"{flag} {str(p)!r}: cannot create ({exc.strerror or exc})"
            ) from None
    return p


__all__ = [
    "InputError",
    "OutputPathError",
    "check_output_dir",
    "check_output_file",
    "load_yaml",
    "load_yaml_mapping",
    "parse_yaml",
    "read_text",
]


def cache_dir(*parts: str) -> Path:
    """navkit's disk cache, ``$NAVKIT_CACHE_DIR`` (default ``$XDG_CACHE_HOME/navkit``, else
    ``~/.cache/navkit``), joined with ``parts`` and created. Only derived files live there
    (compiled solver functions): deleting it costs a rebuild, never a result."""
    root = os.environ.get("NAVKIT_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "navkit")
    p = Path(root, *parts)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputPathError(
            f"cache folder {str(p)!r} cannot be created ({e.strerror}); set NAVKIT_CACHE_DIR "
            "to a writable folder"
        ) from None
    return p


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:] or [ast.Pass()]
    return tree


def tree_digest(tree: ast.AST) -> str:
    """SHA-256 of the syntax tree ``tree`` without its docstrings (removed in place)."""
    return hashlib.sha256(ast.dump(_strip_docstrings(tree)).encode()).hexdigest()


def source_digest(path: str | os.PathLike[str]) -> str:
    """SHA-256 of the syntax tree of the Python file ``path`` without docstrings (comments,
    docstrings, blank lines and formatting do not change it): what a result or a compiled
    artefact depends on in a source file."""
    p = Path(path)
    return tree_digest(ast.parse(p.read_bytes(), filename=str(p)))
