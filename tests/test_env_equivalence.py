"""The learning environments reproduce the recorded episodes bit for bit.

``tests/fixtures/recordings/<platform>/env_equivalence.json`` holds episodes of
``navkit/PathRL-v0`` and ``navkit/Velocity-v0`` for fixed scenes and fixed random actions,
recorded by ``tests/fixtures/make_env_equivalence.py`` (observation digests, rewards,
terminations and reward terms per step). Every case is replayed here against the recording of
the platform the test runs on (``tests/fixtures/fixture_platform.py``: observation digests and
float rewards hold for one floating point and SIMD dispatch); any change to an observation
byte, a reward or an episode end fails it. On a platform without recordings the replays skip,
saying how to record one.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
import fixture_platform as fp  # noqa: E402
import make_env_equivalence as rec  # noqa: E402

CASES = rec.CASES
IDS = [f"{env}-{family}-{scene_seed}" for env, _, family, scene_seed, _, _ in CASES]


def _recorded_cases() -> list[dict[str, Any]]:
    cases: list[dict[str, Any]] = fp.require_recording(rec.NAME)["cases"]
    return cases


def test_cases_cover_both_environments_and_episode_ends() -> None:
    assert {c[0] for c in CASES} == {"pathrl", "velocity"}
    assert any(c[2] == "agents8" for c in CASES)  # peers driven
    assert any(c[1].get("pedestrian_map") for c in CASES)
    recorded = _recorded_cases()
    header = [
        (c["env"], c["config"], c["family"], c["scene_seed"], c["action_seed"]) for c in recorded
    ]
    assert header == [c[:5] for c in CASES]  # the recorder's cases, in order
    ends = [c["steps"][-1] for c in recorded]
    assert any(e["terminated"] for e in ends)
    assert any(not (e["terminated"] or e["truncated"]) for e in ends)


@pytest.mark.parametrize("index", range(len(CASES)), ids=IDS)
def test_environment_reproduces_recorded_episode(index: int) -> None:
    case = _recorded_cases()[index]
    kind, config, family, scene_seed, action_seed, _ = CASES[index]
    assert (case["env"], case["config"], case["scene_seed"]) == (kind, config, scene_seed)
    got = rec.record_case(
        kind,
        config,
        family,
        scene_seed,
        action_seed,
        len(case["steps"]) - 1,
        {"family": family, "scene_seed": scene_seed},
    )
    assert len(got["steps"]) == len(case["steps"])
    for k, (a, b) in enumerate(zip(got["steps"], case["steps"], strict=True)):
        assert a == b, f"step {k} differs"
