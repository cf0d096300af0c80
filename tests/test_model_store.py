"""The one checkpoint layout: names, the resolver, the metadata, the hash, the refusals."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from navkit.learned.model_store import (
    METADATA_FILE,
    STORE_ROOT,
    CheckpointError,
    CheckpointMismatchError,
    ModelMetadata,
    checkpoint_hash,
    load_checkpoint,
    model_folder,
    resolve_checkpoint,
    save_model,
    shipped_models,
)

from navkit.config import ConfigError


class _Env(gym.Env):
    observation_space = gym.spaces.Dict({"goal": gym.spaces.Box(-1, 1, (5,), np.float32)})
    action_space = gym.spaces.Box(-1, 1, (2,), np.float32)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from stable_baselines3 import SAC

    model = SAC("MultiInputPolicy", _Env(), buffer_size=10, device="cpu")
    return save_model(
        tmp_path_factory.mktemp("m") / "final",
        model,
        algorithm="sac",
        env={"max_speed": 0.6},
        command="navkit train sac --config quick",
        config={"run": {"seed": 3}},
        seed=3,
        env_steps=10,
        wall_time_s=1.5,
        training={"gradient_steps": 4},
        git_commit="abc",
    )


def test_names_resolve_to_the_shipped_folders() -> None:
    weights = STORE_ROOT / "pathrl" / "sensor-frames" / "model.zip"
    assert resolve_checkpoint("", "pathrl") == STORE_ROOT / "pathrl" / "default" / "model.zip"
    assert resolve_checkpoint("sensor-frames", "pathrl") == weights
    assert resolve_checkpoint("pathrl/sensor-frames", "pathrl") == weights
    assert resolve_checkpoint("pathrl/sensor-frames") == weights
    assert resolve_checkpoint("sensor_frames", "pathrl") == weights  # the report's option value
    assert (
        resolve_checkpoint("speed02", "sac") == STORE_ROOT / "sac" / "max-speed-0.2" / "model.zip"
    )
    assert resolve_checkpoint("runs/x/model.zip", "pathrl") == Path("runs/x/model.zip")
    assert resolve_checkpoint(str(STORE_ROOT / "ppo" / "default")) == (
        STORE_ROOT / "ppo" / "default" / "model.zip"
    )  # a folder: its weights
    assert all(model_folder(n).is_dir() for n in shipped_models())
    with pytest.raises(ConfigError, match="model name 'ppo/Bad_Name'"):
        model_folder("ppo/Bad_Name")


def test_a_saved_model_loads_with_its_metadata(tiny: Path) -> None:
    ck = load_checkpoint(str(tiny), "sac")
    meta = ck.metadata
    assert ck.weights == tiny / "model.zip"
    assert (meta.algorithm, meta.model_class, meta.seed, meta.env_steps) == ("sac", "SAC", 3, 10)
    assert meta.layout == {"observation": {"goal": [5]}, "action": [2]}
    assert meta.command == "navkit train sac --config quick" and meta.git_commit == "abc"
    assert meta.config_hash is not None and len(meta.config_hash) == 16
    assert meta.training == {"gradient_steps": 4}
    assert ModelMetadata.from_mapping(meta.to_mapping()) == meta  # JSON round trip


def test_the_hash_covers_weights_and_metadata_not_the_card(tiny: Path, tmp_path: Path) -> None:
    copy = tmp_path / "m"
    shutil.copytree(tiny, copy)
    h = checkpoint_hash(copy / "model.zip")
    assert h == checkpoint_hash(tiny / "model.zip") and len(h) == 16
    (copy / "card.json").write_text("{}")
    (copy / "MODEL_CARD.md").write_text("# card")
    assert checkpoint_hash(copy / "model.zip") == h
    meta = json.loads((copy / METADATA_FILE).read_text())
    (copy / METADATA_FILE).write_text(json.dumps({**meta, "seed": 4}))
    assert checkpoint_hash(copy / "model.zip") != h


def test_metadata_refuses_unknown_keys_and_algorithms(tiny: Path, tmp_path: Path) -> None:
    meta = json.loads((tiny / METADATA_FILE).read_text())
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['comand'\]"):
        ModelMetadata.from_mapping({**meta, "comand": "x"})
    with pytest.raises(ConfigError, match="'dqn' is not one of"):
        ModelMetadata.from_mapping({**meta, "algorithm": "dqn"})
    copy = tmp_path / "m"
    shutil.copytree(tiny, copy)
    (copy / METADATA_FILE).write_text(json.dumps({**meta, "layout": {"observation": {}}}))
    with pytest.raises(CheckpointError, match=str(copy / METADATA_FILE)):
        load_checkpoint(str(copy), "sac")


def test_a_checkpoint_of_another_algorithm_or_layout_is_a_mismatch(
    tiny: Path, tmp_path: Path
) -> None:
    with pytest.raises(CheckpointMismatchError, match="was trained as 'sac', not 'ppo'"):
        load_checkpoint(str(tiny), "ppo")
    copy = tmp_path / "m"
    shutil.copytree(tiny, copy)
    meta = json.loads((copy / METADATA_FILE).read_text())
    meta["layout"]["observation"]["goal"] = [7]
    (copy / METADATA_FILE).write_text(json.dumps(meta))
    with pytest.raises(CheckpointMismatchError, match=r"has observation \{'goal': \[5\]\}"):
        load_checkpoint(str(copy), "sac")
    with pytest.raises(CheckpointError, match=r"'nonexistent' does not exist.*pathrl/default"):
        load_checkpoint("nonexistent", "pathrl")


PATHRL_SD = {"observe_steering": False, "action_map": "second_difference"}
"""A PathRL env config without the steering in its goal vector (9 numbers, not 12)."""


@pytest.mark.parametrize(
    ("algo", "change", "built"),
    [
        ("pathrl", PATHRL_SD, r"builds observation \{'costmap': \[3, 84, 84\], 'goal': \[9\]\}"),
        ("ppo", {"pedestrian_map": True}, r"builds observation \{'costmap': \[6, 84, 84\]"),
    ],
)
def test_planners_refuse_an_env_config_that_builds_another_layout(
    tmp_path: Path, algo: str, change: dict[str, object], built: str
) -> None:
    from navkit.evaluation.provenance import collect_provenance

    from navkit.registry import make_planner

    copy = tmp_path / "m"
    shutil.copytree(model_folder(f"{algo}/default"), copy)
    planner = make_planner(f"{algo}:checkpoint={copy}")
    assert collect_provenance(planner, None).checkpoint_hash == checkpoint_hash(
        copy / "model.zip"
    )  # the store key of its episodes is the model's hash
    meta = json.loads((copy / METADATA_FILE).read_text())
    meta["env"].update(change)  # weights and their recorded layout unchanged
    (copy / METADATA_FILE).write_text(json.dumps(meta))
    cls = type(planner)
    with pytest.raises(CheckpointMismatchError, match=built):
        cls(checkpoint=str(copy))


def test_the_default_pathrl_planner_takes_its_settings_from_its_metadata() -> None:
    from navkit.learned.pathrl_planner import DEFAULT_CHECKPOINT, PathRLPlanner

    p = PathRLPlanner()
    meta = load_checkpoint("", "pathrl").metadata
    assert p.checkpoint == DEFAULT_CHECKPOINT == STORE_ROOT / "pathrl" / "default" / "model.zip"
    assert (p.speed, p.safety) == (meta.env["speed"], meta.env["safety_distance"]) == (0.6, 0.1)
    assert p.preferred_follower == meta.follower or meta.env["follower"]
