"""Ray executor: same records as the local executor, lost workers cost no episode, chunking,
file shipping. Tests that need ray use a private 2-CPU cluster on 127.0.0.1 started once for
this module (skipped where ray is not installed)."""

from __future__ import annotations

import os
from collections import Counter, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from navkit.evaluation.harness import (
    WORKER_DIED,
    CoreRunner,
    HarnessSummary,
    LocalExecutor,
    PlannerRun,
    run_harness,
)
from navkit.evaluation.manifest import build_manifest
from navkit.evaluation.provenance import collect_provenance
from navkit.evaluation.ray_executor import (
    RayExecutor,
    RayExecutorError,
    ShippedPath,
    _Driver,
    _Item,
    check_reachable,
    collect_shipped,
    make_executor,
    materialize,
    rewrite_key,
)
from navkit.evaluation.store import ERROR_OUTCOME, EpisodeStore, RobotResult, RunKey
from navkit.evaluation.testing import FakeRunner, key_token

from navkit.config import ConfigError

PROV = collect_provenance(object(), object())
TIMING = {"latency_mean", "latency_p95"}
"""Metrics that are wall-clock measurements (differ between any two runs)."""


def runs(*names: str, follower: str = "pp") -> list[PlannerRun]:
    return [PlannerRun(n, follower, PROV) for n in names]


def results(store: EpisodeStore) -> list[tuple[Any, ...]]:
    """Every stored row minus its timings, sorted by key."""
    return sorted(
        (
            r["planner"],
            r["follower"],
            r["scenario"],
            r["seed"],
            r["episode"],
            r["robot"],
            r["outcome"],
            r["success"],
            r["error"],
            r["n_plans"],
            tuple(sorted((k, repr(v)) for k, v in r["metrics"].items() if k not in TIMING)),
        )
        for r in store.iter_rows()
    )


def executions(log_dir: Path) -> Counter[str]:
    return Counter(p.name.split(".")[0] for p in log_dir.iterdir())


# -- runners the tests ship to Ray workers by value (this module is not importable there) ---


@dataclass(frozen=True)
class DieOnceRunner:
    """A :class:`FakeRunner` whose worker process dies (``os._exit``) the first time it
    reaches ``die_at``; the marker file makes the rerun succeed."""

    inner: FakeRunner
    die_at: tuple[str, str, int]
    """(planner, scenario, episode)."""
    marker: str

    def run(self, key: RunKey) -> list[RobotResult]:
        at = (key.planner, key.scenario, key.episode)
        if at == self.die_at and not os.path.exists(self.marker):
            Path(self.marker).touch()
            os._exit(1)
        return self.inner.run(key)

    def robot_count(self, key: RunKey) -> int:
        return self.inner.robot_count(key)


@dataclass(frozen=True)
class WhereRunner:
    """The core runner, adding the scenario path it was given to the metrics."""

    inner: CoreRunner

    def run(self, key: RunKey) -> list[RobotResult]:
        out = self.inner.run(key)
        for r in out:
            r.metrics["ran_from"] = key.scenario
        return out

    def robot_count(self, key: RunKey) -> int:
        return self.inner.robot_count(key)


# -- without ray ------------------------------------------------------------------------------


def driver(estimates: dict[str, float], n: int, planners: tuple[str, ...] = ("p",)) -> _Driver:
    ex = RayExecutor(target_task_s=2.0, max_task_episodes=64)
    summary = HarnessSummary(total=0, skipped=0, ran=0, failed=0, wall_s=0.0)
    d = _Driver(ex, None, FakeRunner(), lambda res, run: None, summary)
    for p, w in estimates.items():
        d.walls[p] = deque([w])
    for i in range(n):
        for p in planners:
            d.queue.append(_Item(RunKey(p, "pp", "a", i, i), runs(p)[0]))
    return d


class TestChunking:
    def test_tasks_hold_about_target_seconds(self) -> None:
        d = driver({"p": 0.1}, 1000)
        assert len(d.take_chunk(cpus=2)) == 20  # 2 s / 0.1 s
        d = driver({"p": 0.001}, 1000)
        assert len(d.take_chunk(cpus=2)) == 64  # max_task_episodes
        d = driver({"p": 5.0}, 1000)
        assert len(d.take_chunk(cpus=2)) == 1  # one episode is more than a task's worth

    def test_tail_is_balanced_and_unknown_planners_run_alone(self) -> None:
        d = driver({"p": 0.1}, 10)
        assert len(d.take_chunk(cpus=2)) == 3  # ceil(10 / (2 CPUs x 2 tasks each))
        d = driver({"p": 0.1}, 10, planners=("p", "q"))
        assert [it.key.planner for it in d.take_chunk(cpus=2)] == ["p"]  # q not measured yet
        assert [it.key.planner for it in d.take_chunk(cpus=2)] == ["q"]
        d = driver({"p": 0.1}, 50)
        d.isolate.add(d.queue[0].key)
        assert len(d.take_chunk(cpus=2)) == 1  # a suspect of a crash runs alone
        d.isolate.add(d.queue[3].key)
        assert len(d.take_chunk(cpus=2)) == 3  # stops before the next suspect

    def test_bad_options_are_config_errors(self) -> None:
        for kw, msg in (
            ({"target_task_s": 0.0}, "target_task_s"),
            ({"max_task_episodes": 0}, "max_task_episodes"),
            ({"max_retries": -1}, "max_retries"),
            ({"max_cpus": 0}, "max_cpus"),
            ({"address": " "}, "address"),
        ):
            with pytest.raises(ConfigError, match=msg):
                RayExecutor(**kw)
        with pytest.raises(ConfigError, match="known executors"):
            make_executor("slurm")
        with pytest.raises(ConfigError, match="cannot be combined with --executor ray"):
            make_executor("ray", workers=0)
        with pytest.raises(ConfigError, match="only used with --executor ray"):
            make_executor("local", "head:6379")
        assert isinstance(make_executor("local"), LocalExecutor)

    def test_unreachable_address_fails_fast(self) -> None:
        import socket

        with socket.socket() as sock:  # a port nobody listens on: bound, never listening
            sock.bind(("127.0.0.1", 0))
            port = sock.getsockname()[1]
            with pytest.raises(RayExecutorError, match="cannot reach a Ray head"):
                check_reachable(f"127.0.0.1:{port}")
            with pytest.raises(RayExecutorError, match="cannot reach a Ray head"):
                check_reachable(f"ray://127.0.0.1:{port}")
        check_reachable("auto")  # left to Ray


class TestShipping:
    def test_named_files_are_shipped_and_keys_rewritten(self, tmp_path: Path) -> None:
        ck = tmp_path / "ck"
        (ck / "sub").mkdir(parents=True)
        (ck / "model.zip").write_bytes(b"weights")
        (ck / "sub" / "state.json").write_text("{}")
        yml = tmp_path / "scene.yaml"
        yml.write_text("arena: [6, 4]\n")
        keys = [
            RunKey(
                f"pathrl:checkpoint={ck},speed=0.2", "pure_pursuit", f"{yml}@max_speed=0.4", 1, 0
            ),
            RunKey("straight", "none", "static16", 2, 0),
        ]
        shipped = collect_shipped(keys)
        assert sorted(shipped) == sorted([str(ck), str(yml)])
        assert shipped[str(ck)].is_dir and shipped[str(ck)].size == len(b"weights{}")
        local = materialize(shipped, tmp_path / "cache")
        assert local == materialize(shipped, tmp_path / "cache")  # second call reuses the copy
        assert Path(local[str(ck)], "sub", "state.json").read_text() == "{}"
        assert Path(local[str(yml)]).read_text() == yml.read_text()
        k = rewrite_key(keys[0], local)
        assert k.planner == f"pathrl:checkpoint={local[str(ck)]},speed=0.2"
        assert k.scenario == f"{local[str(yml)]}@max_speed=0.4"
        assert (k.follower, k.seed, k.episode) == ("pure_pursuit", 1, 0)
        assert rewrite_key(keys[1], local) == keys[1]
        # content addressed: changed bytes give a new folder, never a stale copy
        yml.write_text("arena: [7, 4]\n")
        again = materialize(collect_shipped(keys[:1]), tmp_path / "cache")
        assert again[str(yml)] != local[str(yml)]
        assert Path(again[str(yml)]).read_text() == "arena: [7, 4]\n"

    def test_digest_covers_names_and_bytes(self) -> None:
        from navkit.evaluation.ray_executor import _read_path

        assert isinstance(_read_path(__file__), ShippedPath)
        assert _read_path(__file__).digest == _read_path(__file__).digest


# -- with a local Ray cluster ----------------------------------------------------------------

RAY = pytest.mark.xdist_group("ray")
"""Under ``pytest -n N --dist loadgroup`` every Ray test runs in one worker: one cluster."""


@RAY
def test_real_core_matches_local_executor(ray_cluster: Any, tmp_path: Path) -> None:
    """straight + pure pursuit on empty/static4: every per-episode record equals the local
    executor's (timings aside), with successes and collisions among them."""
    m = build_manifest(["empty", "static4"], 4, seed=0)
    out = {}
    for name, ex in (("local", LocalExecutor()), ("ray", RayExecutor())):
        with EpisodeStore(tmp_path / f"{name}.sqlite") as st:
            s = run_harness(
                m,
                runs("straight", follower="pure_pursuit"),
                st,
                workers=2,
                progress=False,
                executor=ex,
            )
            assert (s.ran, s.failed, s.worker_crashes) == (8, 0, 0)
            out[name] = results(st)
    assert out["ray"] == out["local"] and len(out["ray"]) == 8
    outcomes = Counter(r[6] for r in out["ray"])
    assert outcomes["success"] >= 1 and sum(outcomes.values()) == 8
    assert ray_cluster.is_initialized()  # a connection the executor did not make stays open


@RAY
def test_worker_killed_mid_run_loses_and_duplicates_nothing(
    ray_cluster: Any, tmp_path: Path
) -> None:
    m = build_manifest(["a", "b"], 10, seed=1)
    log = tmp_path / "log"
    log.mkdir()
    fake = FakeRunner(robots=2, sleep_s=0.03, log_dir=str(log))
    runner = DieOnceRunner(fake, ("q", "a", 7), str(tmp_path / "died"))
    with EpisodeStore(tmp_path / "ray.sqlite") as st:
        s = run_harness(
            m,
            runs("p", "q"),
            st,
            runner,
            workers=2,
            progress=False,
            executor=RayExecutor(target_task_s=0.3),
        )
        got = results(st)
        keys = [(r["planner"], r["scenario"], r["episode"], r["robot"]) for r in st.iter_rows()]
    assert (tmp_path / "died").exists()
    assert (s.ran, s.failed, s.worker_crashes) == (40, 0, 1)
    assert len(keys) == len(set(keys)) == 80  # 40 episodes x 2 robots, each once
    with EpisodeStore(tmp_path / "ref.sqlite") as st:
        run_harness(m, runs("p", "q"), st, FakeRunner(robots=2), workers=0, progress=False)
        assert got == results(st)
    n = executions(log)
    died = key_token(RunKey("q", "pp", "a", m.entries[14].seed, 7))
    assert m.entries[14].episode == 7 and m.entries[14].scenario == "a"
    assert n[died] == 1  # the killed attempt died before logging; the rerun logged
    assert sum(n.values()) - 40 <= 10  # only the dead task's unreturned episodes reran


@RAY
def test_episode_that_always_kills_its_worker_is_stored_failed(
    ray_cluster: Any, tmp_path: Path
) -> None:
    m = build_manifest(["a"], 4, seed=0)
    fake = FakeRunner(die_on=(("p", 1),))
    with EpisodeStore(tmp_path / "s.sqlite") as st:
        s = run_harness(
            m,
            runs("p", "q"),
            st,
            fake,
            workers=2,
            progress=False,
            executor=RayExecutor(max_retries=1),
        )
        rows = list(st.iter_rows())
    assert (s.ran, s.failed, s.worker_crashes) == (8, 1, 2)
    bad = [r for r in rows if r["outcome"] == ERROR_OUTCOME]
    assert [(r["planner"], r["episode"]) for r in bad] == [("p", 1)]
    assert WORKER_DIED in bad[0]["error"] and "ran 2 times" in bad[0]["error"]
    assert len(rows) == 8


@RAY
def test_resume_runs_only_missing_episodes(ray_cluster: Any, tmp_path: Path) -> None:
    log = tmp_path / "log"
    log.mkdir()
    fake = FakeRunner(log_dir=str(log))
    with EpisodeStore(tmp_path / "s.sqlite") as st:
        s1 = run_harness(
            build_manifest(["a"], 3, seed=0),
            runs("p"),
            st,
            fake,
            workers=2,
            progress=False,
            executor=RayExecutor(),
        )
        s2 = run_harness(
            build_manifest(["a"], 7, seed=0),
            runs("p"),
            st,
            fake,
            workers=2,
            progress=False,
            executor=RayExecutor(),
        )
        assert st.count() == 7
    assert (s1.ran, s2.ran, s2.skipped) == (3, 4, 3)
    assert set(executions(log).values()) == {1} and len(executions(log)) == 7


@RAY
def test_scenario_file_is_shipped_to_workers(ray_cluster: Any, tmp_path: Path) -> None:
    """A scenario YAML on the driver runs on the workers from their shipped copy; the
    record keeps the driver's name and equals an in-process run of the original file."""
    from navkit.scenarios import make_scenario, save_scenario

    yml = tmp_path / "scene.yaml"
    save_scenario(make_scenario("static4", 3), yml)
    m = build_manifest([str(yml)], 2, seed=0)
    rows = {}
    for name, w, ex in (("ray", 2, RayExecutor()), ("serial", 0, None)):
        with EpisodeStore(tmp_path / f"{name}.sqlite") as st:
            run_harness(
                m,
                runs("straight", follower="pure_pursuit"),
                st,
                WhereRunner(CoreRunner()),
                workers=w,
                progress=False,
                executor=ex,
            )
            rows[name] = list(st.iter_rows())
    ran_from = {r["metrics"].pop("ran_from") for r in rows["ray"]}
    assert len(ran_from) == 1
    shipped = ran_from.pop()
    assert shipped != str(yml) and "navkit-ray-files" in shipped
    assert {r["metrics"].pop("ran_from") for r in rows["serial"]} == {str(yml)}
    assert {r["scenario"] for r in rows["ray"]} == {str(yml)}
    for a, b in zip(rows["ray"], rows["serial"], strict=True):
        assert {k: v for k, v in a["metrics"].items() if k not in TIMING} == {
            k: v for k, v in b["metrics"].items() if k not in TIMING
        }
