"""Every shipped policy, in its model folder, acts as the checkpoint it was converted from.

The reference (``tests/fixtures/checkpoint_reference.json``, written by
``tests/fixtures/make_checkpoint_reference.py`` from the checkpoints before their conversion)
holds each policy's deterministic action on fixed observations and its episodes on the first
test seeds of static16 and dyn4x4. Actions are compared bit for bit (fast); episodes by
outcome, steps and the SHA-256 of the state array (slow: about a minute for all models).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
import make_checkpoint_reference as ref  # noqa: E402

REFERENCE: dict[str, Any] = json.loads((FIXTURES / "checkpoint_reference.json").read_text())
MODELS = sorted(REFERENCE["models"])


def _planner(name: str) -> Any:
    from navkit.learned.model_card import planner_spec

    from navkit.registry import make_planner

    return make_planner(planner_spec(name))


def test_every_shipped_model_has_a_reference_and_every_reference_ships() -> None:
    from navkit.learned.model_store import shipped_models

    assert shipped_models() == MODELS


@pytest.mark.parametrize("name", MODELS)
def test_actions_on_fixed_observations_are_bit_identical(name: str) -> None:
    want = REFERENCE["models"][name]
    planner = _planner(name)
    shapes = ref.observation_shapes(planner)
    assert {k: list(v) for k, v in shapes.items()} == want["observation_shapes"]
    obs = ref.fixed_observations(shapes, REFERENCE["n_obs"], REFERENCE["obs_seed"])
    assert ref.policy_actions(planner, obs) == want["actions"]


@pytest.mark.slow
@pytest.mark.parametrize("name", MODELS)
def test_episodes_on_test_seeds_are_identical(name: str) -> None:
    from navkit.learned.model_card import planner_spec

    from navkit.seeds import split_seeds

    want = REFERENCE["models"][name]["episodes"]
    planner = _planner(name)
    for fam in REFERENCE["families"]:
        seeds = split_seeds("test", REFERENCE["episodes_per_family"], fam)
        assert sorted({e["seed"] for e in want[fam]}) == seeds  # the test split's first seeds
        got = ref.run_episodes(planner_spec(name), planner, fam, seeds)
        assert got == want[fam], f"{name} on {fam}"
