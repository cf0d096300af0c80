"""``navkit train --seeds ... --executor ray`` on a private Ray cluster on 127.0.0.1 (2 CPUs,
started in this process as tests/test_ray_executor.py starts its own): the quick config's
seeds as Ray tasks, each task with the CPUs asked for, the same weights as the local
executor, and a rerun that skips finished seeds and resumes an unfinished one. Slow; skipped
where ray is not installed."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
from navkit.learned import train_seeds as ts

from navkit.cli import main
from navkit.config import NavkitError

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("ray")]


def resources_job(job: ts.SeedJob) -> ts.SeedResult:
    """A seed's task that only writes the resources Ray gave it and its process id."""
    import ray

    folder = Path(job.out)
    folder.mkdir(parents=True, exist_ok=True)
    got = ray.get_runtime_context().get_assigned_resources()
    (folder / "task.json").write_text(json.dumps({"resources": got, "pid": os.getpid()}))
    return ts.SeedResult(job.seed, "finished", job.out)


def test_each_task_reserves_the_cpus_asked_for(ray_cluster: Any, tmp_path: Path) -> None:
    for cpus in (1, 2):
        out = tmp_path / f"c{cpus}"
        res = ts.run_seeds(
            "ppo",
            "quick",
            out,
            (0, 1),
            lambda k, f: "",
            executor="ray",
            num_cpus=cpus,
            run_fn=resources_job,
        )
        assert [r.status for r in res] == ["finished", "finished"]
        for k in (0, 1):
            task = json.loads((out / f"seed{k}" / "task.json").read_text())
            assert task["resources"]["CPU"] == cpus and task["pid"] != os.getpid()
    with pytest.raises(NavkitError, match="largest node of the Ray cluster has 2"):
        ts.run_seeds(
            "ppo", "quick", tmp_path / "c3", (0,), lambda k, f: "", executor="ray", num_cpus=3
        )
    assert not (tmp_path / "c3").exists()


def policy_tensors(folder: Path) -> dict[str, Any]:
    import zipfile

    import torch

    with zipfile.ZipFile(folder / "model.zip") as z, z.open("policy.pth") as f:
        return dict(torch.load(f, map_location="cpu", weights_only=True))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_quick_seeds_as_ray_tasks(algo: str, ray_cluster: Any, tmp_path: Path, capsys: Any) -> None:
    """Seeds 0 and 1 of ``<algo>/quick`` as two 1-CPU Ray tasks at once: each a finished
    model of its seed with the single-seed command, seed 0's weights equal to the local
    executor's, and a rerun after seed 1's final model is lost skips seed 0 and resumes
    seed 1 from its checkpoint to the same env steps."""
    import torch

    out = tmp_path / "runs"
    argv = ["train", algo, "--config", "quick", "--out", str(out), "--seeds", "0,1"]
    argv += ["--executor", "ray", "--num-cpus", "1"]
    assert main(argv) == 0
    stdout = capsys.readouterr().out
    assert "seed 0: submitted (1 CPUs)" in stdout and "2/2 seeds finished in" in stdout
    metas = [json.loads((out / f"seed{k}/final/metadata.json").read_text()) for k in (0, 1)]
    assert [m["seed"] for m in metas] == [0, 1]
    assert (
        metas[0]["command"] == f"navkit train {algo} --config quick --seed 0 --out {out / 'seed0'}"
    )
    local = tmp_path / "local"
    assert main(["train", algo, "--config", "quick", "--seeds", "0", "--out", str(local)]) == 0
    w_ray, w_local = policy_tensors(out / "seed0/final"), policy_tensors(local / "seed0/final")
    assert all(torch.equal(w_ray[n], w_local[n]) for n in w_ray)
    w1 = policy_tensors(out / "seed1/final")
    assert any(not torch.equal(w_ray[n], w1[n]) for n in w_ray)

    shutil.rmtree(out / "seed1" / "final")  # as if killed after its last checkpoint
    capsys.readouterr()
    assert main(argv) == 0
    summary = {s["seed"]: s for s in json.loads((out / ts.SEEDS_FILE).read_text())["seeds"]}
    assert (summary[0]["status"], summary[1]["status"], summary[1]["resumed"]) == (
        "skipped",
        "finished",
        True,
    )
    again = json.loads((out / "seed1/final/metadata.json").read_text())
    assert again["env_steps"] == metas[1]["env_steps"]
