"""End-to-end PathRL training with the quick config (slow: a few minutes)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow


def test_quick_training_end_to_end_and_resume(tmp_path: Path) -> None:
    from navkit.learned.pathrl_planner import PathRLPlanner, metadata_path
    from navkit.learned.train import load_config, train

    from navkit.config import to_mapping
    from navkit.scenarios import make_scenario
    from navkit.sim import run_episode

    out = tmp_path / "run"
    cfg = load_config("quick")
    final = train(cfg, seed=0, out_dir=out)
    assert final.exists()
    ck = out / "checkpoint"
    assert (ck / "model.zip").exists() and (ck / "replay_buffer.pkl").exists()
    state = json.loads((ck / "state.json").read_text())
    assert state["num_timesteps"] >= cfg.run.total_env_steps
    assert state["n_updates"] > 0
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    assert (out / "evals.json").exists() and (out / "best" / "model.zip").exists()

    # Resume: a longer run continues from the checkpoint instead of starting over.
    data = to_mapping(cfg)
    data["run"]["total_env_steps"] = cfg.run.total_env_steps + 400
    train(data, seed=0, out_dir=out)
    state2 = json.loads((ck / "state.json").read_text())
    assert state2["num_timesteps"] >= cfg.run.total_env_steps + 400
    assert state2["n_updates"] > state["n_updates"]
    assert state2["wall_time"] > state["wall_time"]

    # A fine-tuning run starts from that checkpoint under another config and continues it.
    tuned = tmp_path / "tuned"
    data2 = to_mapping(cfg)
    data2["env"]["steer_change_penalty"] = 50.0
    data2["run"]["total_env_steps"] = state2["num_timesteps"] + 300
    train(data2, seed=0, out_dir=tuned, init_from=out)
    rec = json.loads((tuned / "init_from.json").read_text())
    assert rec["num_timesteps"] == state2["num_timesteps"]
    state3 = json.loads((tuned / "checkpoint" / "state.json").read_text())
    assert state3["num_timesteps"] >= state2["num_timesteps"] + 300
    assert state3["n_updates"] > state2["n_updates"]

    # A model-only fine-tune (a .zip with its sidecar, as shipped): fresh buffer and
    # curriculum, another follower; it collects learning_starts transitions, then updates.
    zipped = tmp_path / "zipped"
    data3 = to_mapping(cfg)
    data3["env"]["follower"] = "pure_pursuit:lookahead_min=0.3"
    data3["run"]["total_env_steps"] = state2["num_timesteps"] + 500
    train(data3, seed=0, out_dir=zipped, init_from=ck / "model.zip")
    rec = json.loads((zipped / "init_from.json").read_text())
    assert rec["replay_buffer"] is False and rec["num_timesteps"] == state2["num_timesteps"]
    state4 = json.loads((zipped / "checkpoint" / "state.json").read_text())
    assert state4["num_timesteps"] >= state2["num_timesteps"] + 500
    assert 0 < state4["n_updates"] - state2["n_updates"] <= 500 - cfg.sac.learning_starts + 2
    meta = json.loads((zipped / "checkpoint" / "model.json").read_text())
    assert meta["env"]["follower"] == "pure_pursuit:lookahead_min=0.3"
    tuned_planner = PathRLPlanner(checkpoint=str(zipped / "checkpoint" / "model.zip"))
    assert tuned_planner.preferred_follower == "pure_pursuit:lookahead_min=0.3"

    # Every saved model carries its env config; the trained model drives the planner.
    assert metadata_path(final).exists() and (ck / "model.json").exists()
    assert (out / "best" / "model.json").exists()
    planner = PathRLPlanner(checkpoint=str(final))
    ep = run_episode(make_scenario("static4", 0), planner, seed=0, max_steps=50)[0]
    assert len(ep.plans) >= 2
