"""Bad input at the command line: one line naming the problem, exit 2, before any work runs.

One test per defect class: output paths, seeds, scene files, checkpoints, training configs,
``navkit check all``, closed pipes, unexpected errors, entry-point listings.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from navkit.learned.model_store import METADATA_FILE, model_folder

import navkit.planning
import navkit.sim
from navkit import cli
from navkit.scenarios import make_scenario, save_scenario


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def _assert_one_line(rc: int, err: str, needle: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    assert err.count("\n") == 1, err
    assert needle in err, err


@pytest.fixture
def no_episode(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail the test if an episode starts: refusals must come before any work."""

    def boom(*a: object, **k: object) -> None:
        raise AssertionError("an episode ran before the input was refused")

    monkeypatch.setattr(navkit.sim, "run_episode", boom)


# -- output paths ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("flag", "path", "needle"),
    [
        ("--plot", "nodir/x.png", "directory 'nodir' does not exist"),
        ("--plot", "afile/x.png", "'afile' is a file, not a directory"),
        ("--plot", "x.xyz", "unknown file type '.xyz'"),
        ("--plot", "noext", "unknown file type '(none)'"),
        ("--plot", "adir", "is a directory; give a file name"),
        ("--gif", "nodir/x.gif", "directory 'nodir' does not exist"),
        ("--gif", "x.png", "unknown file type '.png'; use one of .gif"),
    ],
)
def test_output_paths_are_checked_before_the_episode(
    tmp_path, monkeypatch, capsys, no_episode, flag, path, needle
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    argv = ["run", "--planner", "straight", "--scenario", "empty", flag, path]
    rc, _, err = _run(argv, capsys)
    _assert_one_line(rc, err, needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"]  # nothing written


def test_plot_writes_exactly_the_named_file(tmp_path, capsys):
    target = tmp_path / "ep.svg"
    rc, out, _ = _run(
        ["run", "--planner", "straight", "--scenario", "empty", "--plot", str(target)], capsys
    )
    assert rc == 0
    assert target.read_text().lstrip().startswith("<?xml")  # an SVG, not ep.svg.png
    assert f"plot written to {target}" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ep.svg"]


@pytest.mark.parametrize("argv", [["--seed", "-1"], ["--seed", "x"], ["--gif-every", "0"]])
def test_bad_numbers_are_refused(capsys, no_episode, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(["run", "--planner", "straight", "--scenario", "empty", *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert "Traceback" not in err and f"argument {argv[0]}" in err


# -- scene files -----------------------------------------------------------------------------


def _scene_file(tmp_path: Path, edit: str = "") -> Path:
    p = tmp_path / "scene.yaml"
    save_scenario(make_scenario("static4", 1), p)
    p.write_text(p.read_text() + edit)
    return p


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ("seed: 5\n", "duplicate key 'seed'"),
        ("\x00\x01", "not a text file"),
    ],
)
def test_scene_file_problems_are_one_line(tmp_path, capsys, no_episode, edit, needle):
    p = _scene_file(tmp_path, edit)
    rc, _, err = _run(["run", "--planner", "straight", "--scenario", str(p)], capsys)
    _assert_one_line(rc, err, needle)


def test_binary_and_oversized_scene_files(tmp_path, capsys, no_episode):
    b = tmp_path / "bin.yaml"
    b.write_bytes(bytes([0xD6, 0xFF, 0x80]) * 50)
    rc, _, err = _run(["run", "--planner", "straight", "--scenario", str(b)], capsys)
    _assert_one_line(rc, err, "is not a UTF-8 text file")
    p = _scene_file(tmp_path)
    p.write_text(p.read_text().replace("time_limit: 60.0", "time_limit: 1.0e+12"))
    rc, _, err = _run(["run", "--planner", "straight", "--scenario", str(p)], capsys)
    _assert_one_line(rc, err, "time_limit: must be in (0, 3600] s")


# -- checkpoints -----------------------------------------------------------------------------


def _model_copy(tmp_path: Path, name: str, source: str) -> Path:
    """A copy of the shipped model folder ``source`` (e.g. ``ppo/default``)."""
    dst = tmp_path / name
    shutil.copytree(model_folder(source), dst)
    return dst


def _checkpoint_cases(tmp_path: Path) -> list[tuple[str, str]]:
    pathrl = model_folder("pathrl/default")
    full = (pathrl / "model.zip").read_bytes()
    (tmp_path / "adir").mkdir()
    empty = _model_copy(tmp_path, "pathrl_empty", "pathrl/default")
    (empty / "model.zip").write_bytes(b"")
    cut = _model_copy(tmp_path, "pathrl_truncated", "pathrl/default")
    (cut / "model.zip").write_bytes(full[:1000])
    bad_json = _model_copy(tmp_path, "pathrl_badjson", "pathrl/default")
    (bad_json / METADATA_FILE).write_text("{")
    bare = _model_copy(tmp_path, "pathrl_bare", "pathrl/default")
    (bare / METADATA_FILE).unlink()
    unknown = _model_copy(tmp_path, "pathrl_unknown_key", "pathrl/default")
    meta = (unknown / METADATA_FILE).read_text()
    (unknown / METADATA_FILE).write_text(meta.replace('"command"', '"comand"', 1))
    ppo = model_folder("ppo/default")
    vel_empty = _model_copy(tmp_path, "ppo_empty", "ppo/default")
    (vel_empty / "model.zip").write_bytes(b"")
    vel_json = _model_copy(tmp_path, "ppo_badjson", "ppo/default")
    (vel_json / METADATA_FILE).write_text("{not json")
    vel_list = _model_copy(tmp_path, "ppo_list", "ppo/default")
    (vel_list / METADATA_FILE).write_text("[1, 2]")
    return [
        (f"pathrl:checkpoint={empty}", "is empty (0 bytes)"),
        (f"pathrl:checkpoint={cut / 'model.zip'}", "not a readable zip file (1000 bytes"),
        (f"pathrl:checkpoint={tmp_path / 'adir'}", "is a directory without model.zip"),
        (f"pathrl:checkpoint={tmp_path / 'none.zip'}", "does not exist"),
        ("pathrl:checkpoint=nonexistent", "'nonexistent' does not exist"),
        (f"pathrl:checkpoint={bad_json}", "is not valid JSON"),
        (f"pathrl:checkpoint={bare}", "no metadata file"),
        (f"pathrl:checkpoint={unknown}", "unknown key(s) ['comand']"),
        (f"pathrl:checkpoint={ppo / 'model.zip'}", "was trained as 'ppo', not 'pathrl'"),
        (f"ppo:checkpoint={pathrl}", "was trained as 'pathrl', not 'ppo'"),
        ("ppo:checkpoint=pathrl/default", "was trained as 'pathrl', not 'ppo'"),
        (f"ppo:checkpoint={vel_empty}", "is empty (0 bytes)"),
        (f"ppo:checkpoint={vel_json}", "is not valid JSON"),
        (f"ppo:checkpoint={vel_list}", "must hold a JSON object, got list"),
        (f"sac:checkpoint={ppo}", "was trained as 'ppo', not 'sac'"),
    ]


def test_broken_checkpoints_are_one_line(tmp_path, capsys, no_episode):
    for spec, needle in _checkpoint_cases(tmp_path):
        rc, _, err = _run(["run", "--planner", spec, "--scenario", "empty"], capsys)
        _assert_one_line(rc, err, needle)


# -- training configs and budgets ------------------------------------------------------------


@pytest.mark.parametrize("algo", ["pathrl", "ppo"])
def test_training_config_problems_are_one_line(tmp_path, capsys, algo):
    cases = {
        "notyaml.yaml": ("a: [1,\n", "not valid YAML"),
        "list.yaml": ("- 1\n- 2\n", "top level must be a mapping"),
        "dup.yaml": ("env: {}\nenv: {}\n", "duplicate key 'env'"),
        "unknown.yaml": ("bogus:\n  x: 1\n", "unknown key(s) ['bogus'"),
    }
    (tmp_path / "adir").mkdir()
    for name, (text, _) in cases.items():
        (tmp_path / name).write_text(text)
    cases["adir"] = ("", "is a directory, not a file")
    for name, (_, needle) in cases.items():
        out = tmp_path / f"out_{name}"
        rc, _, err = _run(
            ["train", algo, "--config", str(tmp_path / name), "--out", str(out)], capsys
        )
        _assert_one_line(rc, err, needle)
        assert str(tmp_path / name) in err  # the message names the file
        assert not out.exists()  # refused before the run folder was made


@pytest.mark.parametrize("steps", ["0", "-5", "ten"])
def test_training_budget_must_be_positive(tmp_path, capsys, steps):
    with pytest.raises(SystemExit) as exc:
        cli.main(["train", "pathrl", "--config", "quick", "--steps", steps, "--out", "x"])
    assert exc.value.code == 2
    assert "argument --steps" in capsys.readouterr().err


def test_training_out_under_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    rc, _, err = _run(["train", "ppo", "--config", "quick", "--out", str(tmp_path / "f/x")], capsys)
    _assert_one_line(rc, err, "is a file, not a directory")


# -- check all -------------------------------------------------------------------------------


class _NaNPlanner(navkit.planning.Planner):
    """Outputs a non-finite path (fails the contract checker)."""

    kind = "path"

    def _reset(self, ctx: navkit.planning.PlannerContext) -> None:
        pass

    def _plan(self, obs: navkit.planning.Observation) -> navkit.planning.PlanResult:
        import numpy as np

        poses = np.full((5, 3), np.nan)
        return navkit.planning.PlanResult(
            navkit.planning.PlanStatus.OK, navkit.planning.PathPlan(poses)
        )


def test_check_all_reports_every_planner_then_fails(monkeypatch, capsys):
    from navkit import registry

    monkeypatch.setattr(registry, "_PLANNERS", dict(registry._PLANNERS))
    registry.register_planner("zz_nan", f"{__name__}:_NaNPlanner", "broken on purpose")
    registry.register_planner("aa_missing", "navkit_no_such_module:X", "not importable")
    monkeypatch.setattr(
        registry, "planner_ids", lambda: ["aa_missing", "straight", "zz_nan"], raising=True
    )
    monkeypatch.setattr(registry, "follower_ids", lambda: ["pure_pursuit"], raising=True)
    rc, out, err = _run(["check", "all"], capsys)
    assert rc == 1
    lines = out.strip().splitlines()
    assert lines[0].startswith("planner aa_missing: FAILED: ModuleNotFoundError")
    assert lines[1] == "planner straight: ok"  # the checks after a failure still run
    assert lines[2].startswith("planner zz_nan: FAILED")
    assert lines[3] == "follower pure_pursuit: ok"
    assert lines[4] == "2 of 4 passed; failed: aa_missing, zz_nan"
    assert "Traceback" not in out + err


# -- pipes and unexpected errors -------------------------------------------------------------


def test_closed_pipe_exits_quietly():
    """``navkit list | head``: the reader is gone before navkit writes."""
    r, w = os.pipe()
    os.close(r)
    navkit_bin = Path(sys.executable).with_name("navkit")
    proc = subprocess.run(
        [str(navkit_bin), "list"], stdout=w, stderr=subprocess.PIPE, text=True, timeout=60
    )
    os.close(w)
    assert proc.stderr == ""
    assert proc.returncode == cli.EXIT_PIPE


def test_unexpected_error_is_one_line_with_a_logged_traceback(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NAVKIT_LOG_DIR", str(tmp_path / "logs"))

    def bug() -> int:
        raise RuntimeError("something inside broke\nsecond line")

    rc = cli.guarded("navkit", bug)
    err = capsys.readouterr().err
    assert rc == cli.EXIT_INTERNAL
    assert err.count("\n") == 1 and "RuntimeError: something inside broke" in err
    (log,) = (tmp_path / "logs").iterdir()
    assert str(log) in err
    text = log.read_text()
    assert "Traceback" in text and "second line" in text


# -- entry points of other packages ----------------------------------------------------------


def test_entry_point_planner_listed_by_distribution_and_docstring(tmp_path, monkeypatch, capsys):
    from navkit import registry

    (tmp_path / "myplanners.py").write_text(
        textwrap.dedent(
            '''
            from navkit.planners.straight import StraightLinePlanner

            class Mine(StraightLinePlanner):
                """Goes straight, politely.

                More text that is not listed.
                """
            '''
        )
    )
    dist = tmp_path / "my_planners-1.2.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-planners\nVersion: 1.2\n")
    (dist / "entry_points.txt").write_text("[navkit.planners]\nmine = myplanners:Mine\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(registry, "_PLANNERS", dict(registry._PLANNERS))
    monkeypatch.setattr(registry, "_LOADED_EPS", False)
    rc, out, _ = _run(["list"], capsys)
    assert rc == 0
    (line,) = [ln for ln in out.splitlines() if ln.strip().startswith("mine ")]
    assert line.split(None, 1)[1] == "Goes straight, politely. (from my-planners)"
    assert "PathDistribution" not in out
