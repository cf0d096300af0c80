"""CLI: one clear line and exit 2 on bad input; run prints metrics and plots."""

import os
from pathlib import Path

import pytest

from navkit.cli import main


def test_run_empty_reaches_goal_and_plots(tmp_path, capsys):
    out = tmp_path / "p.png"
    assert (
        main(
            [
                "run",
                "--planner",
                "straight",
                "--scenario",
                "empty",
                "--seed",
                "0",
                "--plot",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "success" in text
    assert out.stat().st_size > 1000


_PPO_CHECKPOINT = Path(__file__).resolve().parents[1] / "learned" / "checkpoints" / "ppo"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--planner", "nope", "--scenario", "empty"], "unknown planner 'nope'"),
        (
            ["run", "--planner", "straight", "--follower", "x", "--scenario", "empty"],
            "unknown follower",
        ),
        (["run", "--planner", "straight", "--scenario", "nowhere"], "unknown family"),
        (["run", "--planner", "straight:foo=1", "--scenario", "empty"], "unknown key"),
        (
            ["train", "sac", "--init-from", str(_PPO_CHECKPOINT), "--out", "never-written"],
            "'ppo' policy; sac can start from sac",
        ),
        (
            ["train", "psd", "--init-from", "nowhere", "--out", "never-written"],
            "nowhere is not a checkpoint folder",
        ),
    ],
)
def test_errors_are_one_line_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not os.path.exists("never-written")  # refused before anything was written


def test_bad_yaml(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("robots: [{start: [1, 1, 0], goal: [50, 1, 0]}]\n")
    assert main(["run", "--planner", "straight", "--scenario", str(p)]) == 2
    assert "robots[0].goal" in capsys.readouterr().err


def test_list(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "straight" in out and "static16" in out and "pure_pursuit" in out
