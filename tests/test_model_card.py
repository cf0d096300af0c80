"""Model cards: what a card says comes from the model's metadata and its card record."""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from navkit.learned import model_card
from navkit.learned.model_store import (
    CARD_FILE,
    CARD_RECORD_FILE,
    STORE_ROOT,
    CheckpointError,
    read_metadata,
    save_model,
    seed_of_model,
    shipped_models,
)

RESULTS = {
    "static16": {"n": 200, "succ": 0.9, "succ_low": 0.85, "succ_high": 0.93, "cur": 0.5},
    "dyn4x4": {"n": 200, "succ": 0.615, "collision": 0.3, "len": 6.5, "dtheta": 0.01},
}


class _Env(gym.Env):
    observation_space = gym.spaces.Dict(
        {
            "costmap": gym.spaces.Box(0, 255, (3, 40, 40), np.uint8),
            "goal": gym.spaces.Box(-1, 1, (11,), np.float32),
        }
    )
    action_space = gym.spaces.Box(-1, 1, (2,), np.float32)


def _trained(tmp_path: Path, algo: str = "psd") -> Path:
    from stable_baselines3 import PPO

    model = PPO("MultiInputPolicy", _Env(), n_steps=8, batch_size=8, device="cpu")
    return save_model(
        tmp_path / "run" / "final",
        model,
        algorithm=algo,
        env={"max_speed": 0.6, "pedestrian_map": True},
        command="navkit train psd --config default --seed 7",
        config={"seed": 7},
        seed=7,
        env_steps=123_456,
        wall_time_s=600.0,
        training={"gradient_steps": 789},
    )


def test_shipping_a_run_writes_a_card_from_its_own_records(tmp_path: Path) -> None:
    source = _trained(tmp_path)
    root = tmp_path / "store"
    dst = model_card.ship(
        source,
        "psd/my-model",
        RESULTS,
        "navkit train psd --config my-model",
        summary="A PSD model.",
        root=root,
    )
    assert dst == root / "psd" / "my-model"
    assert (dst / "model.zip").read_bytes() == (source / "model.zip").read_bytes()
    card = (dst / CARD_FILE).read_text()
    assert card.startswith("# `psd/my-model`: PSD velocity baseline")
    assert "`psd:checkpoint=my-model`" in card
    assert "navkit train psd --config my-model\n" in card  # the from-scratch command
    assert "`navkit train psd --config default --seed 7`" in card  # the command as run
    assert "Seed 7; 123,456 env steps; 600 s (10 min) of training" in card
    assert "Gradient steps: 789." in card
    assert "| static16 | 200 | 0.900 [0.850, 0.930] | n/a | 0.500 |" in card
    assert "| dyn4x4 | 200 | 0.615 | 0.300 |" in card  # no interval recorded: value only
    assert "dyn4x4: paper 0.911, ours 0.615" in card  # Table I's PSD
    assert "--families static16 dyn4x4 --episodes 200" in card
    # re-rendering from the folder gives the same card; the hash files are untouched
    meta_before = (dst / "metadata.json").read_bytes()
    assert model_card.render_folder(dst).read_text() == card
    assert (dst / "metadata.json").read_bytes() == meta_before
    with pytest.raises(CheckpointError, match="holds a 'psd' model, not one for 'ppo/x'"):
        model_card.ship(source, "ppo/x", RESULTS, "navkit train ppo", root=root)


@pytest.mark.parametrize("name", shipped_models())
def test_every_shipped_card_is_rendered_from_its_records_and_names_its_command(
    name: str,
) -> None:
    folder = STORE_ROOT / name
    meta = read_metadata(folder, name)
    record = json.loads((folder / CARD_RECORD_FILE).read_text())
    card = (folder / CARD_FILE).read_text()
    assert card == model_card.render(name, meta, record)  # not edited by hand, not stale
    seed0, seed = seed_of_model(name)
    algo, _, short = seed0.partition("/")
    assert meta.algorithm == algo and (seed == 0 or meta.seed == seed)
    seed_arg = rf" --seed {meta.seed}" if seed else rf"( --seed {meta.seed})?"
    command = rf"navkit train {algo} --config {re.escape(short)}{seed_arg}"
    assert re.search(rf"```bash\n{command}\n```", card)
    assert meta.seed is not None and meta.env_steps and meta.wall_time_s and meta.command
    assert f"{meta.env_steps:,} env steps" in card
    results = record["evaluations"][0]["results"]
    assert all(0.0 <= r["succ_low"] <= r["succ"] <= r["succ_high"] <= 1.0 for r in results.values())


def test_planner_spec_of_a_name() -> None:
    assert model_card.planner_spec("pathrl/default") == "pathrl"
    assert model_card.planner_spec("ppo/max-speed-0.2") == "ppo:checkpoint=max-speed-0.2"


def test_a_new_evaluation_becomes_the_cards_main_table(tmp_path: Path) -> None:
    root = tmp_path / "store"
    source = _trained(tmp_path)
    dst = model_card.ship(source, "psd/my-model", RESULTS, "navkit train psd", root=root)
    fresh = {"static16": {"n": 20, "succ": 0.5, "succ_low": 0.3, "succ_high": 0.7}}
    model_card.record_evaluation("psd/my-model", "Deployment", fresh, "cmd 1", root=root)
    record = json.loads((dst / CARD_RECORD_FILE).read_text())
    assert [b["title"] for b in record["evaluations"]] == ["Deployment", "Test seeds"]
    assert "paper 0.911, ours n/a" in (dst / CARD_FILE).read_text()  # dyn4x4 not in the main
    more = {"dyn4x4": {"n": 10, "succ": 1.0, "succ_low": 0.7, "succ_high": 1.0}}
    model_card.record_evaluation("psd/my-model", "Deployment", more, "cmd 2", root=root)
    block = json.loads((dst / CARD_RECORD_FILE).read_text())["evaluations"][0]
    assert block["command"] == "cmd 1\ncmd 2" and sorted(block["results"]) == ["dyn4x4", "static16"]
    assert "dyn4x4: paper 0.911, ours 1.000" in (dst / CARD_FILE).read_text()
