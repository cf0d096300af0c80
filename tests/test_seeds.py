"""The seed plan: disjoint train / validation / test ranges for every family and variant."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from navkit.evaluation.manifest import build_manifest, episode_seed
from navkit.learned import ENVIRONMENTS  # importing it registers the learning environments

from navkit.config import ConfigError, NavkitError
from navkit.scenarios import FAMILIES, MAP_FAMILIES, MAP_ROUTES
from navkit.seeds import SPLITS, plan_for, seed_range, split_of, split_seeds

#: Every scenario name the seed plan must cover: generated and map families, one route of a
#: map family, and variants of each (a variant drives its base family's scenes).
NAMES: tuple[str, ...] = (
    *FAMILIES,
    *MAP_FAMILIES,
    *(f"{m}_route{k}" for m, routes in MAP_ROUTES.items() for k in range(len(routes))),
    *(f"{f}@max_speed=0.4" for f in FAMILIES),
    *(f"{m}@max_speed=0.2;max_steer=0.5" for m in MAP_FAMILIES),
)

names = st.sampled_from((None, *NAMES))


@pytest.mark.parametrize("family", (None, *NAMES))
def test_ranges_pairwise_disjoint_and_nonempty(family: str | None) -> None:
    ranges = {s: seed_range(s, family) for s in SPLITS}
    for r in ranges.values():
        assert r.step == 1 and len(r) > 0 and r.start >= 0
    for (a, ra), (b, rb) in itertools.combinations(ranges.items(), 2):
        # Half-open ranges overlap iff each starts before the other ends.
        assert ra.stop <= rb.start or rb.stop <= ra.start, (family, a, b)


def test_families_that_share_scenes_share_the_plan() -> None:
    # office_route1 is office's scene for seeds = 1 mod 3, long_routes_static is long_routes
    # without pedestrians, a variant is its base family: one family's test scene must never
    # be a related family's training scene.
    plans = {plan_for(n) for n in NAMES}
    assert len(plans) == 1
    assert plan_for("static16@max_speed=0.4") == plan_for("static16") == plan_for(None)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 2), family=names)
def test_every_seed_in_exactly_one_split(seed: int, family: str | None) -> None:
    owners = [s for s in SPLITS if seed in seed_range(s, family)]
    assert owners == [split_of(seed, family)]


@settings(max_examples=200, deadline=None)
@given(
    split=st.sampled_from(SPLITS),
    n=st.integers(0, 300),
    start=st.integers(0, 4_700),
    family=names,
)
def test_split_seeds_stay_in_their_split(
    split: str, n: int, start: int, family: str | None
) -> None:
    seeds = split_seeds(split, n, family, start)
    assert len(seeds) == len(set(seeds)) == n
    assert all(split_of(s, family) == split for s in seeds)
    if n:
        assert seeds[0] == seed_range(split, family).start + start
    # Offsets page through the split without overlap: [start, start+n) then [start+n, ...).
    nxt = split_seeds(split, 5, family, start + n)
    assert not set(seeds) & set(nxt)


def test_seeds_the_project_has_used_stay_in_their_purpose() -> None:
    # Model cards' test seeds and the fresh check; the validation seeds of the decision log;
    # the training draws of the shipped PathRL (10 000 + U[0, 1e7)) and velocity
    # (U[10 000, 2^31-1)) models, at both ends.
    used = {
        "test": [0, 199, 200, 399],
        "validation": [5_000, 5_999, 6_000, 6_099, 7_000, 7_199],
        "train": [10_000, 10_000 + 10_000_000 - 1, 2**31 - 2],
    }
    for split, seeds in used.items():
        for family in (None, *NAMES):
            assert [split_of(s, family) for s in seeds] == [split] * len(seeds)


def test_training_range_reproduces_the_velocity_draw() -> None:
    import numpy as np

    r = seed_range("train")
    a = np.random.default_rng(3).integers(10_000, 2**31 - 1, size=50)
    b = np.random.default_rng(3).integers(r.start, r.stop, size=50)
    assert (a == b).all()


def test_bad_input_is_one_clear_error() -> None:
    with pytest.raises(NavkitError, match="unknown split 'holdout'"):
        seed_range("holdout")
    with pytest.raises(NavkitError, match="unknown family 'static17'"):
        seed_range("test", "static17")
    with pytest.raises(NavkitError, match="do not fit; the test split has 5000 seeds"):
        split_seeds("test", 2, start=4_999)
    with pytest.raises(NavkitError, match="must be an integer >= 0"):
        split_seeds("train", -1)
    with pytest.raises(NavkitError, match="in no split"):
        split_of(-1)
    with pytest.raises(NavkitError, match="in no split"):
        split_of(2**31 - 1)
    with pytest.raises(NavkitError, match="a seed is an integer"):
        split_of(True)
    # a YAML scenario file takes the shared plan
    assert seed_range("test", "scenes/corridor.yaml") == seed_range("test")


# -- navkit compare / make reports: the manifest draws test seeds -----------------------------


@settings(max_examples=60, deadline=None)
@given(
    base_seed=st.integers(0, 2**63),
    families=st.lists(st.sampled_from(NAMES), min_size=1, max_size=3, unique=True),
    episodes=st.integers(1, 120),
)
def test_manifest_seeds_are_distinct_test_seeds(
    base_seed: int, families: list[str], episodes: int
) -> None:
    m = build_manifest(families, episodes, base_seed)
    for f in families:
        seeds = [e.seed for e in m if e.scenario == f]
        assert len(seeds) == len(set(seeds)) == episodes
        assert all(split_of(s, f) == "test" for s in seeds)
        assert episode_seed(base_seed, f, episodes - 1) == seeds[-1]


def test_manifest_covers_the_whole_test_range_and_no_more() -> None:
    test = seed_range("test", "static16")
    m = build_manifest(["static16"], len(test), seed=5)
    assert sorted(e.seed for e in m) == list(test)
    with pytest.raises(ConfigError, match=f"at most {len(test)} per scenario"):
        build_manifest(["static16"], len(test) + 1, seed=5)


def test_manifest_variants_share_their_base_family_seeds() -> None:
    m = build_manifest(["static16", "static16@max_speed=0.4", "static24"], 30, seed=2)
    by = {f: [e.seed for e in m if e.scenario == f] for f in m.scenarios}
    assert by["static16"] == by["static16@max_speed=0.4"]
    assert by["static16"] != by["static24"]  # unrelated orders per family


# -- the learning environments draw training scenes from the train range -------------------


@pytest.mark.parametrize("env_id", sorted(ENVIRONMENTS))
@settings(max_examples=3, deadline=None)
@given(env_seed=st.integers(0, 2**32 - 1))
def test_learning_envs_train_on_train_seeds(env_id: str, env_seed: int) -> None:
    import gymnasium as gym
    import navkit.learned  # noqa: F401  (registers the environments)

    env = gym.make(env_id)
    try:
        _, info = env.reset(seed=env_seed)
        seeds = [info["scene_seed"]] + [env.reset()[1]["scene_seed"] for _ in range(2)]
    finally:
        env.close()
    assert [split_of(s, info["family"]) for s in seeds] == ["train"] * 3
