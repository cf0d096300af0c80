"""``python -m navkit.learned.model_card --ship``: what the PathRL card says about its model."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from navkit.learned import pathrl_planner
from navkit.learned.model_card import ship
from navkit.learned.pathrl_env import PathRLEnvConfig

from navkit.config import to_mapping

RESULTS = {
    "static16": {
        **dict.fromkeys(["SUCC", "CUR", "LEN", "TIME", "delta_theta", "collision", "timeout"], 0.5),
        "episodes": 200.0,
    }
}


def _run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "config.yaml").write_text(
        yaml.safe_dump({"env": to_mapping(PathRLEnvConfig()), "seed": 3}, sort_keys=False)
    )
    (run / "checkpoint" / "model.zip").write_bytes(b"final")
    (run / "checkpoint" / "state.json").write_text(
        json.dumps({"num_timesteps": 9000, "n_updates": 4000, "wall_time": 600.0})
    )
    return run


@pytest.mark.parametrize("snapshot", [False, True])
def test_card_reports_the_shipped_models_own_training_state(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, snapshot: bool
) -> None:
    monkeypatch.setattr(pathrl_planner, "CHECKPOINT_DIR", tmp_path / "ckpts")
    run = _run(tmp_path)
    model = run / "checkpoint" / "model.zip"
    if snapshot:  # a copy taken during training, with the state of that moment beside it
        snap = tmp_path / "snap"
        snap.mkdir()
        (snap / "model.zip").write_bytes(b"snapshot")
        (snap / "state.json").write_text(
            json.dumps({"num_timesteps": 1234, "n_updates": 567, "wall_time": 89.0})
        )
        model = snap / "model.zip"
    else:  # the run's final model, with the end state beside it (``<out>/final``)
        final = run / "final"
        final.mkdir()
        (final / "model.zip").write_bytes(b"final")
        (final / "state.json").write_text((run / "checkpoint" / "state.json").read_text())
        model = final / "model.zip"
    dst = ship(run, model, "x", "navkit train pathrl --seed 3", RESULTS)
    card = (tmp_path / "ckpts" / "x.md").read_text()
    assert dst.read_bytes() == model.read_bytes()
    if snapshot:
        assert "1234 env steps (options), 567 gradient steps, 89 s wall time" in card
        assert "a snapshot" in card and "went on to 9000 env steps, 600 s" in card
    else:
        assert "9000 env steps (options), 4000 gradient steps, 600 s wall time" in card
        assert "a snapshot" not in card
    meta = json.loads((tmp_path / "ckpts" / "x.json").read_text())
    assert meta["training"]["command"] == "navkit train pathrl --seed 3"
