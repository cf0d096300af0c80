"""``navkit train --seeds``: the seed list, the exclusive flags, skip/resume and the summary
(the trainer stubbed; fast), and sequential seeds with the quick config (slow)."""

from __future__ import annotations

import json
import socket
from pathlib import Path
from typing import Any

import pytest
from navkit.learned import train_seeds as ts
from navkit.learned import trainer as tr
from navkit.learned.model_store import content_hash

from navkit.cli import main
from navkit.config import ConfigError


def fake_train(calls: list[dict[str, Any]], fail: tuple[int, ...] = ()) -> Any:
    """A stand-in for :func:`navkit.learned.trainer.train`: records its arguments and writes
    the ``final/metadata.json`` the trainer would (the config hash of the run it was asked
    for), or raises a :class:`ConfigError` for the seeds in ``fail``."""

    def train(algo: str, config: Any, out: Path, **kw: Any) -> Path:
        calls.append({"algo": algo, "config": config, "out": Path(out), **kw})
        if kw["seed"] in fail:
            (Path(out) / "checkpoint").mkdir(parents=True, exist_ok=True)
            raise ConfigError(f"seed {kw['seed']} cannot train")
        cfg = ts.own_config(algo, config, kw["seed"], kw["steps"], kw["init_from"])
        final = Path(out) / "final"
        final.mkdir(parents=True, exist_ok=True)
        meta = {
            "config_hash": content_hash(cfg.to_mapping()),
            "seed": kw["seed"],
            "env_steps": 600 + kw["seed"],
            "wall_time_s": 2.5,
            "command": kw["command"],
        }
        (final / "metadata.json").write_text(json.dumps(meta))
        return final

    return train


def finish(folder: Path, algo: str, seed: int, steps: int | None = None) -> None:
    """Make ``folder`` look like a finished run of ``algo/quick`` with ``seed`` (and
    ``steps``)."""
    fake_train([])(algo, "quick", folder, seed=seed, steps=steps, init_from=None, command="")


class TestSeedList:
    def test_a_list_of_distinct_non_negative_seeds(self) -> None:
        assert ts.parse_seeds("0,1,2") == (0, 1, 2)
        assert ts.parse_seeds(" 7 , 3") == (7, 3)  # order kept
        assert ts.parse_seeds("5") == (5,)

    @pytest.mark.parametrize(
        ("text", "needle"),
        [
            ("0,0", "appears twice"),
            ("1,2,1", "seed 1 appears twice"),
            ("0,-1", "must be >= 0"),
            ("0,,1", "comma-separated"),
            ("", "comma-separated"),
            ("0,", "comma-separated"),
            ("a,1", "'a' is not an integer"),
            ("0-2", "not an integer"),
            ("1.5", "not an integer"),
        ],
    )
    def test_bad_lists_are_refused_naming_the_flag(self, text: str, needle: str) -> None:
        with pytest.raises(ConfigError, match="--seeds") as e:
            ts.parse_seeds(text)
        assert needle in str(e.value)


def run_cli(argv: list[str], capsys: Any) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


class TestCommandLine:
    @pytest.mark.parametrize(
        ("extra", "needle"),
        [
            (["--seeds", "0,0"], "seed 0 appears twice"),
            (["--seeds", "-3"], "must be >= 0"),
            (["--seeds", "x"], "not an integer"),
            (["--seeds", "0,1", "--seed", "2"], "--seed and --seeds"),
            (["--executor", "ray"], "--executor: only used with --seeds"),
            (["--seeds", "0", "--address", "h:1"], "--address: only used with --executor ray"),
            (["--seeds", "0", "--num-cpus", "2"], "--num-cpus: only used with --executor ray"),
        ],
    )
    def test_bad_input_is_one_line_and_exit_2(
        self, extra: list[str], needle: str, tmp_path: Path, capsys: Any, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        out = tmp_path / "runs"
        rc, _, err = run_cli(
            ["train", "sac", "--config", "quick", "--out", str(out), *extra], capsys
        )
        assert rc == 2
        assert err.count("\n") == 1 and needle in err and err.startswith("navkit: error:")
        assert not out.exists() and calls == []

    def test_an_unreachable_address_is_one_line_and_exit_2(
        self, tmp_path: Path, capsys: Any, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        out = tmp_path / "runs"
        with socket.socket() as sock:  # bound on loopback, never listening
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
            argv = ["train", "ppo", "--config", "quick", "--out", str(out), "--seeds", "0,1"]
            argv += ["--executor", "ray", "--address", f"127.0.0.1:{port}"]
            rc, _, err = run_cli(argv, capsys)
        assert rc == 2 and err.count("\n") == 1
        assert "cannot reach a Ray head" in err or "needs the optional dependency ray" in err
        assert not out.exists() and calls == []

    def test_reachability_is_checked_before_ray_is_asked(self) -> None:
        with socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
            for addr in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
                with pytest.raises(ts.RayConnectionError, match="cannot reach a Ray head"):
                    ts.check_reachable(addr, timeout_s=1.0)
        ts.check_reachable("auto")  # left to Ray

    def test_seeds_run_in_order_each_in_its_folder_with_its_own_command(
        self, tmp_path: Path, capsys: Any, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        out = tmp_path / "runs"
        argv = ["train", "sac", "--config", "quick", "--out", str(out), "--seeds", "2,0"]
        rc, stdout, _ = run_cli([*argv, "--steps", "50", "--no-progress"], capsys)
        assert rc == 0
        assert [(c["seed"], c["out"]) for c in calls] == [
            (2, (out / "seed2").resolve()),
            (0, (out / "seed0").resolve()),
        ]
        assert all(c["steps"] == 50 and c["resume"] and not c["progress"] for c in calls)
        assert calls[0]["command"] == (
            f"navkit train sac --config quick --seed 2 --steps 50 --out {out / 'seed2'}"
        )
        summary = json.loads((out / ts.SEEDS_FILE).read_text())
        assert [(s["seed"], s["status"], s["env_steps"]) for s in summary["seeds"]] == [
            (0, "finished", 600),
            (2, "finished", 602),
        ]
        assert "2/2 seeds finished in" in stdout


class TestSkipAndResume:
    def test_a_rerun_skips_finished_seeds_and_resumes_the_others(
        self, tmp_path: Path, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        out = tmp_path / "runs"
        finish(out / "seed0", "ppo", 0)  # finished with this config: skipped
        (out / "seed1" / "checkpoint").mkdir(parents=True)  # killed mid-run: resumed
        (out / "seed1" / "checkpoint" / "state.json").write_text("{}")
        finish(out / "seed2", "ppo", 2, steps=99)  # finished with another budget: trained on
        finish(out / "seed3", "ppo", 4)  # a final of another seed: not this seed's run
        res = ts.run_seeds("ppo", "quick", out, (0, 1, 2, 3), lambda k, f: f"cmd {k}")
        assert [c["seed"] for c in calls] == [1, 2, 3]
        assert all(c["resume"] for c in calls)
        assert [(r.seed, r.status, r.resumed) for r in res] == [
            (0, "skipped", False),
            (1, "finished", True),
            (2, "finished", False),
            (3, "finished", False),
        ]
        assert res[0].wall_s == 0.0 and res[0].env_steps == 600
        calls.clear()
        again = ts.run_seeds("ppo", "quick", out, (0, 1, 2, 3), lambda k, f: "")
        assert calls == [] and {r.status for r in again} == {"skipped"}

    def test_no_resume_trains_every_seed_from_scratch(
        self, tmp_path: Path, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        finish(tmp_path / "seed0", "ppo", 0)
        res = ts.run_seeds("ppo", "quick", tmp_path, (0, 1), lambda k, f: "", resume=False)
        assert [(c["seed"], c["resume"]) for c in calls] == [(0, False), (1, False)]
        assert [r.status for r in res] == ["finished", "finished"]

    def test_a_failed_seed_is_recorded_and_the_others_go_on(
        self, tmp_path: Path, capsys: Any, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls, fail=(1,)))
        argv = ["train", "ppo", "--config", "quick", "--out", str(tmp_path), "--seeds", "0,1,2"]
        rc, stdout, _ = run_cli(argv, capsys)
        assert rc == 1 and [c["seed"] for c in calls] == [0, 1, 2]
        summary = {
            s["seed"]: s for s in json.loads((tmp_path / ts.SEEDS_FILE).read_text())["seeds"]
        }
        assert [summary[k]["status"] for k in (0, 1, 2)] == ["finished", "failed", "finished"]
        assert summary[1]["error"] == "ConfigError: seed 1 cannot train"
        assert "2/3 seeds finished in" in stdout

    def test_a_task_that_does_not_see_the_drivers_folder_fails_saying_so(
        self, tmp_path: Path, monkeypatch: Any
    ) -> None:
        calls: list[dict[str, Any]] = []
        monkeypatch.setattr(tr, "train", fake_train(calls))
        (tmp_path / ts.TOKEN_FILE).write_text("abc")
        job = ts.SeedJob("ppo", "quick", 0, str(tmp_path / "seed0"), "", token="other")
        res = ts.run_job(job)
        assert res.status == "failed" and calls == []
        assert res.error is not None and "shared file system" in res.error
        assert ts.run_job(ts.SeedJob("ppo", "quick", 0, job.out, "", token="abc")).status == (
            "finished"
        )

    def test_steps_on_a_chain_is_refused_before_anything_runs(self, tmp_path: Path) -> None:
        chain = tmp_path / "chain.yaml"
        chain.write_text("chain:\n  - {name: first, run: {total_env_steps: 10}}\n")
        with pytest.raises(ConfigError, match="--steps"):
            ts.run_seeds("ppo", str(chain), tmp_path / "o", (0,), lambda k, f: "", steps=5)
        assert not (tmp_path / "o").exists()


def test_cores_needed_counts_subprocess_envs_and_threads(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("run: {n_envs: 3, vec: subproc, torch_threads: 1}\n")
    assert ts.cores_needed("ppo", str(cfg)) == 3
    cfg.write_text("run: {n_envs: 3, vec: dummy, torch_threads: 2}\n")
    assert ts.cores_needed("ppo", str(cfg)) == 2
    cfg.write_text("run: {n_envs: 2, vec: dummy, update_threads: 4}\n")
    assert ts.cores_needed("ppo", str(cfg)) == 4
    cfg.write_text(
        "run: {n_envs: 1, vec: dummy}\nchain:\n  - {name: wide, run: {n_envs: 5, vec: subproc}}\n"
    )
    assert ts.cores_needed("ppo", str(cfg)) == 5  # the widest run of the chain


# -- real training (slow) ---------------------------------------------------------------------


def policy_tensors(folder: Path) -> dict[str, Any]:
    import zipfile

    import torch

    with zipfile.ZipFile(folder / "model.zip") as z, z.open("policy.pth") as f:
        return dict(torch.load(f, map_location="cpu", weights_only=True))


@pytest.mark.slow
def test_sequential_seeds_with_the_quick_config(tmp_path: Path, capsys: Any) -> None:
    """Two seeds of ppo/quick one after another: each a finished model of its own seed, the
    seeds' weights differ, the same seed again gives the same weights, and a rerun skips."""
    import torch

    out = tmp_path / "runs"
    argv = ["train", "ppo", "--config", "quick", "--out", str(out), "--seeds", "0,1"]
    rc, _, _ = run_cli([*argv, "--no-progress"], capsys)
    assert rc == 0
    metas = [json.loads((out / f"seed{k}/final/metadata.json").read_text()) for k in (0, 1)]
    assert [m["seed"] for m in metas] == [0, 1]
    assert all(m["env_steps"] >= 1024 for m in metas)
    assert metas[1]["command"] == f"navkit train ppo --config quick --seed 1 --out {out / 'seed1'}"
    w0, w1 = (policy_tensors(out / f"seed{k}/final") for k in (0, 1))
    assert any(not torch.equal(w0[n], w1[n]) for n in w0)
    # the same seed alone, by the single-seed command, gives the same weights
    rc, _, _ = run_cli(
        ["train", "ppo", "--config", "quick", "--seed", "0", "--out", str(tmp_path / "alone")],
        capsys,
    )
    alone = policy_tensors(tmp_path / "alone/final")
    assert rc == 0 and all(torch.equal(w0[n], alone[n]) for n in w0)
    rc, stdout, _ = run_cli([*argv, "--no-progress"], capsys)
    summary = json.loads((out / ts.SEEDS_FILE).read_text())["seeds"]
    assert rc == 0 and [s["status"] for s in summary] == ["skipped", "skipped"]
    assert "finished earlier" in stdout
