"""``navkit train ppo|psd|sac --init-from``: starting a run from another policy's weights."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from navkit.learned import velocity_train as vt
from navkit.learned.velocity_planners import save_checkpoint_folder

from navkit.config import ConfigError


def _model(algo: str, **network: Any) -> tuple[Any, vt.VelocityTrainConfig, Any]:
    cfg = dataclasses.replace(vt.load_config("quick", algo), n_envs=1, vec_env="dummy")
    if network:
        cfg = dataclasses.replace(cfg, network=dataclasses.replace(cfg.network, **network))
    env = vt.make_vec_env(cfg, 0)
    return vt.build_model(cfg, env, 0, None), cfg, env


@pytest.fixture(scope="module")
def ppo_source(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    model, cfg, env = _model("ppo")
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():  # move the weights away from the initialisation
        for p in model.policy.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=gen))
    folder = tmp_path_factory.mktemp("ppo_src")
    save_checkpoint_folder(model, "ppo", cfg.env, folder, env_steps=123, wall_s=4.5)
    env.close()
    return folder, model


def test_psd_from_ppo_computes_the_ppo_policy_whatever_the_pedestrian_map(
    ppo_source: tuple[Path, Any],
) -> None:
    folder, ppo = ppo_source
    psd, cfg, env = _model("psd")
    rec = vt.init_from_checkpoint(psd, cfg, folder)
    assert rec["source_algo"] == "ppo" and rec["source_env_steps"] == 123
    rng = np.random.default_rng(0)
    obs = env.reset()
    obs["costmap"] = rng.integers(0, 256, obs["costmap"].shape, dtype=np.uint8)
    ppo_obs = {**obs, "costmap": obs["costmap"][:, :3]}
    a_ppo = ppo.predict(ppo_obs, deterministic=True)[0]
    a_psd = psd.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(a_psd, a_ppo, atol=1e-6)
    with torch.no_grad():
        t_ppo = ppo.policy.obs_to_tensor(ppo_obs)[0]
        t_psd = psd.policy.obs_to_tensor(obs)[0]
        np.testing.assert_allclose(
            psd.policy.predict_values(t_psd), ppo.policy.predict_values(t_ppo), atol=1e-5
        )
    # the action must not be the trivial one, or the comparison proves nothing
    assert np.abs(a_ppo).max() > 1e-3
    env.close()


def test_init_from_refuses_other_networks_algos_and_folders(
    ppo_source: tuple[Path, Any], tmp_path: Path
) -> None:
    folder, _ = ppo_source
    psd, cfg, env = _model("psd", channels=(4, 16, 32))
    with pytest.raises(ConfigError, match=r"conv1.weight.*network config differs"):
        vt.init_from_checkpoint(psd, cfg, folder)
    env.close()
    with pytest.raises(ConfigError, match="not a checkpoint folder"):
        vt.init_from_checkpoint(psd, cfg, tmp_path)
    sac, sac_cfg, env = _model("sac")
    with pytest.raises(ConfigError, match="'ppo' policy; sac can start from sac"):
        vt.init_from_checkpoint(sac, sac_cfg, folder)
    env.close()
    # a PSD source cannot start a PPO run (PPO has no pedestrian channels)
    rec = json.loads((folder / "env_config.json").read_text())
    psd_folder = tmp_path / "psd_src"
    psd_folder.mkdir()
    (psd_folder / "model.zip").write_bytes((folder / "model.zip").read_bytes())
    (psd_folder / "env_config.json").write_text(json.dumps({**rec, "algo": "psd"}))
    ppo, ppo_cfg, env = _model("ppo")
    with pytest.raises(ConfigError, match="'psd' policy; ppo can start from ppo"):
        vt.init_from_checkpoint(ppo, ppo_cfg, psd_folder)
    # a source trained with another steering range maps the actions differently
    narrow = {**rec, "env": {**rec["env"], "max_steer": 0.5}}
    (psd_folder / "env_config.json").write_text(json.dumps(narrow))
    with pytest.raises(ConfigError, match=r"env.max_steer = 0.5"):
        vt.init_from_checkpoint(ppo, ppo_cfg, _with_algo(psd_folder, "ppo"))
    # another speed limit is allowed (speed action and observation are fractions of it)
    slow = {**rec, "env": {**rec["env"], "max_speed": 0.2}}
    (psd_folder / "env_config.json").write_text(json.dumps(slow))
    assert vt.check_init_source(ppo_cfg, _with_algo(psd_folder, "ppo"))["env"]["max_speed"] == 0.2
    env.close()


def test_sac_from_sac_computes_the_source_policy_and_keeps_its_entropy_coefficient(
    tmp_path: Path,
) -> None:
    src, cfg, env = _model("sac")
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for p in src.policy.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=gen))
        src.log_ent_coef.fill_(float(np.log(0.004)))
    save_checkpoint_folder(src, "sac", cfg.env, tmp_path, env_steps=77, wall_s=1.0)
    new, _, env2 = _model("sac")
    assert abs(float(new.log_ent_coef.detach().exp()) - 0.004) > 0.1  # a fresh "auto" starts at 1
    rec = vt.init_from_checkpoint(new, cfg, tmp_path)
    assert rec["source_algo"] == "sac" and rec["source_env_steps"] == 77
    obs = env.reset()
    a_src = src.predict(obs, deterministic=True)[0]
    np.testing.assert_allclose(new.predict(obs, deterministic=True)[0], a_src, atol=1e-6)
    assert np.abs(a_src).max() > 1e-3
    with torch.no_grad():
        t = new.policy.obs_to_tensor(obs)[0]
        a = torch.as_tensor(a_src, dtype=torch.float32)
        for q_new, q_src in zip(
            new.critic_target(t, a),
            src.critic_target(src.policy.obs_to_tensor(obs)[0], a),
            strict=True,
        ):
            np.testing.assert_allclose(q_new.numpy(), q_src.numpy(), atol=1e-5)
    assert float(new.log_ent_coef.detach().exp()) == pytest.approx(0.004, rel=1e-5)
    env.close()
    env2.close()


def _with_algo(folder: Path, algo: str) -> Path:
    rec = json.loads((folder / "env_config.json").read_text())
    (folder / "env_config.json").write_text(json.dumps({**rec, "algo": algo}))
    return folder
