"""Same seeds, same numbers: fixed episodes replay to the stored metrics, bit for bit.

The recording ``tests/fixtures/recordings/<platform>/replay_equality.json`` was written by
``tests/fixtures/make_replay_equality.py`` (its docstring says what it records): episodes of
the ``straight`` planner on dyn4x4, ped6, agents8, static16, long_routes and hall_crowd as
the evaluation harness runs them, and robots on seeded random commands through the crowds
of the same families, step by step. Each case here replays one of them and compares every
stored metric (timings excepted) exactly and the digests of the trajectories, the agents,
the laser, the costmap and the collision checks. A speed-up of the simulator, the crowd
models, the sensing or the harness must leave all of them unchanged.

Float digests depend on the machine's floating point and numpy's SIMD dispatch, so every
platform has its own recordings (``tests/fixtures/fixture_platform.py``); the cases compare
with this platform's and skip, saying how to record one, on a platform without recordings.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIXTURES))
import fixture_platform as fp  # noqa: E402
import make_replay_equality as rec  # noqa: E402

EPISODES = [(p, f, s) for p, f, seeds in rec.EPISODES for s in seeds]
"""(planner, family, seed) of every recorded episode, in the recording's order."""


def _recorded_episodes() -> dict[tuple[str, str, int], dict[str, Any]]:
    """This platform's recorded episodes by (planner, family, seed)."""
    return {
        (e["planner"], e["family"], e["seed"]): e
        for e in fp.require_recording(rec.NAME)["episodes"]
    }


def _recorded_drives() -> dict[tuple[str, int, int, int], dict[str, Any]]:
    """This platform's recorded drives by (family, seed, steps, command seed)."""
    return {
        (d["family"], d["seed"], d["steps"], d["command_seed"]): d
        for d in fp.require_recording(rec.NAME)["drives"]
    }


def test_the_recording_holds_every_case_of_the_recorder() -> None:
    assert list(_recorded_episodes()) == EPISODES
    assert list(_recorded_drives()) == rec.DRIVES


def _norm(v: Any) -> Any:
    return v if not (isinstance(v, float) and not math.isfinite(v)) else repr(v)


@pytest.mark.parametrize("episode", EPISODES, ids=[f"{p}-{f}-{s}" for p, f, s in EPISODES])
def test_episode_replays_to_stored_metrics(episode: tuple[str, str, int]) -> None:
    case = _recorded_episodes()[episode]
    got = rec.record_episode(*episode)
    assert len(got["robots"]) == len(case["robots"])
    for g, w in zip(got["robots"], case["robots"], strict=True):
        assert g["outcome"] == w["outcome"], f"robot {w['robot']}"
        assert g["metrics"].keys() == w["metrics"].keys()
        for k, v in w["metrics"].items():
            assert _norm(g["metrics"][k]) == v, f"robot {w['robot']} metric {k}"
        assert g["trajectory"] == w["trajectory"], f"robot {w['robot']} trajectory"
        assert g["agents"] == w["agents"], f"robot {w['robot']} agents' trajectories"


@pytest.mark.parametrize("drive", rec.DRIVES, ids=[f"{d[0]}-{d[1]}" for d in rec.DRIVES])
def test_drive_through_crowd_replays_step_by_step(drive: tuple[str, int, int, int]) -> None:
    case = _recorded_drives()[drive]
    got = rec.record_drive(*drive)
    assert len(got["rec"]) == len(case["rec"])
    for step, (g, w) in enumerate(zip(got["rec"], case["rec"], strict=True)):
        for name, a, b in zip(rec.DRIVE_FIELDS, g, w, strict=True):
            assert a == b, f"step {step}: {name} differs"


# -- the recordings: one per fixture on every recorded platform ------------------------------

KNOWN_PLATFORMS = ("x86_64-avx512_skx-numpy2.4.6", "x86_64-avx2-numpy2.4.6")


@pytest.mark.parametrize("tag", KNOWN_PLATFORMS)
def test_every_known_platform_has_every_recording_of_its_own(tag: str) -> None:
    # neither of the two platforms CI runs on may skip an equality test
    assert tag in fp.recorded_platforms()
    for name in fp.FIXTURES:
        path = fp.RECORDINGS / tag / f"{name}.json"
        assert path.is_file(), path
        assert fp.platform_tag(json.loads(path.read_text())["platform"]) == tag, path


def test_a_platform_without_recordings_skips_with_how_to_record_there() -> None:
    pid = {**fp.platform_id(), "numpy": "0.0.0"}
    data, why = fp.load_recording("env_equivalence", pid)
    assert data is None
    assert f"{fp.platform_tag(pid)}" in why  # the platform it lacks
    assert "python tests/fixtures/make_env_equivalence.py" in why  # how to record there
    assert f"tests/fixtures/recordings/{fp.platform_tag(pid)}/env_equivalence.json" in why


def test_this_platform_tag_is_the_folder_of_its_recordings() -> None:
    pid = {"numpy": "2.4.6", "machine": "x86_64", "avx512f": False, "avx512_skx": False}
    assert fp.platform_tag({**pid, "avx2": True}) == "x86_64-avx2-numpy2.4.6"
    assert fp.platform_tag({**pid, "avx2": False}) == "x86_64-baseline-numpy2.4.6"
    skx = {**pid, "avx512f": True, "avx512_skx": True, "avx2": True}
    assert fp.platform_tag(skx) == "x86_64-avx512_skx-numpy2.4.6"
    assert fp.recording_path("replay_equality").parent.name == fp.platform_tag()
