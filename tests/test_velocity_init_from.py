"""Starting a velocity run from another policy's weights (``navkit.learned.trainer``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from navkit.learned import model_store
from navkit.learned import trainer as tr
from navkit.learned.curriculum import CurriculumTracker

from navkit.config import ConfigError, to_mapping


def _model(algo: str, **network: Any) -> tuple[Any, tr.TrainConfig, Any]:
    cfg = tr.load_plan("quick", algo)[-1].config
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, n_envs=1, vec="dummy"))
    if network:
        cfg = dataclasses.replace(cfg, network=dataclasses.replace(cfg.network, **network))
    env = tr.make_vec_env(cfg, CurriculumTracker(cfg.curriculum), 0)
    return tr.build_model(cfg, env), cfg, env


def _save(model: Any, cfg: tr.TrainConfig, folder: Path, algo: str, env: Any = None) -> Path:
    return model_store.save_model(
        folder,
        model,
        algorithm=algo,
        env=to_mapping(env if env is not None else cfg.env),
        command="test",
        config=None,
        seed=0,
        env_steps=123,
        wall_time_s=4.5,
    )


def _perturb(model: Any, seed: int) -> None:
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():  # move the weights away from the initialisation
        for p in model.policy.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=gen))


@pytest.fixture(scope="module")
def ppo_source(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    model, cfg, env = _model("ppo")
    _perturb(model, 0)
    folder = _save(model, cfg, tmp_path_factory.mktemp("ppo_src"), "ppo")
    env.close()
    return folder, model


def test_psd_from_ppo_computes_the_ppo_policy_whatever_the_pedestrian_map(
    ppo_source: tuple[Path, Any],
) -> None:
    folder, ppo = ppo_source
    psd, cfg, env = _model("psd")
    assert tr.init_source(folder, cfg) == folder
    rec = tr.load_weights(psd, folder)
    assert rec["source_algorithm"] == "ppo" and rec["source_env_steps"] == 123
    rng = np.random.default_rng(0)
    obs = env.reset()
    obs["costmap"] = rng.integers(0, 256, obs["costmap"].shape, dtype=np.uint8)
    ppo_obs = {**obs, "costmap": obs["costmap"][:, :3]}
    a_ppo = ppo.predict(ppo_obs, deterministic=True)[0]
    np.testing.assert_allclose(psd.predict(obs, deterministic=True)[0], a_ppo, atol=1e-6)
    with torch.no_grad():
        t_ppo = ppo.policy.obs_to_tensor(ppo_obs)[0]
        t_psd = psd.policy.obs_to_tensor(obs)[0]
        np.testing.assert_allclose(
            psd.policy.predict_values(t_psd), ppo.policy.predict_values(t_ppo), atol=1e-5
        )
    assert np.abs(a_ppo).max() > 1e-3  # not the trivial action, or the test proves nothing
    env.close()


def test_init_from_refuses_other_networks_algorithms_and_inputs(
    ppo_source: tuple[Path, Any], tmp_path: Path
) -> None:
    folder, ppo = ppo_source
    psd, cfg, env = _model("psd", channels=(4, 16, 32))
    with pytest.raises(ConfigError, match=r"conv1.weight.*network config differs"):
        tr.load_weights(psd, folder)
    env.close()
    with pytest.raises(ConfigError, match="does not exist"):
        tr.init_source(tmp_path / "nothing", cfg)
    _sac, sac_cfg, env = _model("sac")
    with pytest.raises(ConfigError, match="'ppo' policy; sac can start from sac"):
        tr.init_source(folder, sac_cfg)
    env.close()
    ppo_cfg = tr.load_plan("quick", "ppo")[-1].config
    psd_folder = _save(ppo, ppo_cfg, tmp_path / "psd_src", "psd")
    with pytest.raises(ConfigError, match="'psd' policy; ppo can start from ppo"):
        tr.init_source(psd_folder, ppo_cfg)
    # another steering range maps the actions differently
    narrow = _save(
        ppo, ppo_cfg, tmp_path / "narrow", "ppo", dataclasses.replace(ppo_cfg.env, max_steer=0.5)
    )
    with pytest.raises(ConfigError, match=r"env.max_steer = 0.5"):
        tr.init_source(narrow, ppo_cfg)
    # another speed limit is allowed (speed action and observation are fractions of it)
    slow = _save(
        ppo, ppo_cfg, tmp_path / "slow", "ppo", dataclasses.replace(ppo_cfg.env, max_speed=0.2)
    )
    assert tr.init_source(slow, ppo_cfg) == slow


def test_sac_from_sac_computes_the_source_policy_and_keeps_its_entropy_coefficient(
    tmp_path: Path,
) -> None:
    src, cfg, env = _model("sac")
    _perturb(src, 1)
    with torch.no_grad():
        src.log_ent_coef.fill_(float(np.log(0.004)))
    folder = _save(src, cfg, tmp_path / "src", "sac")
    new, _, env2 = _model("sac")
    assert abs(float(new.log_ent_coef.detach().exp()) - 0.004) > 0.1  # a fresh "auto" is 1
    rec = tr.load_weights(new, folder)
    assert rec["source_algorithm"] == "sac" and rec["source_env_steps"] == 123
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


def test_update_threads_apply_only_inside_the_update_and_the_model_still_saves(
    tmp_path: Path,
) -> None:
    from stable_baselines3 import PPO

    seen: list[int] = []
    before = torch.get_num_threads()
    try:
        m, cfg, env = _model("ppo")
        cfg = dataclasses.replace(
            cfg, run=dataclasses.replace(cfg.run, torch_threads=1, update_threads=2)
        )
        torch.set_num_threads(1)
        m.train = lambda: seen.append(torch.get_num_threads())
        tr.use_update_threads(m, cfg)
        m.train()
        assert seen == [2] and torch.get_num_threads() == 1
        # the wrapper closes over the model: saving must leave it out
        m.save(tmp_path / "m.zip")
        assert "train" not in vars(PPO.load(tmp_path / "m.zip", device="cpu"))
        env.close()
        sac, sac_cfg, env = _model("sac")
        sac.train = lambda: seen.append(torch.get_num_threads())
        tr.use_update_threads(
            sac,
            dataclasses.replace(sac_cfg, run=dataclasses.replace(sac_cfg.run, update_threads=2)),
        )
        sac.train()
        assert seen == [2, 1]  # SAC interleaves updates with collection: left alone
        env.close()
    finally:
        torch.set_num_threads(before)
