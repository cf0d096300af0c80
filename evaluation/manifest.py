"""The episode manifest: which (scenario family, seed, episode index) every planner runs.

A comparison is *paired*: all planners run exactly the same episodes. The manifest is a pure
function of ``(scenarios, episodes, base seed)``; it never depends on the planners, the
number of workers, the machine or the Python hash seed.

Episode seeds come from :class:`numpy.random.SeedSequence` with entropy ``base_seed`` and
spawn key ``(crc32(family), episode_index)``, so

* the seed of episode ``i`` of a family does not depend on ``--episodes`` or on which other
  families are listed: ``--episodes 100`` is a prefix of ``--episodes 1000``, and a store
  from the quick run is reused by the long one;
* different families get unrelated seed streams (they are not the same layout with more
  obstacles).
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from navkit.config import ConfigError

_FAMILY_RE = re.compile(r"^[^,\s]+$")
"""A family, a YAML path or a variant: anything without commas or whitespace."""


@dataclass(frozen=True, order=True)
class ManifestEntry:
    """One episode of the manifest. ``seed`` seeds both the scenario and the simulation."""

    scenario: str
    episode: int
    seed: int


VARIANT_SEP = "@"
"""``family@key=value;...`` is a scenario variant: the family's scene with robot limits
overridden (e.g. ``static16@max_speed=0.4`` for the speed-robustness sweep)."""


def split_variant(name: str) -> tuple[str, dict[str, str]]:
    """``"static16@max_speed=0.4"`` -> ``("static16", {"max_speed": "0.4"})``."""
    base, sep, rest = name.partition(VARIANT_SEP)
    opts: dict[str, str] = {}
    if sep:
        for item in rest.split(";"):
            k, eq, v = item.partition("=")
            if not eq or not k.strip():
                raise ConfigError(f"scenario {name!r}: variant {item!r} is not key=value")
            opts[k.strip()] = v.strip()
    return base, opts


def resolve_variant(name: str, seed: int) -> Any:
    """The :class:`navkit.scenarios.Scenario` of ``name`` (family, YAML file or variant) for
    ``seed``. Variant keys are :class:`navkit.robot.RobotConfig` fields; an unknown key or
    invalid value raises :class:`ConfigError` naming the known ones."""
    from navkit.config import from_mapping, to_mapping
    from navkit.robot import RobotConfig
    from navkit.scenarios import resolve_scenario

    base, opts = split_variant(name)
    sc = resolve_scenario(base, seed)
    if not opts:
        return sc
    robot = from_mapping(
        RobotConfig, {**to_mapping(sc.robot), **opts}, where=f"scenario {name!r}: robot"
    )
    return dataclasses.replace(
        sc, robot=robot, name=f"{sc.name}{VARIANT_SEP}{name.partition(VARIANT_SEP)[2]}"
    )


def episode_seed(base_seed: int, family: str, episode: int) -> int:
    """The seed of episode ``episode`` of ``family`` (a 31-bit non-negative int).

    Variants share their base family's seeds (``static16@max_speed=0.4`` episode i is the
    scene of ``static16`` episode i), so a sweep over variants is paired too."""
    base, _ = split_variant(family)
    key = (zlib.crc32(base.encode()), episode)
    ss = np.random.SeedSequence(entropy=base_seed, spawn_key=key)
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)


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
    name, ``episodes < 1`` or a negative seed (whether a family *exists* is the scenario
    registry's business, checked by the CLI).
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
    entries = tuple(
        ManifestEntry(f, i, episode_seed(seed, f, i)) for i in range(episodes) for f in fams
    )
    return Manifest(fams, episodes, seed, entries)
