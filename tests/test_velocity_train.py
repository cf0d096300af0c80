"""End-to-end training of the velocity baselines with the quick configs (slow: minutes)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from navkit.learned.velocity_train import load_config, train

pytestmark = pytest.mark.slow


def _events(out: Path) -> list[dict[str, object]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("algo", ["ppo", "sac", "psd"])
def test_quick_config_trains_end_to_end_and_runs_as_planner(algo: str, tmp_path: Path) -> None:
    from navkit.learned.velocity_planners import PLANNERS

    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    cfg = load_config("quick", algo)
    out = train(algo, cfg, seed=0, out_dir=tmp_path / algo, progress=False)
    rec = json.loads((out / "env_config.json").read_text())
    assert rec["algo"] == algo and rec["env_steps"] >= cfg.total_steps
    assert rec["layout"]["costmap"][0] == (6 if algo == "psd" else 3)
    assert rec["gradient_steps"] > 0
    ev = _events(out)
    # The quick curriculum promotes on its step limit; evaluations were logged.
    promos = [e["promotion"] for e in ev if "promotion" in e]
    assert promos and promos[0]["rule"] in ("max_env_steps", "success")
    assert any("eval" in e for e in ev)
    assert (out / "checkpoint" / "state.json").exists()
    assert any((out / "tb").rglob("events.out.tfevents*"))
    if algo == "sac":
        assert (out / "checkpoint" / "replay.pkl").exists()
    planner = PLANNERS[algo](checkpoint=str(out))
    fam = "dyn4x4" if algo == "psd" else "static16"
    ep = run_episode(make_scenario(fam, 1), planner, max_steps=30, record_scene=False)[0]
    assert len(ep.commands) > 0 and ep.error is None


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_killed_run_resumes_from_checkpoint(algo: str, tmp_path: Path) -> None:
    cfg = load_config("quick", algo)
    half = cfg.total_steps // 2
    first = dataclasses.replace(cfg, total_steps=half, eval_every=0)
    out = train(algo, first, seed=0, out_dir=tmp_path / "run", progress=False)
    s1 = json.loads((out / "checkpoint" / "state.json").read_text())
    assert s1["num_timesteps"] >= half
    second = dataclasses.replace(cfg, eval_every=0)
    train(algo, second, seed=0, out_dir=tmp_path / "run", progress=False)
    rec = json.loads((out / "env_config.json").read_text())
    s2 = json.loads((out / "checkpoint" / "state.json").read_text())
    # Continued from the first segment's step count (not from 0) up to the new total.
    assert s2["num_timesteps"] >= cfg.total_steps
    assert s2["num_timesteps"] < cfg.total_steps + half
    assert rec["wall_s"] >= s1["elapsed_s"]
    assert s2["curriculum"]["episodes_in_stage"] >= 0
