"""Content identity of stored episodes: a changed input never reuses an old row.

Each test is one defect class of the results store: an edited scene file, an error row taken
for a result, a store from before content identity, a replacement interrupted half-way, the
code version, and output files left over from an earlier, larger run.
"""

from __future__ import annotations

import argparse
import csv
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from navkit.evaluation.compare_cli import add_compare_parser, run_compare
from navkit.evaluation.harness import PlannerRun, plan_work, run_harness
from navkit.evaluation.manifest import build_manifest, scene_hash
from navkit.evaluation.provenance import code_modules, collect_provenance
from navkit.evaluation.store import (
    ERROR_OUTCOME,
    SCHEMA_VERSION,
    EpisodeResult,
    EpisodeStore,
    RobotResult,
    RunKey,
    StoreError,
)
from navkit.evaluation.testing import FakeRunner

from navkit.io import source_digest

PROV = collect_provenance(object(), object())

SCENE = """\
robots:
  - start: [1.0, 1.5, 0.0]
    goal: [{gx}, 1.5, 0.0]
arena: [7.0, 3.0]
time_limit: 20.0
"""


def cli_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_compare_parser(parser.add_subparsers())
    return parser.parse_args(["compare", *argv])


def lengths(store_path: Path) -> list[float]:
    with EpisodeStore(store_path, readonly=True) as st:
        return [r["metrics"]["length"] for r in st.iter_rows()]


def test_edited_scene_file_reruns_and_changes_the_numbers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same command after editing the scene file reruns its episodes (saying why) and
    the table shows the new scene's numbers, not the old ones."""
    scene, out = tmp_path / "my_scene.yaml", tmp_path / "out"
    scene.write_text(SCENE.format(gx=4.0))
    argv = ["--planners", "straight", "--scenarios", str(scene), "--episodes", "2"]
    argv += ["--out", str(out), "--workers", "0", "--no-progress"]
    assert run_compare(cli_args(*argv)) == 0
    first = lengths(out / "episodes.sqlite")
    capsys.readouterr()
    scene.write_text(SCENE.format(gx=6.0))  # same path, goal 2 m farther
    assert run_compare(cli_args(*argv)) == 0
    err = capsys.readouterr().err
    assert f"2 episodes rerun: scene file {scene} changed" in err
    assert "2 episodes run, 0 already in the store" in err
    second = lengths(out / "episodes.sqlite")
    assert len(first) == len(second) == 2  # replaced, not added
    assert min(second) > max(first) + 1.5  # the 2 m longer route was driven
    table = list(csv.DictReader((out / "table.csv").open()))
    assert float(table[0]["len"]) == pytest.approx(float(np.mean(second)))
    # unchanged file: nothing reruns
    assert run_compare(cli_args(*argv)) == 0
    assert "0 episodes run, 2 already in the store" in capsys.readouterr().err


def test_scene_hash_is_content_for_files_and_name_for_families(tmp_path: Path) -> None:
    a = tmp_path / "a.yaml"
    a.write_text(SCENE.format(gx=4.0))
    h1 = scene_hash(str(a))
    assert scene_hash(str(a)) == h1
    a.write_text(SCENE.format(gx=4.0) + "# a comment changes the bytes\n")
    assert scene_hash(str(a)) != h1
    assert scene_hash("static16") != scene_hash("static16@max_speed=0.4")
    assert scene_hash("static16@max_speed=0.4") == scene_hash("static16@max_speed=0.4")


def test_error_rows_are_not_done_and_not_counted(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Episodes that ended in an error are rerun by the next run, are left out of N and SUCC,
    and make the command say so (exit 1) instead of passing for results."""
    argv = ["--planners", "straight", "--scenarios", "empty", "--episodes", "4"]
    argv += ["--out", str(tmp_path), "--workers", "0", "--no-progress"]
    crashing = FakeRunner(raise_on=(("straight", 1), ("straight", 3)))
    assert run_compare(cli_args(*argv), runner=crashing) == 1
    cap = capsys.readouterr()
    assert "2 episode(s) ended in an error and are not counted" in cap.err
    log_text = (tmp_path / "errors.log").read_text()
    assert log_text.count("fake planner crash on straight episode") == 2
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    assert (rows[0]["n"], rows[0]["n_not_counted"]) == ("2", "2")
    assert "+2 not counted" in cap.out
    log = tmp_path / "log"
    log.mkdir()
    assert run_compare(cli_args(*argv), runner=FakeRunner(log_dir=str(log))) == 0
    err = capsys.readouterr().err
    assert "2 episodes rerun: an earlier attempt ended in an error" in err
    assert len(list(log.iterdir())) == 2  # only the two failed episodes ran again
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    assert (rows[0]["n"], rows[0]["n_not_counted"]) == ("4", "0")
    assert not (tmp_path / "errors.log").exists()  # the earlier run's log is not left behind
    with EpisodeStore(tmp_path / "episodes.sqlite", readonly=True) as st:
        assert st.count() == 4
        assert all(r["outcome"] != ERROR_OUTCOME for r in st.iter_rows())


V1_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE provenance (id INTEGER PRIMARY KEY, hash TEXT NOT NULL UNIQUE,
    navkit_version TEXT, git_commit TEXT, git_dirty INTEGER, config_hash TEXT NOT NULL,
    checkpoint_hash TEXT, data TEXT NOT NULL);
CREATE TABLE episodes (planner TEXT NOT NULL, follower TEXT NOT NULL, scenario TEXT NOT NULL,
    seed INTEGER NOT NULL, episode INTEGER NOT NULL, robot INTEGER NOT NULL,
    outcome TEXT NOT NULL, success INTEGER NOT NULL, error TEXT, metrics TEXT NOT NULL,
    latency_mean REAL, latency_p95 REAL, n_plans INTEGER NOT NULL, latencies BLOB,
    wall_s REAL, finished_at REAL NOT NULL,
    provenance_id INTEGER NOT NULL REFERENCES provenance(id),
    PRIMARY KEY (planner, follower, scenario, seed, episode, robot));
INSERT INTO meta VALUES ('schema_version', '1');
"""


def test_schema_1_store_is_migrated_and_its_episodes_rerun(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    m = build_manifest(["a"], 3, seed=0)
    conn = sqlite3.connect(path)
    conn.executescript(V1_SCHEMA)
    conn.execute(
        "INSERT INTO provenance VALUES (1, 'h', '0.1', NULL, NULL, ?, NULL, '{}')",
        (PROV.config_hash,),
    )
    for e in m:
        conn.execute(
            "INSERT INTO episodes VALUES ('p', 'f', 'a', ?, ?, 0, 'success', 1, NULL, '{}', "
            "NULL, NULL, 0, NULL, 0.1, 0.0, 1)",
            (e.seed, e.episode),
        )
    conn.commit()
    conn.close()
    with pytest.raises(StoreError, match="schema version 1"):
        EpisodeStore(path, readonly=True)
    with EpisodeStore(path) as st:
        assert st._conn.execute("SELECT value FROM meta").fetchone()[0] == str(SCHEMA_VERSION)
        wp = plan_work(m, [PlannerRun("p", "f", PROV)], st)
        assert wp.done == 0 and len(wp.todo) == 3
        assert set(wp.stale.values()) == {"stored before content identity (store schema 1)"}
        s = run_harness(
            m, [PlannerRun("p", "f", PROV)], st, FakeRunner(), workers=0, progress=False
        )
        assert (s.ran, s.skipped) == (3, 0) and st.count() == 3
        assert all(r["identity"] for r in st.iter_rows())
    with EpisodeStore(path, readonly=True) as ro:  # now a schema-2 store
        assert ro.count() == 3


def test_failed_replacement_keeps_the_old_rows(tmp_path: Path) -> None:
    """Replacing a stale episode is one transaction: if writing the new rows fails, the old
    ones are still there (a crash at any instant leaves one complete version)."""
    k = RunKey("p", "f", "a", 1, 0)
    good = EpisodeResult(k, [RobotResult(0, "success", True, {"length": 1.0})], 0.1)
    bad = EpisodeResult(
        k, [RobotResult(0, "success", True, {"length": 2.0}) for _ in range(2)], 0.1
    )  # two rows for robot 0: the second insert violates the key
    with EpisodeStore(tmp_path / "s.sqlite") as st:
        st.append(good, PROV)
        with pytest.raises(StoreError):
            st.append(bad, PROV, replace=True)
        assert [r["metrics"]["length"] for r in st.iter_rows()] == [1.0]
        st.append(
            EpisodeResult(k, [RobotResult(0, "success", True, {"length": 3.0})], 0.1),
            PROV,
            replace=True,
        )
        assert [r["metrics"]["length"] for r in st.iter_rows()] == [3.0]


def test_code_version_ignores_docstrings_and_follows_lazy_imports(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text('"""Doc."""\n\ndef f(x):\n    return x + 1  # add one\n')
    b.write_text('"""Other doc."""\n\n\ndef f(x):\n    """f."""\n    return x + 1\n')
    c.write_text('"""Doc."""\n\ndef f(x):\n    return x + 2\n')
    assert source_digest(a) == source_digest(b)  # docstrings, comments, blank lines
    assert source_digest(a) != source_digest(c)  # a change in behaviour
    mods = code_modules(("navkit.sim",))
    # "module:Class" strings (the agent models) are followed; the registry is not, so a new
    # planner does not rerun the others, and no planner's module is part of the simulator's
    assert "navkit.crowds.orca" in mods and "navkit.robot" in mods
    assert "navkit.registry" not in mods
    assert not any(m.startswith(("navkit.planners.", "navkit.learned.")) for m in mods)
    assert collect_provenance(object(), object()).code_hash == PROV.code_hash


def test_outputs_describe_exactly_this_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A one-planner run after a two-planner run into the same folder leaves no pairwise
    table of the earlier run, and its table lists only its own planner and episodes."""
    base = ["--scenarios", "empty", "--out", str(tmp_path), "--workers", "0", "--no-progress"]
    two = ["--planners", "straight,straight:spacing=0.1", "--episodes", "4", *base]
    assert run_compare(cli_args(*two), runner=FakeRunner()) == 0
    assert (tmp_path / "table_pairwise.csv").exists() and (tmp_path / "table_pairwise.md").exists()
    capsys.readouterr()
    one = ["--planners", "straight", "--episodes", "2", *base]
    assert run_compare(cli_args(*one), runner=FakeRunner()) == 0
    assert not (tmp_path / "table_pairwise.csv").exists()
    assert not (tmp_path / "table_pairwise.md").exists()
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    assert [(r["planner"], r["n"]) for r in rows] == [("straight", "2")]
    assert "table_pairwise" not in capsys.readouterr().out


def test_a_map_scene_is_identified_by_its_map_files(tmp_path):
    """Editing a map file (here its YAML) changes the scene's identity, as a scene file's
    bytes do."""
    import shutil

    from navkit.evaluation.manifest import scene_hash

    from navkit.maps import map_files
    from navkit.scenarios import make_scenario, save_scenario

    sc = make_scenario("office", 0)
    assert sc.map
    files = map_files(sc.map)
    for f in files:
        shutil.copy(f, tmp_path / f.name)
    scene = tmp_path / "scene.yaml"
    save_scenario(sc.__class__(**{**sc.__dict__, "map": str(tmp_path / files[0].name)}), scene)
    before = scene_hash(str(scene))
    assert scene_hash(str(scene)) == before  # stable
    yaml_file = tmp_path / files[0].name
    yaml_file.write_text(yaml_file.read_text() + "# edited\n")  # same map, other bytes
    assert scene_hash(str(scene)) != before


def test_git_state_ignores_the_generated_reports_folder(tmp_path: Path) -> None:
    """A report build rewrites reports/ itself: an edit there keeps the checkout clean, an
    edit anywhere else (asked from a subfolder, as the installed package asks) makes it
    dirty."""
    import shutil
    import subprocess

    from navkit.evaluation.provenance import git_state

    if shutil.which("git") is None:
        pytest.skip("git is not installed")

    def git(*args: str) -> None:
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    (tmp_path / "reports").mkdir()
    (tmp_path / "pkg").mkdir()
    (tmp_path / "reports" / "table1.md").write_text("old\n")
    (tmp_path / "pkg" / "code.py").write_text("x = 1\n")
    git("init", "-q")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    commit, dirty = git_state(tmp_path / "pkg")
    assert commit is not None and len(commit) == 40 and dirty is False
    (tmp_path / "reports" / "table1.md").write_text("new\n")
    assert git_state(tmp_path / "pkg") == (commit, False)
    (tmp_path / "code_at_top.py").write_text("y = 2\n")  # untracked: not counted
    assert git_state(tmp_path / "pkg") == (commit, False)
    (tmp_path / "pkg" / "code.py").write_text("x = 2\n")
    assert git_state(tmp_path / "reports") == (commit, True)
