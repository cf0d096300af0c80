"""The one trainer's configs: bundled configs, chains, and bad input refused (fast)."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from navkit.learned import model_store
from navkit.learned import trainer as tr

from navkit.cli import main
from navkit.config import ConfigError
from navkit.seeds import split_of

BUNDLED = sorted(
    (p.parent.name, p.stem) for p in tr.CONFIG_DIR.glob("*/*.yaml") if p.parent.name in tr.ALGOS
)


def test_one_config_per_shipped_model_plus_the_quick_configs() -> None:
    """A model of training seed k >= 1 (``<name>-seed<k>``) is its seed-0 model's config run
    with ``--seed k``: it has no config of its own, and its seed-0 model ships."""
    shipped = set(model_store.shipped_models())
    seed0 = {model_store.seed_of_model(n)[0] for n in shipped}
    configs = {f"{a}/{n}" for a, n in BUNDLED}
    assert shipped, "no shipped models found"
    assert seed0 <= shipped
    assert configs == seed0 | {f"{a}/quick" for a in tr.ALGOS}


@pytest.mark.parametrize(("algo", "name"), BUNDLED, ids=[f"{a}/{n}" for a, n in BUNDLED])
def test_bundled_config_loads_and_its_runs_fit_together(algo: str, name: str) -> None:
    plan = tr.load_plan(name, algo)
    assert plan[-1].name == "" and plan[-1].config.algo == algo
    assert plan[0].carry is None and all(lk.carry is not None for lk in plan[1:])
    for prev, lk in itertools.pairwise(plan):
        assert prev.config.algo in tr.INIT_SOURCES[lk.config.algo]
        keys = tr.POLICY_ENV_KEYS["pathrl" if algo == "pathrl" else "velocity"]
        for k in keys:  # what a run takes over from the one before must fit its inputs
            assert getattr(prev.config.env, k) == getattr(lk.config.env, k), (name, k)
        if lk.carry == "checkpoint":
            assert prev.config.algo == lk.config.algo
            assert prev.config.network == lk.config.network


def test_the_default_pathrl_config_is_the_shipped_models_three_stages() -> None:
    plan = tr.load_plan("default", "pathrl")
    relative, tuned, own = (lk.config for lk in plan)
    assert [lk.carry for lk in plan] == [None, "weights", "checkpoint"]
    assert relative.env.action_map == "steering_relative" and relative.env.observe_steering
    assert relative.run.total_env_steps == 110_000
    assert relative.env.follower == "pure_pursuit" and relative.env.steer_change_penalty == 0
    for cfg in (tuned, own):
        assert cfg.env.follower == "pure_pursuit:lookahead_min=0.45,lookahead_max=1.0"
        assert cfg.env.steer_change_penalty == 40.0
    assert tuned.run.total_env_steps == 90_000 and own.run.total_env_steps == 87_000
    assert own.run.curriculum[0].weights == (0.35, 0.35, 0.15, 0.05, 0.10)
    # every stage in self-play: the policy drives every robot of agents8
    assert all(lk.config.run.peers == "self_play" for lk in plan)
    assert all("agents8" in st.families for lk in plan for st in lk.config.run.curriculum[-1:])
    # the shipped model was trained with this environment config
    meta = model_store.read_metadata(model_store.STORE_ROOT / "pathrl" / "default", "pathrl")
    for k in tr.POLICY_ENV_KEYS["pathrl"]:
        assert meta.env[k] == getattr(own.env, k), k


def test_psd_default_starts_from_the_ppo_baselines_chain() -> None:
    plan = tr.load_plan("default", "psd")
    assert [lk.config.algo for lk in plan] == ["ppo"] * 4 + ["psd"]
    assert [lk.config.env.reward.time for lk in plan[:4]] == [0.0, 1.0, 3.0, 3.0]
    assert [lk.config.env.reward.stall for lk in plan[:4]] == [0.0, 0.0, 0.0, 700.0]
    assert plan[-1].config.env.pedestrian_map and not plan[0].config.env.pedestrian_map
    assert len({lk.name for lk in plan}) == len(plan)


def test_base_overrides_key_by_key(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("base: second-difference\nenv: {speed: 0.4}\nsac: {batch_size: 32}\n")
    cfg = tr.load_plan(p, "pathrl")[-1].config
    base = tr.load_plan("second-difference", "pathrl")[-1].config
    assert cfg.env == dataclasses.replace(base.env, speed=0.4)
    assert cfg.sac == dataclasses.replace(base.sac, batch_size=32)
    assert cfg.run == base.run


def test_a_variant_is_its_parents_whole_plan_with_the_change_in_every_run(
    tmp_path: Path,
) -> None:
    """``variant_of``: the parent's chain and own run, names and carries unchanged, with the
    variant's sections over every run (also over a stage that sets other env keys), and
    through a ``{config: NAME}`` run into the other algorithm's runs."""
    p = tmp_path / "v.yaml"
    p.write_text("variant_of: default\nenv: {frames: sensor}\n")
    plan, parent = tr.load_plan(p, "pathrl"), tr.load_plan("default", "pathrl")
    assert [(lk.name, lk.carry) for lk in plan] == [(lk.name, lk.carry) for lk in parent]
    assert len(plan) == 3
    for got, was in zip(plan, parent, strict=True):
        assert was.config.env.frames != "sensor"
        assert got.config.env == dataclasses.replace(was.config.env, frames="sensor")
        assert (got.config.run, got.config.sac) == (was.config.run, was.config.sac)
    q = tmp_path / "psd.yaml"
    q.write_text("variant_of: default\nenv: {max_speed: 0.2}\n")
    psd, psd_parent = tr.load_plan(q, "psd"), tr.load_plan("default", "psd")
    assert [lk.config.algo for lk in psd] == ["ppo"] * 4 + ["psd"]
    speeds = [{lk.config.env.max_speed for lk in plan} for plan in (psd, psd_parent)]
    assert speeds[0] == {0.2} != speeds[1]
    # a variant of a variant: both changes; one that names itself is refused
    r = tmp_path / "vv.yaml"
    r.write_text(f"variant_of: {p}\nenv: {{use_straight: false}}\n")
    last = tr.load_plan(r, "pathrl")[-1].config.env
    assert last.frames == "sensor" and last.use_straight is False
    s = tmp_path / "self.yaml"
    s.write_text(f"variant_of: {s}\n")
    with pytest.raises(ConfigError, match="refers back to itself"):
        tr.load_plan(s, "pathrl")


BAD: list[tuple[str, str, str]] = [
    (
        "sac",
        "run: {total_env_steps: 10}\nrunn: {}\n",
        r"unknown key\(s\) \['runn'\] \(sections of a sac config",
    ),
    ("sac", "run: {total_env_stepz: 10}\n", r"run: unknown key\(s\) \['total_env_stepz'\]"),
    ("sac", "ppo: {n_steps: 8}\n", r"unknown key\(s\) \['ppo'\] \(sections of a sac config"),
    ("ppo", "env: {pedestrian_map: true}\n", "pedestrian map is PSD's input"),
    ("pathrl", "sac: {mirror_augment: 1.5}\n", "sac.mirror_augment"),
    ("sac", "sac: {mirror_augment: true}\n", "only PathRL's layout is mirrored"),
    ("sac", "- run\n- env\n", "top level must be a mapping"),
    ("sac", "run: [1, 2\n", "training config"),
    ("sac", "run: {eval_families: [static99]}\n", "run.eval_families: families: unknown family"),
    ("sac", "chain: [{name: a, envv: {}}]\n", r"chain\[0\]: unknown key\(s\) \['envv'\]"),
    ("sac", "chain: [{run: {}}]\n", r"chain\[0\]: needs a name"),
    ("sac", "chain: [{name: a}]\ncarry: all\n", "carry must be 'weights' or 'checkpoint'"),
    ("sac", "carry: weights\n", "the first run of a chain starts from scratch"),
    ("ppo", "chain: [{config: psd/quick}]\n", "cannot start ppo from psd"),
    ("sac", "run: {n_envs: 0}\n", r"run\.n_envs: must be >= 1"),
    (
        "psd",
        "base: quick\nchain: [{config: ppo/quick}]\ncarry: checkpoint\n",
        "must keep the algorithm",
    ),
    ("sac", "chain: [{name: a}, {config: quick}]\n", r"\{config: NAME\} run starts a chain"),
    (
        "pathrl",
        "variant_of: default\nchain: [{name: a}]\n",
        r"has no runs of its own; remove \['chain'\]",
    ),
    (
        "pathrl",
        "variant_of: default\nenvv: {}\n",
        r"unknown key\(s\) \['envv'\]; known: .*variant_of",
    ),
    ("pathrl", "variant_of: default\nbase: quick\n", "base and variant_of: use one of them"),
    ("pathrl", "variant_of: [default]\n", "variant_of must be a config name"),
    ("pathrl", "variant_of: no-such\n", "no bundled pathrl config of that name"),
    # the change is checked in every run it reaches; the message names both files
    ("pathrl", "variant_of: default\nenv: {framez: sensor}\n", r"default\.yaml.*env: unknown key"),
]


@pytest.mark.parametrize(("algo", "text", "message"), BAD)
def test_bad_configs_are_refused_with_one_line_naming_the_file(
    algo: str, text: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    assert main(["train", algo, "--config", str(p), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("navkit: error:"), err
    assert str(p) in err
    assert __import__("re").search(message, err), err
    assert not (tmp_path / "out").exists()  # nothing written


def test_binary_and_missing_configs_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    b = tmp_path / "b.yaml"
    b.write_bytes(b"\x00\x01\x02")
    for spec, msg in ((str(b), "b.yaml"), ("no-such-config", "bundled: ['default'")):
        assert main(["train", "ppo", "--config", spec, "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and msg in err, err


def test_steps_is_refused_for_a_chain(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="--steps: config 'default' is a chain"):
        tr.train("pathrl", "default", tmp_path, steps=10)
    assert not tmp_path.joinpath("final").exists()


def test_evaluation_runs_on_validation_seeds_only(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = tr.load_plan("quick", "sac")[-1].config
    seen: list[int] = []
    make = tr.make_env

    def recording(c: Any, ec: Any = None) -> Any:
        env = make(c, ec)
        reset = env.reset

        def rec_reset(**kw: Any) -> Any:
            out = reset(**kw)
            seen.append(out[1]["scene_seed"])
            return out

        env.reset = rec_reset
        return env

    class Still:
        def predict(self, obs: Any, deterministic: bool) -> tuple[np.ndarray, None]:
            return np.array([-1.0, 0.0], np.float32), None  # stand still: a time-out

    monkeypatch.setattr(tr, "make_env", recording)
    res = tr.evaluate(Still(), cfg, ("static4", "static16"), 2)
    assert len(seen) == 4 and {split_of(s) for s in seen} == {"validation"}
    assert res["static4"]["timeout"] == 1.0 and res["static4"]["success"] == 0.0
    assert res["static4"]["length"] == cfg.env.time_limit / 0.1
