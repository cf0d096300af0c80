"""The learning environments reproduce the recorded episodes bit for bit.

``tests/fixtures/env_equivalence.json`` holds episodes of ``navkit/PathRL-v0`` and
``navkit/Velocity-v0`` for fixed scenes and fixed random actions, recorded by
``tests/fixtures/make_env_equivalence.py`` (observation digests, rewards, terminations and
reward terms per step). Every case is replayed here; any change to an observation byte, a
reward or an episode end fails it.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
from typing import Any

import pytest

FIXTURE_DIR = Path(__file__).parent / "fixtures"
CASES = json.loads((FIXTURE_DIR / "env_equivalence.json").read_text())


def _recorder() -> Any:
    spec = importlib.util.spec_from_file_location(
        "make_env_equivalence", FIXTURE_DIR / "make_env_equivalence.py"
    )
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fixture_covers_both_environments_and_episode_ends() -> None:
    kinds = {c["env"] for c in CASES}
    assert kinds == {"pathrl", "velocity"}
    ends = [c["steps"][-1] for c in CASES]
    assert any(e["terminated"] for e in ends)
    assert any(not (e["terminated"] or e["truncated"]) for e in ends)
    assert any(c["family"] == "agents8" for c in CASES)  # peers driven
    assert any(c["config"].get("pedestrian_map") for c in CASES)


@pytest.mark.parametrize(
    "case", CASES, ids=[f"{c['env']}-{c['family']}-{c['scene_seed']}" for c in CASES]
)
def test_environment_reproduces_recorded_episode(case: dict[str, Any]) -> None:
    rec = _recorder()
    got = rec.record_case(
        case["env"],
        case["config"],
        case["family"],
        case["scene_seed"],
        case["action_seed"],
        len(case["steps"]) - 1,
        {"family": case["family"], "scene_seed": case["scene_seed"]},
    )
    assert len(got["steps"]) == len(case["steps"])
    for k, (a, b) in enumerate(zip(got["steps"], case["steps"], strict=True)):
        assert a == b, f"step {k} differs"
