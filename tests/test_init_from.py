"""Where a PathRL run may start from: a shipped model, a model folder, a run folder."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest
from navkit.learned import model_store
from navkit.learned import trainer as tr

from navkit.config import ConfigError


def _cfg(name: str) -> tr.TrainConfig:
    return tr.load_plan(name, "pathrl")[-1].config


def test_a_shipped_name_and_a_run_folder_resolve_to_model_folders(tmp_path: Path) -> None:
    shipped = model_store.STORE_ROOT / "pathrl" / "default"
    cfg = _cfg("default")
    assert tr.init_source("default", cfg) == shipped
    assert tr.init_source("pathrl/default", cfg) == shipped
    run = tmp_path / "run"
    shutil.copytree(shipped, run / "checkpoint")
    assert tr.init_source(run, cfg) == run / "checkpoint"  # no final/ yet: the checkpoint
    shutil.copytree(shipped, run / "final")
    assert tr.init_source(run, cfg) == run / "final"


def test_a_model_without_metadata_or_an_empty_folder_is_refused(tmp_path: Path) -> None:
    bare = tmp_path / "m" / "model.zip"
    bare.parent.mkdir()
    shutil.copyfile(model_store.STORE_ROOT / "pathrl" / "default" / "model.zip", bare)
    with pytest.raises(ConfigError, match=r"no metadata file .*metadata\.json"):
        tr.init_source(bare, _cfg("default"))
    (tmp_path / "run").mkdir()
    with pytest.raises(ConfigError, match=r"directory without model\.zip"):
        tr.init_source(tmp_path / "run", _cfg("default"))


def test_a_run_must_keep_the_policys_action_map_and_frames() -> None:
    cfg = _cfg("second-difference")  # the shipped default is steering-relative
    with pytest.raises(ConfigError, match=r"action_map = 'steering_relative'.*'second_difference'"):
        tr.init_source("default", cfg)
    sensor = dataclasses.replace(
        _cfg("default"), env=dataclasses.replace(_cfg("default").env, frames="sensor")
    )
    with pytest.raises(ConfigError, match=r"env.frames = 'path'"):
        tr.init_source("default", sensor)
    # the follower and the reward may change (a fine-tune under another follower)
    assert tr.init_source("steering-relative", _cfg("steering-relative-tuned")).name == (
        "steering-relative"
    )
