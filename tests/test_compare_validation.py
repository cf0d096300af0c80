"""``navkit compare`` checks every input before the first episode: one line, exit 2.

One test per defect class: a scene that ``navkit run`` refuses, output paths that cannot be
written, a store path that is a folder, a planner whose construction fails with a plain
exception, ``--workers`` above the cores, and a read-only store (its table is printed).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from navkit.evaluation.compare_cli import add_compare_parser, run_compare
from navkit.evaluation.harness import default_workers
from navkit.evaluation.testing import FakeRunner

from navkit import registry

SCENE = """\
robots:
  - start: [1.0, 1.5, 0.0]
    goal: [4.0, 1.5, 0.0]
arena: [6.0, 3.0]
"""

UNKNOWN_AGENT = (
    SCENE
    + """\
agents:
  - start: [3.0, 2.6]
    waypoints: [[5.0, 2.6]]
    model: no_such_model
"""
)


def cli_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_compare_parser(parser.add_subparsers())
    return parser.parse_args(["compare", *argv])


def compare(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], *argv: str, out: str | None = None
) -> tuple[int, str, int]:
    """Run compare with a logging fake runner: (exit code, stderr, episodes executed)."""
    log = tmp_path / "log"
    log.mkdir(exist_ok=True)
    args = ["--episodes", "2", "--workers", "0", "--no-progress", *argv]
    args += ["--out", out if out is not None else str(tmp_path / "out")]
    if "--planners" not in argv:
        args += ["--planners", "straight"]
    if "--scenarios" not in argv:
        args += ["--scenarios", "empty"]
    rc = run_compare(cli_args(*args), runner=FakeRunner(log_dir=str(log)))
    return rc, capsys.readouterr().err, len(list(log.iterdir()))


def one_line_exit_2(rc: int, err: str, ran: int, needle: str) -> None:
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("navkit: error: ") and needle in lines[0]
    assert ran == 0, "an episode ran before the input was refused"


def test_scene_that_navkit_run_refuses_is_refused_before_any_episode(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = tmp_path / "crowd.yaml"
    scene.write_text(UNKNOWN_AGENT)
    from navkit.cli import main

    assert main(["run", "--planner", "straight", "--scenario", str(scene)]) == 2
    run_err = capsys.readouterr().err
    assert "no_such_model" in run_err
    rc, err, ran = compare(tmp_path, capsys, "--scenarios", f"empty,{scene}")
    one_line_exit_2(rc, err, ran, "unknown model 'no_such_model'")
    assert str(scene) in err
    assert not (tmp_path / "out").exists()  # nothing created either


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("robots: []\nrobots: []\n", "duplicate key 'robots'"),
        ("", "empty"),
        ("- 1\n- 2\n", "mapping"),
        ("robots: [{start: [1, 1, 0], goal: [4, 1, 0]}]\nnosuch: 1\n", "nosuch"),
    ],
)
def test_bad_scene_files_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, needle: str
) -> None:
    scene = tmp_path / "s.yaml"
    scene.write_text(text)
    rc, err, ran = compare(tmp_path, capsys, "--scenarios", str(scene))
    one_line_exit_2(rc, err, ran, needle)


def test_binary_scene_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "s.yaml"
    scene.write_bytes(bytes(range(256)))
    rc, err, ran = compare(tmp_path, capsys, "--scenarios", str(scene))
    one_line_exit_2(rc, err, ran, "s.yaml")


def test_unwritable_out_paths_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    one_line_exit_2(*compare(tmp_path, capsys, out=str(a_file)), "is a file, not a directory")
    one_line_exit_2(*compare(tmp_path, capsys, out=str(a_file / "sub")), "is a file")
    one_line_exit_2(*compare(tmp_path, capsys, out="/proc/navkit_nope/out"), "/proc")
    store_dir = tmp_path / "o" / "episodes.sqlite"
    store_dir.mkdir(parents=True)
    one_line_exit_2(*compare(tmp_path, capsys, out=str(store_dir.parent)), "is a directory")


def test_planner_that_fails_to_build_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(
        registry._PLANNERS,
        "broken_test",
        registry.Entry("broken_test", "navkit.evaluation.testing:BrokenPlanner"),
    )
    rc, err, ran = compare(tmp_path, capsys, "--planners", "straight,broken_test")
    one_line_exit_2(rc, err, ran, "--planners 'broken_test': cannot be made (RuntimeError")


def test_workers_above_the_cores_are_lowered_with_a_note(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cores = default_workers()
    argv = ["--planners", "straight", "--scenarios", "empty", "--episodes", "6"]
    argv += ["--out", str(tmp_path), "--workers", "1000", "--no-progress"]
    assert run_compare(cli_args(*argv), runner=FakeRunner()) == 0
    err = capsys.readouterr().err
    assert f"--workers 1000 is more than the {cores} CPU cores" in err
    assert f"with {min(cores, 6)} worker(s)" in err and "1000 worker" not in err


def _without_root_override() -> list[str]:
    """A command prefix under which this process's file permissions apply: root ignores
    them, so as root the child drops the capabilities that let it."""
    if os.geteuid() != 0:
        return []
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: file permissions cannot be enforced")
    return [setpriv, "--bounding-set=-dac_override,-dac_read_search"]


def test_read_only_store_prints_its_table(tmp_path: Path) -> None:
    out = tmp_path / "ro"
    base = [sys.executable, "-m", "navkit.evaluation.compare_cli", "--planners", "straight"]
    base += ["--scenarios", "empty", "--workers", "0", "--no-progress", "--out", str(out)]
    first = subprocess.run([*base, "--episodes", "2"], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    (out / "table.csv").unlink()
    for p in [*out.iterdir(), out]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    try:
        prefix = _without_root_override()
        shown = subprocess.run([*prefix, *base, "--episodes", "2"], capture_output=True, text=True)
        assert shown.returncode == 0, shown.stderr
        assert "is read-only; every episode is stored, showing its table" in shown.stderr
        assert "straight  2" in shown.stdout and "SUCC [95% CI]" in shown.stdout
        assert not (out / "table.csv").exists()  # nothing written into the read-only folder
        more = subprocess.run([*prefix, *base, "--episodes", "3"], capture_output=True, text=True)
        assert more.returncode == 2
        lines = more.stderr.strip().splitlines()
        assert len(lines) == 1 and "read-only and 1 of 3 episodes must run" in lines[0]
    finally:
        for p in [out, *out.iterdir()]:
            p.chmod(0o755 if p.is_dir() else 0o644)


def test_reports_check_scenes_and_output_paths_before_running(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``make reports``: a scene whose world cannot be built is listed as unavailable (not
    run into error rows), and an --out or --cache that cannot be a folder is one line."""
    from navkit.evaluation import reports as rp

    scene = tmp_path / "crowd.yaml"
    scene.write_text(UNKNOWN_AGENT)
    av = rp.check_availability(["straight"], ["empty", str(scene)], None)
    assert list(av.missing_scenarios) == [str(scene)]
    assert "unknown model 'no_such_model'" in av.missing_scenarios[str(scene)]
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for flag in ("--out", "--cache"):
        other = "--cache" if flag == "--out" else "--out"
        argv = ["--episodes", "1", "--no-progress", flag, str(a_file / "x")]
        argv += [other, str(tmp_path / "ok")]
        assert rp.main(argv) == 2
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"navkit: error: {flag} ")
    assert not (tmp_path / "ok").exists()
