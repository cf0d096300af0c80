"""Where a PathRL fine-tune may start: a run folder or a model with its sidecar (fast checks;
the end-to-end fine-tunes are in the slow tests/test_pathrl_train.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from navkit.config import ConfigError


def test_a_shipped_name_is_a_model_only_source() -> None:
    from navkit.learned.pathrl_planner import DEFAULT_CHECKPOINT
    from navkit.learned.train import _init_source

    model, replay, env, state = _init_source(Path("default"))
    assert model == DEFAULT_CHECKPOINT and replay is None
    assert env["action_map"] == "steering_relative"
    # the counters continue from the model's own; the first evaluation is one period away
    assert state["num_timesteps"] == state["last_eval_steps"] > 0
    assert "tracker" not in state  # the fine-tune's curriculum starts at its first stage


def test_a_model_without_its_sidecar_or_a_run_without_a_checkpoint_is_refused(
    tmp_path: Path,
) -> None:
    from navkit.learned.pathrl_planner import DEFAULT_CHECKPOINT
    from navkit.learned.train import _init_source

    bare = tmp_path / "m.zip"
    shutil.copyfile(DEFAULT_CHECKPOINT, bare)
    with pytest.raises(ConfigError, match=r"m\.json"):
        _init_source(bare)
    (tmp_path / "run").mkdir()
    with pytest.raises(ConfigError, match="no complete checkpoint"):
        _init_source(tmp_path / "run")


def test_a_fine_tune_must_keep_the_action_map(tmp_path: Path) -> None:
    from navkit.learned.train import _copy_init_checkpoint, load_config

    cfg = load_config("default")  # second-difference map; the shipped default is relative
    with pytest.raises(ConfigError, match=r"action_map = 'steering_relative'.*'second_difference'"):
        _copy_init_checkpoint(Path("default"), cfg, tmp_path / "ck", tmp_path)
    assert not (tmp_path / "ck").exists()  # nothing written before the check
    ok = load_config("relative_la45")
    _copy_init_checkpoint(Path("default"), ok, tmp_path / "ck", tmp_path)
    assert json.loads((tmp_path / "init_from.json").read_text())["replay_buffer"] is False
    assert (tmp_path / "ck" / "model.zip").exists()
    meta = json.loads((tmp_path / "ck" / "model.json").read_text())
    assert meta["env"]["follower"] == ok.env.follower
