"""The one checkpoint layout of every learned planner: a folder per model.

::

    learned/checkpoints/<algorithm>/<name>/     e.g. learned/checkpoints/pathrl/default/
        model.zip       the weights (a stable-baselines3 zip)
        metadata.json   ModelMetadata: algorithm, model class, the environment config and
                        observation/action layout the policy needs, the exact training
                        command, config hash, seed, env steps, wall time, git commit
        card.json       the model card's record (evaluation, prose; navkit.learned.model_card)
        MODEL_CARD.md   the card, rendered from card.json and metadata.json

A training run's output folder has the same layout (``model.zip`` and ``metadata.json``,
written by :func:`save_model`); the card files are added when a model ships.

Every learned planner finds its weights through :func:`resolve_checkpoint` (the planner
option ``checkpoint=``: empty for ``<algorithm>/default``, a shipped name such as
``pathrl/sensor-frames`` or, for the planner's own algorithm, ``sensor-frames``, or a path
to a model folder or to a ``.zip`` in one) and reads them through :func:`load_checkpoint`,
which refuses, with one line naming the file, everything that can be wrong with the files:
missing, a folder without weights, empty, truncated, not a zip, not an SB3 checkpoint, no or
broken metadata, a checkpoint of another algorithm (:class:`CheckpointMismatchError`), an
observation or action layout other than the metadata's. SB3's own loader reports these as
``ValueError("... wasn't a zip-file")``, ``IsADirectoryError`` or a ``KeyError`` deep in
``zipfile``; the checks run before it.

One hash: :func:`checkpoint_hash` of a model (its weights and metadata; it keys every stored
evaluation episode, so a retrained model at the same path is another configuration), built
on :func:`files_hash`, and :func:`content_hash` of JSON data (the training config's
``config_hash``) are the same digest: SHA-256, its first 16 hex digits.
"""

from __future__ import annotations

import hashlib
import json
import re
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from navkit.config import ConfigError, from_mapping, to_mapping

STORE_ROOT = Path(__file__).resolve().parent / "checkpoints"
"""Where the shipped models live (package data)."""
WEIGHTS_FILE = "model.zip"
METADATA_FILE = "metadata.json"
CARD_RECORD_FILE = "card.json"
CARD_FILE = "MODEL_CARD.md"
DEFAULT_NAME = "default"
ALGORITHMS = ("pathrl", "sac", "ppo", "psd")
"""The planner ids of the learned planners: a model's ``algorithm`` is the planner that
loads it."""

_NAME_RE = re.compile(r"^[a-z][a-z0-9]*(?:[-.][a-z0-9]+)*$")
"""A model name: lower-case words joined by ``-`` or ``.`` (``max-speed-0.2``)."""

ALIASES: dict[tuple[str, str], str] = {
    ("pathrl", "sd74k"): "second-difference",
    ("pathrl", "sd_final"): "second-difference-final",
    ("pathrl", "box"): "box-map",
    ("pathrl", "relative110k"): "steering-relative",
    ("pathrl", "la45_ft"): "steering-relative-tuned",
    ("pathrl", "sensor_frames"): "sensor-frames",
    ("pathrl", "no_straight"): "no-straight-reward",
    ("pathrl", "speed02"): "max-speed-0.2",
    ("ppo", "speed02"): "max-speed-0.2",
    ("sac", "speed02"): "max-speed-0.2",
    ("psd", "speed02"): "max-speed-0.2",
}
"""``(planner id, checkpoint option)`` -> model name, for the option values that the report's
experiments and the README give (``pathrl:checkpoint=sd74k`` is ``pathrl/second-difference``)."""

HASH_DIGITS = 16


class CheckpointError(ConfigError):
    """A checkpoint that cannot be read: missing, a folder without weights, empty, truncated,
    no or broken metadata."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint that reads but does not fit the planner (another algorithm, another
    observation or action layout)."""


# -- metadata ------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModelMetadata:
    """``metadata.json``: what a planner needs to rebuild the policy's inputs, and how the
    weights were made. Unknown keys are refused (:meth:`from_mapping`)."""

    algorithm: str
    """The planner id that loads these weights: ``pathrl``, ``sac``, ``ppo`` or ``psd``."""
    model_class: str
    """The stable-baselines3 class of the weights: ``SAC``, ``SharedEncoderSAC`` or ``PPO``."""
    env: dict[str, Any]
    """The environment config the policy was trained with (the planner rebuilds its
    observation and action mapping from it)."""
    layout: dict[str, Any]
    """``{"observation": {key: shape}, "action": shape}`` of the policy."""
    command: str
    """The exact command that made these weights ('' when not recorded)."""
    config_hash: str | None = None
    """:func:`content_hash` of the resolved training config."""
    seed: int | None = None
    env_steps: int | None = None
    """Environment steps of training from scratch (PathRL: options, i.e. paths); a chain of
    runs (``training["chain"]``) counted whole."""
    wall_time_s: float | None = None
    """Wall time of training from scratch [s], a chain of runs counted whole."""
    git_commit: str | None = None
    """The checkout's commit when the weights were written."""
    follower: str = ""
    """PathRL: the follower spec that drives the policy's paths if not the training one
    (``env.follower``); chosen after training, with the reason in ``follower_note``."""
    follower_note: str = ""
    training: dict[str, Any] = field(default_factory=dict)
    """Whatever else the run recorded (gradient steps, curriculum state, the source of a
    fine-tune, the commands of a chain of runs)."""

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ConfigError(f"algorithm: {self.algorithm!r} is not one of {list(ALGORITHMS)}")
        if set(self.layout) != {"observation", "action"}:
            raise ConfigError(
                f"layout: expected the keys ['action', 'observation'], got {sorted(self.layout)}"
            )

    @classmethod
    def from_mapping(cls, data: Any, where: str = "metadata") -> ModelMetadata:
        """Build from JSON data; an unknown or missing key raises :class:`ConfigError`."""
        return from_mapping(cls, data, where)

    def to_mapping(self) -> dict[str, Any]:
        out: dict[str, Any] = to_mapping(self)
        return out

    @property
    def observation_shapes(self) -> dict[str, list[int]]:
        return {k: list(v) for k, v in self.layout["observation"].items()}

    @property
    def action_shape(self) -> list[int]:
        return list(self.layout["action"])


def space_layout(observation_space: Any, action_space: Any) -> dict[str, Any]:
    """The ``layout`` of a policy with these gymnasium spaces (Dict observation)."""
    spaces = getattr(observation_space, "spaces", None)
    obs = (
        {k: list(s.shape or ()) for k, s in spaces.items()}
        if spaces is not None
        else {"obs": list(observation_space.shape or ())}
    )
    return {"observation": obs, "action": list(action_space.shape or ())}


def content_hash(data: Any) -> str:
    """SHA-256 (first 16 hex digits) of JSON data in canonical form (sorted keys)."""
    blob = json.dumps(to_mapping(data), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:HASH_DIGITS]


def files_hash(paths: Iterable[str | Path]) -> str:
    """SHA-256 (first 16 hex digits) over the bytes of ``paths`` in the given order, each
    prefixed by its file name; a missing file hashes as ``<missing>``."""
    h = hashlib.sha256()
    for p in map(Path, paths):
        h.update(p.name.encode() + b"\0")
        if p.is_file():
            with p.open("rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
        else:
            h.update(b"<missing>")
    return h.hexdigest()[:HASH_DIGITS]


def checkpoint_hash(weights: Path) -> str:
    """The hash of a model: its weights and the ``metadata.json`` of their folder (not the
    card, so re-rendering a card leaves stored evaluations valid)."""
    return files_hash([weights, weights.parent / METADATA_FILE])


def _git_commit() -> str | None:
    import subprocess

    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def write_metadata(folder: str | Path, meta: ModelMetadata) -> Path:
    """Write ``folder/metadata.json``."""
    p = Path(folder) / METADATA_FILE
    p.write_text(json.dumps(meta.to_mapping(), indent=1) + "\n")
    return p


def save_model(
    folder: str | Path,
    model: Any,
    *,
    algorithm: str,
    env: Mapping[str, Any],
    command: str,
    config: Mapping[str, Any] | None,
    seed: int | None,
    env_steps: int | None,
    wall_time_s: float | None,
    follower: str = "",
    training: Mapping[str, Any] | None = None,
    git_commit: str | None = None,
) -> Path:
    """Write a model folder: ``model.zip`` (``model.save``) and ``metadata.json`` (layout and
    model class from ``model``; ``config_hash`` from ``config``; ``git_commit`` None: the
    checkout's HEAD). Returns the folder."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / WEIGHTS_FILE)
    meta = ModelMetadata(
        algorithm=algorithm,
        model_class=type(model).__name__,
        env=dict(to_mapping(dict(env))),
        layout=space_layout(model.observation_space, model.action_space),
        command=command,
        config_hash=None if config is None else content_hash(dict(config)),
        seed=seed,
        env_steps=env_steps,
        wall_time_s=wall_time_s,
        git_commit=git_commit if git_commit is not None else _git_commit(),
        follower=follower,
        training=dict(to_mapping(dict(training or {}))),
    )
    write_metadata(out, meta)
    return out


# -- names -----------------------------------------------------------------------------------


def shipped_models(root: Path | None = None) -> list[str]:
    """Names (``<algorithm>/<name>``) of the models under ``root`` (default: the shipped)."""
    base = root or STORE_ROOT
    return sorted(
        f"{p.parent.parent.name}/{p.parent.name}"
        for p in base.glob(f"*/*/{METADATA_FILE}")
        if p.parent.parent.name in ALGORITHMS
    )


SEED_SUFFIX = "-seed"
"""Training seed ``k >= 1`` of model ``<algorithm>/<name>`` ships as ``<name>-seed<k>``
(the same config trained with ``--seed k``); seed 0 is ``<name>`` itself."""
MAX_SEEDS = 20
"""Further seeds are looked for up to the first one that is not shipped, at most this many."""
_SEED_RE = re.compile(r"-seed[0-9]+$")


def seed_model_name(name: str, seed: int) -> str:
    """The model name of training seed ``seed`` of model ``name`` (``<algorithm>/<name>``)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    return name if seed == 0 else f"{name}{SEED_SUFFIX}{seed}"


def seed_of_model(name: str) -> tuple[str, int]:
    """The seed-0 model name and the training seed of model ``name``, the inverse of
    :func:`seed_model_name`: ``pathrl/default-seed1`` -> (``pathrl/default``, 1); a name
    without the suffix is its own seed 0. Its config is the seed-0 model's, run with
    ``--seed``."""
    m = _SEED_RE.search(name)
    if m is None:
        return name, 0
    return name[: m.start()], int(m.group()[len(SEED_SUFFIX) :])


def further_seeds(name: str, root: Path | None = None) -> list[str]:
    """The shipped models of training seeds 1, 2, ... of model ``name``, up to the first one
    that is not shipped (under ``root``, default the shipped models); none for a model that
    is itself a further seed."""
    if _SEED_RE.search(name):
        return []
    base = root or STORE_ROOT
    out = []
    for k in range(1, MAX_SEEDS + 1):
        seed_name = seed_model_name(name, k)
        if not (base / seed_name / WEIGHTS_FILE).is_file():
            break
        out.append(seed_name)
    return out


def seed_options(
    algorithm: str, options: Mapping[str, str], root: Path | None = None
) -> list[dict[str, str]]:
    """A learned planner's :meth:`~navkit.planning.Planner.seed_options`: ``options`` with
    ``checkpoint`` set to each further seed (:func:`further_seeds`) of the shipped model
    they name; none for a checkpoint given as a path."""
    name = shipped_name(options.get("checkpoint", ""), algorithm)
    if name is None:
        return []
    return [{**options, "checkpoint": s} for s in further_seeds(name, root)]


def model_folder(name: str, root: Path | None = None) -> Path:
    """The folder of model ``<algorithm>/<name>`` (whether or not it exists)."""
    algo, _, short = name.partition("/")
    if algo not in ALGORITHMS or not _NAME_RE.match(short):
        raise ConfigError(
            f"model name {name!r}: expected <algorithm>/<name> with algorithm one of "
            f"{list(ALGORITHMS)} and a lower-case name (words joined by '-' or '.')"
        )
    return (root or STORE_ROOT) / algo / short


def shipped_name(spec: str, algorithm: str | None = None) -> str | None:
    """The shipped model a ``checkpoint`` option names, or None: '' is
    ``<algorithm>/default``; ``<algorithm>/<name>`` a shipped model; for a planner of
    ``algorithm``, ``<name>`` and the old option values of :data:`ALIASES` its own."""
    if not spec:
        return f"{algorithm}/{DEFAULT_NAME}" if algorithm else None
    if algorithm is not None:
        spec = ALIASES.get((algorithm, spec), spec)
        if "/" not in spec:
            spec = f"{algorithm}/{spec}"
    algo, _, short = spec.partition("/")
    if algo in ALGORITHMS and _NAME_RE.match(short) and "/" not in short:
        if (STORE_ROOT / algo / short / WEIGHTS_FILE).is_file():
            return spec
    return None


def resolve_checkpoint(spec: str, algorithm: str | None = None) -> Path:
    """The weights file a ``checkpoint`` option names: a shipped model
    (:func:`shipped_name`; it wins over a local path of the same spelling, write
    ``./pathrl/default`` for that), else a path: a model folder -> its ``model.zip``, a file
    as given. Existence is checked by :func:`load_checkpoint`, not here."""
    name = shipped_name(spec, algorithm)
    if name is not None:
        return STORE_ROOT / name / WEIGHTS_FILE
    if not spec:
        raise ConfigError("checkpoint: empty, and no algorithm to take the default model of")
    p = Path(spec)
    return p / WEIGHTS_FILE if p.is_dir() else p


def display_name(weights: Path) -> str:
    """``<algorithm>/<name>`` for a shipped model's weights, else the path."""
    try:
        rel = weights.resolve().relative_to(STORE_ROOT)
    except ValueError:
        return str(weights.parent) if weights.name == WEIGHTS_FILE else str(weights)
    return str(rel.parent) if rel.name == WEIGHTS_FILE else str(weights)


# -- reading ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Checkpoint:
    """A checked model: its weights file, metadata and SB3's ``data`` dict (spaces, policy
    keyword arguments)."""

    weights: Path
    metadata: ModelMetadata
    data: dict[str, Any] = field(repr=False)

    @property
    def folder(self) -> Path:
        return self.weights.parent

    @property
    def metadata_file(self) -> Path:
        return self.weights.parent / METADATA_FILE

    @property
    def hash(self) -> str:
        return checkpoint_hash(self.weights)


def check_weights_file(path: Path, who: str, spec: str = "") -> Path:
    """Refuse, with one line, a weights file that SB3 could not load (module docstring)."""
    if not path.exists():
        if path.name == WEIGHTS_FILE and path.parent.is_dir() and spec:
            raise CheckpointError(
                f"{who}: checkpoint {str(path.parent)!r} is a directory without "
                f"{WEIGHTS_FILE} (not a model folder)"
            )
        known = ", ".join(n for n in shipped_models() if n.startswith(f"{who}/")) or "none"
        raise CheckpointError(
            f"{who}: checkpoint {str(spec or path)!r} does not exist (a path to a model folder "
            f"or its {WEIGHTS_FILE}, or a shipped model: {known})"
        )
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


def read_metadata(folder: Path, who: str) -> ModelMetadata:
    """``folder/metadata.json`` as :class:`ModelMetadata`, one line naming the file if not."""
    p = folder / METADATA_FILE
    if not p.exists():  # without it the action map, speed and frames would be guesses
        raise CheckpointMismatchError(
            f"{who}: no metadata file {str(p)!r} beside the weights (the environment config "
            "the policy was trained with: without it the planner would guess); `navkit train` "
            "writes it (navkit.learned.model_store.save_model)"
        )
    try:
        return ModelMetadata.from_mapping(read_json_object(p, who), f"{who}: {p}")
    except CheckpointError:
        raise
    except ConfigError as e:
        raise CheckpointError(str(e)) from None


def _sb3_data(path: Path, who: str) -> dict[str, Any]:
    from stable_baselines3.common.save_util import load_from_zip_file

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


def load_checkpoint(spec: str, algorithm: str) -> Checkpoint:
    """Resolve and check the model a ``checkpoint`` option names for the planner
    ``algorithm``: the weights file, the metadata (of this algorithm) and the weights'
    spaces against the metadata's layout. Every problem is one :class:`CheckpointError`
    line naming the file."""
    weights = resolve_checkpoint(spec, algorithm)
    check_weights_file(weights, algorithm, spec)
    meta = read_metadata(weights.parent, algorithm)
    if meta.algorithm != algorithm:
        where = display_name(weights)
        raise CheckpointMismatchError(
            f"{algorithm}: checkpoint {where!r} was trained as {meta.algorithm!r}, not "
            f"{algorithm!r} (its {METADATA_FILE}); use --planner "
            f"{meta.algorithm}:checkpoint={where}"
        )
    data = _sb3_data(weights, algorithm)
    got = space_layout(data["observation_space"], data["action_space"])
    if got != meta.layout:
        raise CheckpointMismatchError(
            f"{algorithm}: checkpoint {str(weights)!r} has observation {got['observation']} "
            f"and action {got['action']}, but its {METADATA_FILE} says observation "
            f"{meta.layout['observation']} and action {meta.layout['action']}"
        )
    return Checkpoint(weights, meta, data)


def check_layout(ck: Checkpoint, observation_space: Any, action_space: Any) -> None:
    """Refuse a checkpoint whose layout is not the one the planner builds from its env
    config (and the running sensor)."""
    want = space_layout(observation_space, action_space)
    if ck.metadata.layout != want:
        raise CheckpointMismatchError(
            f"{ck.metadata.algorithm}: checkpoint {str(ck.weights)!r} has observation "
            f"{ck.metadata.layout['observation']} and action {ck.metadata.layout['action']}, "
            f"but this planner builds observation {want['observation']} and action "
            f"{want['action']} from its {METADATA_FILE}"
        )


def load_model(ck: Checkpoint, custom_objects: dict[str, Any] | None = None) -> Any:
    """The SB3 model of a checked checkpoint, on the CPU, without the replay or rollout
    buffer SB3 allocates on load (untouched pages until a per-robot deepcopy of the planner
    copies them: GBs in an 8-robot scene; acting needs none)."""
    from navkit.learned.sac import SharedEncoderSAC
    from stable_baselines3 import PPO, SAC

    classes: dict[str, Any] = {"SAC": SAC, "SharedEncoderSAC": SharedEncoderSAC, "PPO": PPO}
    who = ck.metadata.algorithm
    cls = classes.get(ck.metadata.model_class)
    if cls is None:
        raise CheckpointError(
            f"{who}: {ck.metadata_file}: model_class {ck.metadata.model_class!r} is not one of "
            f"{sorted(classes)}"
        )
    try:
        model = cls.load(ck.weights, device="cpu", custom_objects=custom_objects)
    except Exception as exc:  # weights that do not fit the network the data describes
        raise CheckpointError(
            f"{who}: cannot load the weights of {str(ck.weights)!r} as {cls.__name__} "
            f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    for buf in ("replay_buffer", "rollout_buffer"):
        if hasattr(model, buf):
            setattr(model, buf, None)
    return model
