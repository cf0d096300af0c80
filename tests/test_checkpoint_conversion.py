"""Every shipped policy, in its model folder, acts as the checkpoint it was converted from.

The reference (``tests/fixtures/recordings/<platform>/checkpoint_reference.json``, written by
``tests/fixtures/make_checkpoint_reference.py``; its docstring says from which checkpoints)
holds each policy's deterministic action on fixed observations and its episodes on the first
test seeds of static16 and dyn4x4. Actions are compared bit for bit (fast); episodes by
outcome, steps and the SHA-256 of the state array (slow: about a minute for all models). Both
hold for one floating point and SIMD dispatch, so each platform has its own reference
(``tests/fixtures/fixture_platform.py``); on a platform without one the comparisons skip,
saying how to record it.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
import fixture_platform as fp  # noqa: E402
import make_checkpoint_reference as ref  # noqa: E402

MODELS = sorted(ref.MODELS)


def _reference() -> dict[str, Any]:
    """This platform's reference."""
    return fp.require_recording(ref.NAME)


def _planner(name: str) -> Any:
    from navkit.learned.model_card import planner_spec

    from navkit.registry import make_planner

    return make_planner(planner_spec(name))


def _made_by_its_config(name: str) -> bool:
    """Whether shipped model ``name`` was trained by its bundled config (same config hash)."""
    from navkit.learned import model_store
    from navkit.learned.train_seeds import own_config

    seed0, seed = model_store.seed_of_model(name)
    algo, _, short = seed0.partition("/")
    meta = model_store.read_metadata(model_store.model_folder(name), name)
    own = own_config(algo, short, seed, None, None).to_mapping()
    return meta.config_hash == model_store.content_hash(dict(own))


def test_every_converted_model_has_a_reference_and_every_reference_ships() -> None:
    """The reference covers the models converted from earlier checkpoints: every shipped model
    but those trained by their own bundled config."""
    from navkit.learned.model_store import shipped_models

    converted = [n for n in shipped_models() if not _made_by_its_config(n)]
    assert converted == MODELS and "pathrl/default" not in MODELS
    assert sorted(_reference()["models"]) == MODELS


@pytest.mark.parametrize("name", MODELS)
def test_actions_on_fixed_observations_are_bit_identical(name: str) -> None:
    reference = _reference()
    want = reference["models"][name]
    planner = _planner(name)
    shapes = ref.observation_shapes(planner)
    assert {k: list(v) for k, v in shapes.items()} == want["observation_shapes"]
    obs = ref.fixed_observations(shapes, reference["n_obs"], reference["obs_seed"])
    assert ref.policy_actions(planner, obs) == want["actions"]


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_episodes_on_test_seeds_are_identical(name: str) -> None:
    from navkit.learned.model_card import planner_spec

    from navkit.seeds import split_seeds

    reference = _reference()
    want = reference["models"][name]["episodes"]
    planner = _planner(name)
    for fam in reference["families"]:
        seeds = split_seeds("test", reference["episodes_per_family"], fam)
        assert sorted({e["seed"] for e in want[fam]}) == seeds  # the test split's first seeds
        got = ref.run_episodes(planner_spec(name), planner, fam, seeds)
        assert got == want[fam], f"{name} on {fam}"
