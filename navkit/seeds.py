"""The seed plan: which scene seeds train, which choose (validation) and which report (test).

A family scene is a pure function of ``(family, seed)`` (:func:`navkit.scenarios.make_scenario`),
so keeping evaluation away from training scenes is keeping seed ranges apart. Three named,
disjoint, half-open ranges of scene seeds:

===============  =======================  ==================================================
split            seeds                    used for
===============  =======================  ==================================================
``test``         0 - 4 999                model cards' held-out test (0-199, then the fresh
                                          check 200-399) and the episodes of
                                          ``navkit compare`` / ``make reports``
``validation``   5 000 - 9 999            in-training evaluation and every choice of a model
                                          or setting (the shipped models were chosen on
                                          5 000-5 999, 6 000-6 099 and 7 000-7 199)
``train``        10 000 - 2**31 - 2       training scenes, drawn uniformly from the range
                                          (the shipped PathRL models were trained on
                                          10 000 - 10 009 999)
===============  =======================  ==================================================

Every family has the same plan, and that is deliberate: families share scenes. A map family's
``<map>_route<k>`` is the scene of ``<map>`` for the seeds with ``seed % routes == k``,
``long_routes_static`` is ``long_routes`` without its pedestrians, and a variant
(``static16@max_speed=0.4``) drives its base family's scenes. Ranges that differed per family
would make one family's test scene another family's training scene. The ``family`` argument
is still checked (an unknown family is an error, not a silent default), so a family that
needs its own ranges gets them here without changing a caller.

A scenario YAML file is one fixed scene; its seed only seeds the simulation (pedestrians), and
it takes the same plan.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from navkit.config import NavkitError
from navkit.scenarios import FAMILIES, MAP_FAMILIES, is_family, split_variant

SPLITS: tuple[str, ...] = ("train", "validation", "test")
"""The splits of the seed plan, in the order a model meets them."""


@dataclass(frozen=True)
class SeedPlan:
    """Disjoint half-open ranges of scene seeds, one per split (see the module docstring)."""

    train: range
    validation: range
    test: range

    def range_of(self, split: str) -> range:
        """The seeds of ``split``; an unknown split raises :class:`NavkitError` naming it."""
        if split not in SPLITS:
            raise NavkitError(f"seed plan: unknown split {split!r}; the splits are {list(SPLITS)}")
        r: range = getattr(self, split)
        return r


PLAN = SeedPlan(
    test=range(0, 5_000),
    validation=range(5_000, 10_000),
    train=range(10_000, 2**31 - 1),
)
"""The plan of every family (module docstring: why one plan). The training range's end is the
bound of the shipped velocity models' draw ``integers(10_000, 2**31 - 1)``, so
``rng.integers(r.start, r.stop)`` over it gives their scenes."""


def plan_for(family: str | None = None) -> SeedPlan:
    """The seed plan of ``family`` (a family, a variant ``family@key=value``, one route of a map
    family, or a scenario YAML path; None: the plan every family shares).

    An unknown family raises :class:`NavkitError` naming it."""
    if family is None:
        return PLAN
    base, _ = split_variant(family)
    if is_family(base) or base.endswith((".yaml", ".yml")) or Path(base).is_file():
        return PLAN
    raise NavkitError(
        f"seed plan: unknown family {family!r}; known families are "
        f"{sorted(FAMILIES) + sorted(MAP_FAMILIES)} (or a path to a YAML file)"
    )


def seed_range(split: str, family: str | None = None) -> range:
    """The half-open range of scene seeds of ``split`` for ``family``."""
    return plan_for(family).range_of(split)


def split_seeds(split: str, n: int, family: str | None = None, start: int = 0) -> list[int]:
    """The ``n`` seeds of ``split`` from offset ``start`` (``seed_range(split)[start:start+n]``).

    ``n`` or ``start`` negative, or ``start + n`` beyond the split's range, raises
    :class:`NavkitError` naming the split and its size."""
    r = seed_range(split, family)
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise NavkitError(
            f"seed plan: the number of {split} seeds must be an integer >= 0, got {n!r}"
        )
    if isinstance(start, bool) or not isinstance(start, int) or start < 0:
        raise NavkitError(f"seed plan: the {split} offset must be an integer >= 0, got {start!r}")
    if start + n > len(r):
        raise NavkitError(
            f"seed plan: {n} {split} seeds from offset {start} do not fit; the {split} split "
            f"has {len(r)} seeds ({r.start}-{r.stop - 1})"
        )
    return list(r[start : start + n])


def split_of(seed: int, family: str | None = None) -> str:
    """The split that ``seed`` belongs to for ``family``; a seed outside every range raises
    :class:`NavkitError`."""
    plan = plan_for(family)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise NavkitError(f"seed plan: a seed is an integer, got {seed!r}")
    for split in SPLITS:
        if seed in plan.range_of(split):
            return split
    raise NavkitError(f"seed plan: seed {seed!r} is in no split (train, validation or test)")
