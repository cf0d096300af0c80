"""Evaluation harness: paired manifest, crash-safe store, resume, crash isolation, CLI."""

from __future__ import annotations

import argparse
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from navkit.evaluation.compare_cli import (
    add_compare_parser,
    canonical_spec,
    run_compare,
    split_planner_list,
)
from navkit.evaluation.harness import WORKER_DIED, PlannerRun, pending_keys, run_harness
from navkit.evaluation.manifest import build_manifest, episode_seed
from navkit.evaluation.provenance import Provenance, collect_provenance
from navkit.evaluation.store import (
    ERROR_OUTCOME,
    EpisodeResult,
    EpisodeStore,
    RobotResult,
    RunKey,
    StoreError,
)
from navkit.evaluation.testing import FakeRunner, key_token

from navkit.config import ConfigError

PROV = collect_provenance(object(), object())


def runs(*names: str) -> list[PlannerRun]:
    return [PlannerRun(n, "pp", PROV) for n in names]


def executions(log_dir: Path) -> Counter[str]:
    return Counter(p.name.split(".")[0] for p in log_dir.iterdir())


def stored_keys(store: EpisodeStore) -> list[tuple[object, ...]]:
    return [
        (r["planner"], r["follower"], r["scenario"], r["seed"], r["episode"], r["robot"])
        for r in store.iter_rows()
    ]


# -- manifest -------------------------------------------------------------------------------


class TestManifest:
    def test_deterministic_and_episode_major(self) -> None:
        a = build_manifest(["static16", "ped6"], 3, seed=7)
        b = build_manifest(["static16", "ped6"], 3, seed=7)
        assert a.entries == b.entries
        assert [(e.scenario, e.episode) for e in a][:4] == [
            ("static16", 0),
            ("ped6", 0),
            ("static16", 1),
            ("ped6", 1),
        ]
        assert len({e.seed for e in a}) == 6  # distinct seeds across families and episodes

    def test_prefix_and_independent_of_other_families(self) -> None:
        short = build_manifest(["static16"], 10, seed=3)
        long = build_manifest(["ped6", "static16"], 100, seed=3)
        seeds_long = {(e.scenario, e.episode): e.seed for e in long}
        assert all(seeds_long[(e.scenario, e.episode)] == e.seed for e in short)
        assert build_manifest(["static16"], 1, seed=4).entries[0].seed != short.entries[0].seed
        assert episode_seed(3, "static16", 0) == short.entries[0].seed

    def test_same_episodes_for_every_planner(self, tmp_path: Path) -> None:
        m = build_manifest(["a", "b"], 4, seed=0)
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            todo, done = pending_keys(m, runs("p", "q", "r"), st)
        assert done == 0 and len(todo) == 24
        per: dict[str, list[tuple[str, int, int]]] = {}
        for key, run in todo:
            per.setdefault(run.planner, []).append((key.scenario, key.seed, key.episode))
        assert per["p"] == per["q"] == per["r"] == [(e.scenario, e.seed, e.episode) for e in m]

    @pytest.mark.parametrize(
        ("scen", "eps", "seed", "msg"),
        [
            ([], 3, 0, "at least one"),
            (["a", "a"], 3, 0, "more than once"),
            (["a"], 0, 0, "episodes"),
            (["a"], 2, -1, "seed"),
            (["a,b"], 2, 0, "invalid family"),
        ],
    )
    def test_bad_arguments(self, scen: list[str], eps: int, seed: int, msg: str) -> None:
        with pytest.raises(ConfigError, match=msg):
            build_manifest(scen, eps, seed)


# -- store ----------------------------------------------------------------------------------


def result(key: RunKey, robots: int = 1, robot_ids: list[int] | None = None) -> EpisodeResult:
    ids = robot_ids if robot_ids is not None else list(range(robots))
    return EpisodeResult(
        key,
        [
            RobotResult(
                i,
                "success",
                True,
                {"length": 1.5 + i, "x": float("inf")},
                np.array([0.01, 0.03], np.float32),
            )
            for i in ids
        ],
        wall_s=0.1,
    )


class TestStore:
    def test_roundtrip(self, tmp_path: Path) -> None:
        k = RunKey("p", "pp", "static16", 11, 0)
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            st.append(result(k, robots=2), PROV)
            assert st.done_episodes("p", "pp") == {("static16", 11, 0)}
            assert st.done_episodes("q", "pp") == set()
            rows = list(st.iter_rows())
        assert [r["robot"] for r in rows] == [0, 1]
        assert rows[1]["metrics"] == {"length": 2.5, "x": "inf"}
        assert rows[0]["latency_mean"] == pytest.approx(0.02)
        assert rows[0]["n_plans"] == 2
        assert np.allclose(rows[0]["latencies"], [0.01, 0.03])
        assert rows[0]["config_hash"] == PROV.config_hash

    def test_duplicate_rejected_and_episode_atomic(self, tmp_path: Path) -> None:
        k = RunKey("p", "pp", "s", 1, 0)
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            st.append(result(k), PROV)
            with pytest.raises(StoreError, match="already stored"):
                st.append(result(k), PROV)
            # robots 0 and 0 again: the second row violates the key, so the first must not
            # be stored either (one transaction per episode)
            with pytest.raises(StoreError):
                st.append(result(RunKey("p", "pp", "s", 2, 1), robot_ids=[0, 0]), PROV)
            assert st.count() == 1
            st.append(result(RunKey("p", "pp", "s", 2, 1)), PROV)
            assert st.count() == 2

    def test_single_writer_and_concurrent_reader(self, tmp_path: Path) -> None:
        path = tmp_path / "s.sqlite"
        with EpisodeStore(path) as st:
            st.append(result(RunKey("p", "pp", "s", 1, 0)), PROV)
            with pytest.raises(StoreError, match="another run"):
                EpisodeStore(path)
            with EpisodeStore(path, readonly=True) as ro:
                assert ro.count() == 1
        with EpisodeStore(path, readonly=True) as ro:  # after the writer closed
            assert ro.count() == 1
        with EpisodeStore(path) as st2:  # lock released
            assert st2.count() == 1

    def test_not_a_store(self, tmp_path: Path) -> None:
        bad = tmp_path / "bad.sqlite"
        bad.write_text("not sqlite at all, just text" * 100)
        with pytest.raises(StoreError):
            EpisodeStore(bad)


# -- harness --------------------------------------------------------------------------------


class TestHarness:
    def test_in_process_run_and_resume(self, tmp_path: Path) -> None:
        m = build_manifest(["a", "b"], 5, seed=1)
        log = tmp_path / "log"
        log.mkdir()
        fr = FakeRunner(robots=2, log_dir=str(log))
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            s1 = run_harness(m, runs("p", "q"), st, fr, workers=0, progress=False)
            assert (s1.total, s1.skipped, s1.ran, s1.failed) == (20, 0, 20, 0)
            assert st.count() == 40
            s2 = run_harness(m, runs("p", "q"), st, fr, workers=0, progress=False)
            assert (s2.skipped, s2.ran) == (20, 0)
            # a larger manifest runs only the new episodes
            m2 = build_manifest(["a", "b"], 6, seed=1)
            s3 = run_harness(m2, runs("p", "q"), st, fr, workers=0, progress=False)
            assert (s3.skipped, s3.ran) == (20, 4)
            assert st.count() == 48
        assert set(executions(log).values()) == {1}
        assert len(executions(log)) == 24

    def test_ctrl_c_after_a_store_append_is_counted(self, tmp_path: Path) -> None:
        """Ctrl-C landing between the store's append and the counters: the summary still
        agrees with the store (it used to undercount by one)."""
        m = build_manifest(["a"], 6, seed=1)

        class InterruptingStore(EpisodeStore):
            def append(
                self, result: EpisodeResult, provenance: Provenance, *a: Any, **kw: Any
            ) -> None:
                super().append(result, provenance, *a, **kw)
                if self.count() == 3:
                    raise KeyboardInterrupt

        with InterruptingStore(tmp_path / "s.sqlite") as st:
            s = run_harness(m, runs("p"), st, FakeRunner(), workers=0, progress=False)
            assert s.interrupted and st.count() == 3
            assert (s.ran, s.failed, len(s.episode_wall_s["p"])) == (3, 0, 3)

    def test_pool_matches_in_process(self, tmp_path: Path) -> None:
        m = build_manifest(["a", "b"], 4, seed=2)
        fr = FakeRunner()
        out = []
        for name, w in (("serial", 0), ("pool", 2)):
            with EpisodeStore(tmp_path / f"{name}.sqlite") as st:
                run_harness(m, runs("p", "q"), st, fr, workers=w, progress=False)
                out.append(
                    sorted(
                        (
                            r["planner"],
                            r["scenario"],
                            r["seed"],
                            r["robot"],
                            r["success"],
                            r["metrics"]["length"],
                        )
                        for r in st.iter_rows()
                    )
                )
        assert out[0] == out[1] and len(out[0]) == 16

    def test_planner_exception_is_a_failed_episode(self, tmp_path: Path) -> None:
        m = build_manifest(["a"], 6, seed=0)
        fr = FakeRunner(robots=3, raise_on=(("q", 2),))
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            s = run_harness(m, runs("p", "q"), st, fr, workers=2, progress=False)
            rows = list(st.iter_rows())
        assert (s.ran, s.failed) == (12, 1)
        bad = [r for r in rows if r["outcome"] == ERROR_OUTCOME]
        assert [(r["planner"], r["episode"], r["robot"]) for r in bad] == [
            ("q", 2, 0),
            ("q", 2, 1),
            ("q", 2, 2),
        ]
        assert all("fake planner crash on q episode 2" in r["error"] for r in bad)
        assert all(not r["success"] for r in bad)
        assert len(rows) == 36  # every other episode completed

    def test_worker_death_is_isolated(self, tmp_path: Path) -> None:
        m = build_manifest(["a"], 5, seed=0)
        fr = FakeRunner(die_on=(("p", 1),))
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            s = run_harness(m, runs("p", "q"), st, fr, workers=2, progress=False)
            rows = list(st.iter_rows())
        assert s.worker_crashes >= 1 and s.failed == 1 and s.ran == 10
        bad = [(r["planner"], r["episode"]) for r in rows if r["outcome"] == ERROR_OUTCOME]
        assert bad == [("p", 1)]
        assert WORKER_DIED in next(r["error"] for r in rows if r["outcome"] == ERROR_OUTCOME)
        assert len(rows) == 10

    def test_spawn_start_method(self, tmp_path: Path) -> None:
        m = build_manifest(["a"], 3, seed=0)
        with EpisodeStore(tmp_path / "s.sqlite") as st:
            s = run_harness(
                m, runs("p"), st, FakeRunner(), workers=2, progress=False, start_method="spawn"
            )
            assert s.ran == 3 and st.count() == 3

    def test_duplicate_planner_rejected(self, tmp_path: Path) -> None:
        with EpisodeStore(tmp_path / "s.sqlite") as st, pytest.raises(ConfigError):
            run_harness(
                build_manifest(["a"], 1),
                runs("p", "p"),
                st,
                FakeRunner(),
                workers=0,
                progress=False,
            )


KILL_SCRIPT = """
import sys
from navkit.evaluation.harness import PlannerRun, run_harness
from navkit.evaluation.manifest import build_manifest
from navkit.evaluation.provenance import Provenance, collect_provenance
from navkit.evaluation.store import EpisodeStore
from navkit.evaluation.testing import FakeRunner

if __name__ == "__main__":
    store, log = sys.argv[1], sys.argv[2]
    prov = collect_provenance(object(), object())
    runs = [PlannerRun(p, "pp", prov) for p in ("p", "q", "r")]
    with EpisodeStore(store) as st:
        run_harness(build_manifest(["a", "b"], 10, seed=5), runs, st,
                    FakeRunner(log_dir=log, sleep_s=0.05), workers=2, progress=False)
"""


def test_sigkill_halfway_then_resume(tmp_path: Path) -> None:
    """A run killed with SIGKILL (whole process group, workers included) once the store has
    some episodes, then rerun: finishes every episode exactly once in the store, and no
    episode stored before the kill runs again."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT))
    store_path, log = tmp_path / "s.sqlite", tmp_path / "log"
    log.mkdir()
    proc = subprocess.Popen(
        [sys.executable, str(script), str(store_path), str(log)], start_new_session=True
    )
    stored_before: list[tuple[object, ...]] = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if store_path.exists():
                try:
                    with EpisodeStore(store_path, readonly=True) as ro:
                        if ro.count() >= 15:
                            break
                except (StoreError, sqlite3.Error):
                    pass
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    with EpisodeStore(store_path) as st:
        stored_before = stored_keys(st)
        assert 15 <= len(stored_before) < 60
        s = run_harness(
            build_manifest(["a", "b"], 10, seed=5),
            runs("p", "q", "r"),
            st,
            FakeRunner(log_dir=str(log)),
            workers=2,
            progress=False,
        )
        after = stored_keys(st)
    assert s.skipped == len(stored_before) and s.ran == 60 - len(stored_before)
    assert len(after) == len(set(after)) == 60
    assert set(stored_before) <= set(after)
    ex = executions(log)
    for p, f, sc, seed, ep, _ in stored_before:
        tok = key_token(RunKey(str(p), str(f), str(sc), int(seed), int(ep)))  # type: ignore[call-overload]
        assert ex[tok] == 1, "an episode stored before the kill was run again"
    assert len(ex) == 60


# -- CLI ------------------------------------------------------------------------------------


def cli_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_compare_parser(parser.add_subparsers())
    return parser.parse_args(["compare", *argv])


class TestCompareCli:
    def test_planner_list_splitting(self) -> None:
        assert split_planner_list("a,teb:solver=ipopt,horizon=30,b") == [
            "a",
            "teb:solver=ipopt,horizon=30",
            "b",
        ]
        with pytest.raises(ConfigError, match="does not follow"):
            split_planner_list("solver=ipopt,a")
        assert canonical_spec("teb: horizon=3 ,solver=ipopt") == "teb:horizon=3,solver=ipopt"

    @pytest.mark.parametrize(
        ("argv", "needle"),
        [
            (["--planners", "nosuch"], "known planners are"),
            (["--planners", "straight", "--scenarios", "nosuch"], "known families are"),
            (["--planners", "straight:nosuch=1"], "known keys are"),
            (["--planners", "straight", "--follower", "nosuch"], "known followers are"),
            (["--planners", "straight", "--episodes", "0"], "--episodes"),
        ],
    )
    def test_bad_input_is_one_line_exit_2(
        self, tmp_path: Path, argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
    ) -> None:
        rc = run_compare(cli_args(*argv, "--out", str(tmp_path), "--no-progress"))
        err = capsys.readouterr().err.strip()
        assert rc == 2
        assert len(err.splitlines()) == 1 and needle in err and err.startswith("navkit: error")
        assert not (tmp_path / "episodes.sqlite").exists()

    def test_fake_run_writes_tables_and_reruns_other_configs(
        self, tmp_path: Path, capsys: pytest.CaptureFixture[str]
    ) -> None:
        argv = [
            "--planners",
            "straight,straight:spacing=0.1",
            "--scenarios",
            "empty,static16",
            "--episodes",
            "6",
            "--out",
            str(tmp_path),
            "--workers",
            "0",
            "--no-progress",
        ]
        assert run_compare(cli_args(*argv), runner=FakeRunner()) == 0
        out = capsys.readouterr().out
        assert "SUCC [95% CI]" in out and "paired tests against straight" in out
        for name in ("table.csv", "table.md", "table.tex", "table_pairwise.csv"):
            assert (tmp_path / name).stat().st_size > 0
        # same command again: everything resumed, same table
        assert run_compare(cli_args(*argv), runner=FakeRunner()) == 0
        captured = capsys.readouterr()
        assert "0 episodes run, 24 already in the store" in captured.err
        assert "rerun" not in captured.err
        assert captured.out == out
        # episodes stored with another configuration of the same spec are rerun, not reused
        with EpisodeStore(tmp_path / "episodes.sqlite") as st:
            st._conn.execute("UPDATE episodes SET identity='old' WHERE planner='straight'")
            st._conn.execute("UPDATE provenance SET config_hash='0000'")
        argv2 = [a if a != "straight,straight:spacing=0.1" else "straight" for a in argv]
        assert run_compare(cli_args(*argv2), runner=FakeRunner()) == 0
        err = capsys.readouterr().err
        assert "12 episodes rerun: straight configuration or checkpoint changed" in err
        assert "12 episodes run, 0 already in the store" in err
        with EpisodeStore(tmp_path / "episodes.sqlite", readonly=True) as st:
            assert st.count() == 24  # replaced, not duplicated
            assert "old" not in {r["identity"] for r in st.iter_rows()}

    def test_real_core_end_to_end(self, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
        rc = run_compare(
            cli_args(
                "--planners",
                "straight",
                "--scenarios",
                "empty",
                "--episodes",
                "2",
                "--out",
                str(tmp_path),
                "--workers",
                "0",
                "--no-progress",
            )
        )
        assert rc == 0
        with EpisodeStore(tmp_path / "episodes.sqlite", readonly=True) as st:
            rows = list(st.iter_rows())
        assert len(rows) == 2
        assert all(r["outcome"] == "success" for r in rows)  # straight line, empty arena
        assert all(r["metrics"]["length"] > 3.0 and r["n_plans"] >= 1 for r in rows)
        assert "empty" in capsys.readouterr().out


# -- scenario variants and reports ------------------------------------------------------------


def test_scenario_variants_share_scenes_and_override_the_robot() -> None:
    from navkit.scenarios import resolve_scenario

    base = build_manifest(["static16"], 3, seed=2)
    fast = build_manifest(["static16@max_speed=0.4"], 3, seed=2)
    assert [e.seed for e in base] == [e.seed for e in fast]
    sc0 = resolve_scenario("static16", base.entries[0].seed)
    sc = resolve_scenario("static16@max_speed=0.4", base.entries[0].seed)
    assert sc.robot.max_speed == 0.4 and sc0.robot.max_speed == 0.6
    assert sc.circles == sc0.circles and sc.robots == sc0.robots
    with pytest.raises(ConfigError, match="known keys"):
        resolve_scenario("static16@maxspeed=0.4", 1)


def test_reports_small_with_unavailable_methods(tmp_path: Path) -> None:
    """The report builds with stand-in planners, lists unavailable ones instead of
    crashing, puts the paper's numbers beside ours, and a second run only redraws."""
    import dataclasses

    from navkit.evaluation import reports as rp

    t1, _, t3, *_ = rp.default_tables()
    tables = (
        dataclasses.replace(
            t1,
            methods={"PathRL": "straight", "PPO": "nosuch_ppo", "TEB": "straight:spacing=0.1"},
            scenarios=("empty", "static16"),
        ),
        dataclasses.replace(
            t3, methods={"PathRL": "straight"}, scenarios=("empty", "long_routes_nosuch")
        ),
    )
    cfg = rp.ReportConfig(
        episodes=3,
        speed_episodes=2,
        long_episodes=2,
        tables=tables,
        speed_models={"PathRL": "straight", "SAC": "nosuch_sac"},
        speed_scenarios=("empty",),
        speeds=(0.2, 0.4),
        trajectory_seeds=1,
        gallery_max=1,
    )
    out, cache = tmp_path / "reports", tmp_path / "cache"
    res = rp.build_reports(cfg, out, cache, workers=0, progress=False)
    assert set(res["availability"].missing) == {"nosuch_ppo", "nosuch_sac"}
    assert [lg.ran for lg in res["logs"]] == [12, 2, 4]
    assert res["replay_mismatches"] == 0  # failures replay to the stored outcome
    page = (out / "README.md").read_text()
    assert "`nosuch_ppo`: UnknownIdError" in page and "long_routes_nosuch" in page
    assert "| Static (16 obstacles) | PathRL | 3 |" in page
    assert "| 0.985 |" in page  # the paper's SUCC of PathRL on static16, beside ours
    for name in (
        "table1.csv",
        "table1.tex",
        "table3.md",
        "speed_robustness.png",
        "speed_robustness.csv",
        "timing.json",
        "provenance.json",
    ):
        assert (out / name).stat().st_size > 0
    assert len(list((out / "trajectories").glob("*.png"))) == 4  # 2 scenes x 2 methods
    first = {n: (out / n).read_text() for n in ("table1.csv", "table3.csv", "speed_robustness.csv")}
    res2 = rp.build_reports(cfg, out, cache, workers=0, progress=False, figures=False)
    assert [lg.ran for lg in res2["logs"]] == [0, 0, 0]
    assert first == {n: (out / n).read_text() for n in first}  # same numbers from the cache


def test_failure_gallery_removes_images_an_earlier_build_left(tmp_path: Path) -> None:
    from navkit.evaluation import reports as rp

    old = tmp_path / "failures" / "timeout" / "PPO_static16_7.png"
    old.parent.mkdir(parents=True)
    old.write_bytes(b"png")
    keep = tmp_path / "failures" / "notes.txt"  # not a gallery image
    keep.write_text("x")
    listed, mismatches = rp.failure_gallery([], {}, 8, tmp_path / "failures", {})
    assert listed == [] and mismatches == 0
    assert not old.exists() and not old.parent.exists() and keep.exists()


def test_failure_gallery_draws_the_same_images_on_two_workers(tmp_path: Path) -> None:
    """The gallery's replays run in worker processes: the failure list, the replay check and
    every image's bytes are those of the same gallery drawn in this process."""
    from navkit.evaluation import reports as rp

    rows = [
        {
            "planner": planner,
            "follower": "pure_pursuit",
            "scenario": "static16",
            "seed": seed,
            "episode": seed,
            "robot": 0,
            "success": False,
            "outcome": outcome,
        }
        for seed in range(3)
        for planner, outcome in (
            ("straight", "collision_static"),
            ("straight:spacing=0.1", "timeout"),
        )
    ]
    built = {}
    for workers in (0, 2):
        out = tmp_path / f"w{workers}" / "failures"
        listed, mismatches = rp.failure_gallery(rows, {"straight": "Straight"}, 2, out, {}, workers)
        images = {p.relative_to(out): p.read_bytes() for p in sorted(out.glob("*/*.png"))}
        built[workers] = (listed, mismatches, images)
    listed, mismatches, images = built[0]
    assert built[2] == built[0]
    assert len(listed) == 6 and len(images) == 4  # at most 2 per cause x planner x scenario
    assert mismatches == 2  # the straight line collides; the stored "timeout" does not replay
    assert [x["replay_matches"] for x in listed if x["image"]] == [True, True, False, False]


def test_report_skip_lists_the_skipped_planners_and_rejects_unknown_ids() -> None:
    from navkit.evaluation import reports as rp

    from navkit.registry import UnknownIdError

    av = rp.check_availability(
        ["straight", "straight:spacing=0.1", "ompl"], ["empty"], None, skip=("straight",)
    )
    assert set(av.missing) == {"straight", "straight:spacing=0.1"}
    assert all("skipped (--skip)" in why for why in av.missing.values())
    assert set(av.runs) == {"ompl"}
    with pytest.raises(UnknownIdError, match="nosuch"):
        rp.check_availability(["straight"], ["empty"], None, skip=("nosuch",))


@pytest.mark.slow
def test_cli_sigkill_halfway_then_resume(tmp_path: Path) -> None:
    """``navkit compare`` on the real simulator, killed with SIGKILL once the store has some
    episodes, then run again: it reports the stored episodes as resumed, runs only the rest,
    and the stored rows from before the kill are untouched (same finish timestamps)."""
    argv = [
        sys.executable,
        "-m",
        "navkit.cli",
        "compare",
        "--planners",
        "straight,straight:spacing=0.1",
        "--scenarios",
        "empty,static16",
        "--episodes",
        "12",
        "--workers",
        "2",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    store_path = tmp_path / "episodes.sqlite"
    proc = subprocess.Popen(
        argv, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                with EpisodeStore(store_path, readonly=True) as ro:
                    if ro.count() >= 8:
                        break
            except (StoreError, sqlite3.Error):
                pass
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    with EpisodeStore(store_path, readonly=True) as ro:
        before = {
            tuple(r[k] for k in ("planner", "scenario", "seed", "robot")): r["finished_at"]
            for r in ro.iter_rows()
        }
    assert 8 <= len(before) < 48
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{48 - len(before)} episodes run, {len(before)} already in the store" in done.stderr
    with EpisodeStore(store_path, readonly=True) as ro:
        rows = list(ro.iter_rows())
    after = {
        tuple(r[k] for k in ("planner", "scenario", "seed", "robot")): r["finished_at"]
        for r in rows
    }
    assert len(rows) == len(after) == 48
    assert all(after[k] == t for k, t in before.items())
    assert "SUCC [95% CI]" in done.stdout


def test_real_core_same_results_in_pool_and_in_process(tmp_path: Path) -> None:
    """Same seeds, same numbers: the simulator's per-episode results do not depend on the
    worker count or on which episodes a worker ran before."""
    from navkit.evaluation.harness import CoreRunner

    m = build_manifest(["static16", "dyn4x4"], 3, seed=4)
    prov = collect_provenance(object(), object())
    out = []
    for name, w in (("serial", 0), ("pool", 2)):
        with EpisodeStore(tmp_path / f"{name}.sqlite") as st:
            s = run_harness(
                m,
                [PlannerRun("straight", "pure_pursuit", prov)],
                st,
                CoreRunner(),
                workers=w,
                progress=False,
            )
            assert s.failed == 0
            out.append(
                sorted(
                    (
                        r["scenario"],
                        r["seed"],
                        r["robot"],
                        r["outcome"],
                        sorted(
                            (k, v) for k, v in r["metrics"].items() if not k.startswith("latency")
                        ),
                    )
                    for r in st.iter_rows()
                )
            )
    assert out[0] == out[1] and len(out[0]) == 6


def test_report_wall_estimate_scales_cached_episode_times() -> None:
    from navkit.evaluation.reports import estimate_wall

    def rows(planner: str, scen: str, walls: list[float], robots: int = 1) -> list[dict]:
        return [
            {"planner": planner, "scenario": scen, "seed": 10 + i, "episode": i, "wall_s": w}
            for i, w in enumerate(walls)
            for _ in range(robots)  # robot rows of one episode share its wall time
        ]

    main = rows("a", "static16", [1.0, 3.0]) + rows("b", "agents8", [10.0], robots=8)
    lng = rows("a", "long_routes", [4.0])
    est = estimate_wall([("main", main), ("long", lng)], workers=2, sizes=(100, 1000))
    # (2 s + 10 s) x E + 4 s x max(20, E // 10), over 2 workers
    assert est["100"] == pytest.approx((12 * 100 + 4 * 20) / 2)
    assert est["1000"] == pytest.approx((12 * 1000 + 4 * 100) / 2)


def test_a_new_checkpoint_is_a_new_configuration(tmp_path: Path) -> None:
    """Retrained weights at the same path change the config hash (planners without weights
    keep theirs), and a report cache drops the old model's episodes instead of reusing them."""

    class Learned:
        def __init__(self, weights: str) -> None:
            self.checkpoint_hash = weights

    a, b = collect_provenance(Learned("w1"), object()), collect_provenance(Learned("w2"), object())
    assert a.config_hash != b.config_hash and a.checkpoint_hash == "w1"
    assert collect_provenance(object(), object()).config_hash == PROV.config_hash
    m = build_manifest(["a"], 3, seed=1)
    with EpisodeStore(tmp_path / "s.sqlite") as st:
        run_harness(m, [PlannerRun("p", "f", a)], st, FakeRunner(), workers=0, progress=False)
        run_harness(m, [PlannerRun("q", "f", a)], st, FakeRunner(), workers=0, progress=False)
        assert st.drop_other_configs("p", "f", a.config_hash) == 0
        assert st.drop_other_configs("p", "f", b.config_hash) == 3
        assert st.done_episodes("p", "f") == set() and len(st.done_episodes("q", "f")) == 3


def test_speed_sweep_drives_each_point_at_its_speed(tmp_path: Path) -> None:
    """Each point of the speed figure is run at its own maximum speed (a 0.2 m/s policy that
    kept its training speed would give a flat curve)."""
    import dataclasses

    from navkit.evaluation import reports as rp

    t1 = rp.default_tables()[0]
    cfg = rp.ReportConfig(
        episodes=1,
        speed_episodes=1,
        tables=(dataclasses.replace(t1, methods={"PathRL": "straight"}, scenarios=("empty",)),),
        speed_models={"PathRL": rp.SPEED_MODELS["PathRL"]},
        speed_scenarios=("empty",),
        speeds=(0.2, 0.4),
        trajectory_seeds=1,
        gallery_max=1,
    )
    rp.build_reports(cfg, tmp_path / "out", tmp_path / "cache", workers=0, progress=False)
    with EpisodeStore(tmp_path / "cache" / "main.sqlite", readonly=True) as st:
        time_at = {
            r["scenario"]: r["metrics"]["time"]
            for r in st.iter_rows()
            if r["planner"] == rp.SPEED_MODELS["PathRL"] and r["outcome"] == "success"
        }
    slow, fast = time_at["empty@max_speed=0.2"], time_at["empty@max_speed=0.4"]
    assert fast < 0.6 * slow  # twice the speed on the same scene: about half the time
