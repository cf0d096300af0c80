"""Same seeds, same numbers: fixed episodes replay to the stored metrics, bit for bit.

The fixture ``tests/fixtures/replay_equality.json`` was written by
``tests/fixtures/make_replay_equality.py`` (its docstring says what it records): episodes of
the ``straight`` planner on dyn4x4, ped6, agents8, static16, long_routes and hall_crowd as
the evaluation harness runs them, and robots on seeded random commands through the crowds
of the same families, step by step. Each case here replays one of them and compares every
stored metric (timings excepted) exactly and the digests of the trajectories, the agents,
the laser, the costmap and the collision checks. A speed-up of the simulator, the crowd
models, the sensing or the harness must leave all of them unchanged.

Float digests depend on the machine's floating point and numpy's SIMD dispatch; the fixture
names the platform that made it, and on another platform the cases are skipped (re-run the
script there on a commit known to be right to compare on it).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).parent / "fixtures"
_spec = importlib.util.spec_from_file_location(
    "make_replay_equality", HERE / "make_replay_equality.py"
)
assert _spec is not None and _spec.loader is not None
rec = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(rec)

FIXTURE: dict[str, Any] = json.loads(rec.FIXTURE.read_text())


def _same_platform() -> None:
    here = rec.platform_id()
    if here != FIXTURE["platform"]:
        pytest.skip(f"fixture made on {FIXTURE['platform']}, this platform is {here}")


def _norm(v: Any) -> Any:
    return v if not (isinstance(v, float) and not math.isfinite(v)) else repr(v)


@pytest.mark.parametrize(
    "case",
    FIXTURE["episodes"],
    ids=[f"{e['planner']}-{e['family']}-{e['seed']}" for e in FIXTURE["episodes"]],
)
def test_episode_replays_to_stored_metrics(case: dict[str, Any]) -> None:
    _same_platform()
    got = rec.record_episode(case["planner"], case["family"], case["seed"])
    assert len(got["robots"]) == len(case["robots"])
    for g, w in zip(got["robots"], case["robots"], strict=True):
        assert g["outcome"] == w["outcome"], f"robot {w['robot']}"
        assert g["metrics"].keys() == w["metrics"].keys()
        for k, v in w["metrics"].items():
            assert _norm(g["metrics"][k]) == v, f"robot {w['robot']} metric {k}"
        assert g["trajectory"] == w["trajectory"], f"robot {w['robot']} trajectory"
        assert g["agents"] == w["agents"], f"robot {w['robot']} agents' trajectories"


@pytest.mark.parametrize(
    "case",
    FIXTURE["drives"],
    ids=[f"{d['family']}-{d['seed']}" for d in FIXTURE["drives"]],
)
def test_drive_through_crowd_replays_step_by_step(case: dict[str, Any]) -> None:
    _same_platform()
    got = rec.record_drive(case["family"], case["seed"], case["steps"], case["command_seed"])
    assert len(got["rec"]) == len(case["rec"])
    for step, (g, w) in enumerate(zip(got["rec"], case["rec"], strict=True)):
        for name, a, b in zip(rec.DRIVE_FIELDS, g, w, strict=True):
            assert a == b, f"step {step}: {name} differs"
