"""The episode manifest: which (scenario family, seed, episode index) every planner runs.

A comparison is *paired*: all planners run exactly the same episodes. The manifest is a pure
function of ``(scenarios, episodes, base seed)``; it never depends on the planners, the
number of workers, the machine or the Python hash seed.

Episode seeds are test seeds of the seed plan (:func:`navkit.seeds.seed_range`, 0-4 999): each
family's test range is shuffled by a permutation drawn from a
:class:`numpy.random.SeedSequence` with entropy ``base_seed`` and spawn key
``(crc32(family),)``, and episode ``i`` takes the ``i``-th seed of the shuffle, so

* no comparison episode is a training or validation scene;
* the seeds of a family's episodes are distinct (at most the test range's 5 000 episodes);
* the seed of episode ``i`` of a family does not depend on ``--episodes`` or on which other
  families are listed: ``--episodes 100`` is a prefix of ``--episodes 1000``, and a store
  from the quick run is reused by the long one;
* different families get unrelated seed orders (they are not the same layout with more
  obstacles).

Scene identity (:func:`scene_hash`): what a stored episode's scene is made of. A YAML file is
its bytes (an edited file is another scene, whatever its path); a generated family is its
name and variant options (the seed is part of every episode's key, and the generator's code
is part of the code version, :func:`navkit.evaluation.provenance.code_hash`).

:func:`validate_scenario` checks a scenario name before any episode runs, the way
``navkit run`` would meet the problem: the scene is resolved (strict YAML for a file) and its
world built, agents included, so an unknown agent model is one line, not a stored error.
"""

from __future__ import annotations

import hashlib
import re
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from navkit.config import ConfigError, NavkitError
from navkit.scenarios import FAMILIES, is_family, resolve_scenario, split_variant
from navkit.seeds import seed_range

_FAMILY_RE = re.compile(r"^[^,\s]+$")
"""A family, a YAML path or a variant: anything without commas or whitespace."""


@dataclass(frozen=True, order=True)
class ManifestEntry:
    """One episode of the manifest. ``seed`` seeds both the scenario and the simulation."""

    scenario: str
    episode: int
    seed: int


def scene_source(name: str) -> Path | None:
    """The YAML file behind scenario ``name`` (variant options ignored), or None for a
    generated family or a name that is neither (a test runner's own scene)."""
    base, _ = split_variant(name)
    if base in FAMILIES:
        return None
    p = Path(base)
    if base.endswith((".yaml", ".yml")) or p.exists():
        return p
    return None


def scene_hash(name: str) -> str:
    """Content identity of scenario ``name`` (see the module docstring): 16 hex digits.

    A scene file that cannot be read hashes as missing (the episode then fails, and its
    error row is rerun once the file is back)."""
    base, opts = split_variant(name)
    src = scene_source(name)
    h = hashlib.sha256()
    if src is None:
        h.update(b"name\0" + base.encode())
    else:
        try:
            h.update(b"file\0" + src.read_bytes())
        except OSError:
            h.update(b"missing\0" + base.encode())
    for k in sorted(opts):
        h.update(f"\0{k}={opts[k]}".encode())
    for f in _map_files_of(name):  # a map's YAML and image are part of the scene
        try:
            h.update(b"\0map\0" + f.read_bytes())
        except OSError:
            h.update(b"\0map-missing\0" + str(f).encode())
    return h.hexdigest()[:16]


def _map_files_of(name: str) -> list[Path]:
    """The files of the occupancy-grid map scenario ``name`` uses (none for a scene without a
    map, or one that does not build: its episodes then fail and are rerun once it does)."""
    from navkit.maps import map_files

    if split_variant(name)[0] in FAMILIES:  # generated on the open arena, never on a map
        return []
    try:
        sc = resolve_scenario(name, 0)
    except (NavkitError, OSError, ValueError, TypeError):
        return []
    return map_files(sc.map) if sc.map else []


def validate_scenario(name: str, seed: int) -> Any:
    """Resolve ``name`` for ``seed`` and build its simulation (world and agents) as
    ``navkit run`` does before the first step; return the :class:`~navkit.scenarios.Scenario`.

    A file is read as strict YAML (duplicate keys and binary files refused). Every problem is
    a :class:`~navkit.config.NavkitError` naming the scenario (one line)."""
    from navkit.validate import check_scenario

    try:
        sc = resolve_scenario(name, seed)
    except ConfigError:
        raise
    except (TypeError, ValueError, OSError) as e:
        raise ConfigError(f"scenario {name!r}: {type(e).__name__}: {e}") from None
    check_scenario(sc, seed, where=f"scenario {name!r}")
    return sc


def episode_seed_range(family: str) -> range:
    """The test range of the seed plan that ``family``'s episodes draw from (a name that is
    neither a family nor a YAML file, e.g. a test runner's own scene, takes the shared plan)."""
    base, _ = split_variant(family)
    known = is_family(base) or scene_source(family) is not None
    return seed_range("test", base if known else None)


def family_seeds(base_seed: int, family: str, episodes: int) -> list[int]:
    """The seeds of episodes ``0 .. episodes - 1`` of ``family``: the first ``episodes`` of a
    shuffle of its test range fixed by ``(base_seed, family)``.

    Variants share their base family's seeds (``static16@max_speed=0.4`` episode i is the
    scene of ``static16`` episode i), so a sweep over variants is paired too. More episodes
    than test seeds raises :class:`ConfigError`."""
    test = episode_seed_range(family)
    if episodes > len(test):
        raise ConfigError(
            f"episodes: at most {len(test)} per scenario (the test seeds "
            f"{test.start}-{test.stop - 1}), got {episodes}"
        )
    base, _ = split_variant(family)
    ss = np.random.SeedSequence(entropy=base_seed, spawn_key=(zlib.crc32(base.encode()),))
    order = np.random.default_rng(ss).permutation(len(test))
    return [test[int(k)] for k in order[:episodes]]


def episode_seed(base_seed: int, family: str, episode: int) -> int:
    """The seed of episode ``episode`` of ``family`` (see :func:`family_seeds`)."""
    return family_seeds(base_seed, family, episode + 1)[episode]


@dataclass(frozen=True)
class Manifest:
    """An ordered, duplicate-free list of :class:`ManifestEntry`.

    Order is episode-major: episode 0 of every family, then episode 1, ... so that a run
    stopped early still has every family and (with the harness's planner interleaving) every
    planner on the same episodes.
    """

    scenarios: tuple[str, ...]
    episodes: int
    base_seed: int
    entries: tuple[ManifestEntry, ...]

    def __iter__(self) -> Iterator[ManifestEntry]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)


def build_manifest(scenarios: Sequence[str], episodes: int, seed: int = 0) -> Manifest:
    """Build the manifest for ``scenarios`` x ``episodes`` from base seed ``seed``.

    Raises :class:`ConfigError` for an empty or duplicated scenario list, a malformed family
    name, ``episodes < 1`` or more than the test seeds, a negative seed (whether a family
    *exists* is the scenario registry's business, checked by the CLI).
    """
    fams = tuple(scenarios)
    if not fams:
        raise ConfigError("scenarios: at least one scenario family is needed")
    dup = sorted({f for f in fams if fams.count(f) > 1})
    if dup:
        raise ConfigError(f"scenarios: listed more than once: {dup}")
    for f in fams:
        if not isinstance(f, str) or not _FAMILY_RE.match(f):
            raise ConfigError(f"scenarios: invalid family name {f!r}")
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ConfigError(f"episodes: must be an integer >= 1, got {episodes!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"seed: must be an integer >= 0, got {seed!r}")
    seeds = {f: family_seeds(seed, f, episodes) for f in fams}
    entries = tuple(ManifestEntry(f, i, seeds[f][i]) for i in range(episodes) for f in fams)
    return Manifest(fams, episodes, seed, entries)
