"""``navkit train X --config quick`` end to end through the one trainer (slow: real training).

Each algorithm trains, resumes, starts from a shipped model's weights (``--init-from``), and
its final model drives as a planner.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from navkit.learned import model_store
from navkit.learned import trainer as tr

from navkit.cli import main

pytestmark = pytest.mark.slow

ALGOS = ("pathrl", "sac", "ppo", "psd")
INIT = {
    "pathrl": "pathrl/second-difference",  # the quick config's action map and frames
    "sac": "sac/default",
    "ppo": "ppo/default",
    "psd": "ppo/default",  # PSD from PPO: the pedestrian-map inputs enter with zero weights
}


def _train(*args: str) -> int:
    return main(["train", *args, "--no-progress"])


@pytest.mark.parametrize("algo", ALGOS)
def test_quick_config_trains_and_its_model_drives(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    assert _train(algo, "--config", "quick", "--out", str(out)) == 0
    cfg = tr.load_plan("quick", algo)[-1].config
    meta = model_store.read_metadata(out / "final", algo)
    assert meta.algorithm == algo and meta.env_steps == cfg.run.total_env_steps
    assert meta.command == f"navkit train {algo} --config quick --out {out}"
    assert meta.training["gradient_steps"] > 0
    state = json.loads((out / "checkpoint" / "state.json").read_text())
    assert state["num_timesteps"] == cfg.run.total_env_steps
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    assert any("eval" in e for e in events) and any("promotion" in e for e in events)
    assert (out / "best" / "metadata.json").is_file()
    # TensorBoard: every reward term, success per family, the curriculum stage, evaluations
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(out / "tb"))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    terms = tr.make_env(cfg).reward_terms
    want = {f"reward/{k}" for k in terms} | {"curriculum/stage", "episode/success_static4"}
    want |= {f"eval/{f}_success" for f in cfg.run.eval_families}
    assert want <= tags, want - tags
    scenario = "ped6" if algo == "psd" else "static4"
    ck = f"{algo}:checkpoint={out / 'final'}"
    assert main(["run", "--planner", ck, "--scenario", scenario, "--seed", "3"]) == 0
    # the same command again resumes from the finished checkpoint and trains nothing more
    assert _train(algo, "--config", "quick", "--out", str(out)) == 0
    assert model_store.read_metadata(out / "final", algo).env_steps == cfg.run.total_env_steps


@pytest.mark.parametrize("algo", ALGOS)
def test_init_from_a_shipped_model_starts_from_its_weights(algo: str, tmp_path: Path) -> None:
    out = tmp_path / algo
    assert _train(algo, "--config", "quick", "--init-from", INIT[algo], "--out", str(out)) == 0
    meta = model_store.read_metadata(out / "final", algo)
    src = model_store.STORE_ROOT / INIT[algo]
    assert meta.training["init_from"]["source"] == str(src)
    assert meta.training["init_from"]["source_algorithm"] == INIT[algo].split("/")[0]
    # training moved the weights, but they started from the source's: far closer to it
    # than a fresh model of the same config is
    from stable_baselines3.common.save_util import load_from_zip_file

    def policy(p: Path) -> dict[str, torch.Tensor]:
        return dict(load_from_zip_file(p, device="cpu")[1]["policy"])

    trained, source = policy(out / "final" / "model.zip"), policy(src / "model.zip")
    key = next(k for k in trained if k.endswith("cnn.1.weight"))
    fresh = tmp_path / "fresh"
    assert _train(algo, "--config", "quick", "--steps", "1", "--out", str(fresh)) == 0
    scratch = policy(fresh / "final" / "model.zip")
    assert (trained[key] - source[key]).norm() < 0.5 * (scratch[key] - source[key]).norm()


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_a_killed_run_resumes_from_its_checkpoint(algo: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    total = 3000 if algo == "sac" else 4096
    cmd = [sys.executable, "-m", "navkit.cli", "train", algo, "--config", "quick"]
    cmd += ["--steps", str(total), "--out", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    state = out / "checkpoint" / "state.json"
    deadline = time.time() + 300
    while not state.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.2)
    assert state.exists(), proc.communicate()[0].decode()[-2000:]
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    at_kill = json.loads(state.read_text())["num_timesteps"]
    assert 0 < at_kill < total
    assert not (out / "final").exists()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert f"resumed from {out / 'checkpoint'} at {at_kill} env steps" in done.stdout
    meta = model_store.read_metadata(out / "final", algo)
    assert meta.env_steps == total  # the step count went on from the checkpoint
    # the resumed run went on with the checkpoint's curriculum and (SAC) replay buffer
    final_state = json.loads(state.read_text())
    assert final_state["curriculum"]["history"][0]["env_steps"] <= final_state["num_timesteps"]
    assert final_state["wall_time_s"] > 0


def test_a_chain_of_runs_is_one_command(tmp_path: Path) -> None:
    cfg = tmp_path / "chain.yaml"
    cfg.write_text(
        "base: quick\n"
        "chain:\n"
        "  - {name: first, run: {total_env_steps: 300}}\n"
        "  - {name: second, carry: checkpoint, run: {total_env_steps: 200}}\n"
        "carry: weights\n"
        "run: {total_env_steps: 200}\n"
    )
    out = tmp_path / "out"
    assert _train("sac", "--config", str(cfg), "--out", str(out)) == 0

    def steps(folder: Path) -> int:
        return int(json.loads((folder / "checkpoint" / "state.json").read_text())["num_timesteps"])

    # checkpoint carry: the counters go on (300 -> 500); weights carry: they start again
    assert (steps(out / "first"), steps(out / "second"), steps(out)) == (300, 500, 200)
    meta = model_store.read_metadata(out / "final", "sac")
    assert meta.env_steps == 300 + 200 + 200
    assert [c["run"] for c in meta.training["chain"]] == ["first", "second"]
    assert [c["carry"] for c in meta.training["chain"]] == [None, "checkpoint"]
    assert meta.training["init_from"]["source"] == str(out / "second" / "final")
    # again: the finished runs are not run again
    before = (out / "first" / "final" / "model.zip").stat().st_mtime_ns
    assert _train("sac", "--config", str(cfg), "--out", str(out)) == 0
    assert (out / "first" / "final" / "model.zip").stat().st_mtime_ns == before
