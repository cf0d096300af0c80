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


_PPO_CHECKPOINT = (
    Path(__file__).resolve().parents[1] / "learned" / "checkpoints" / "ppo" / "default"
)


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
            "checkpoint 'nowhere' does not exist",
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


def test_run_a_variant_drives_under_its_speed_limit(capsys, monkeypatch):
    # navkit run accepts what navkit compare accepts: the variant's robot limit is the one
    # the episode drives under (the straight line is 4-6 m; 0.4 m/s gives at least 10 s).
    import navkit.sim

    seen = []
    real = navkit.sim.run_episode

    def recording(*a, **k):
        seen.append(real(*a, **k))
        return seen[-1]

    monkeypatch.setattr(navkit.sim, "run_episode", recording)
    argv = ["run", "--planner", "straight", "--scenario", "empty@max_speed=0.4", "--seed", "2"]
    assert main(argv) == 0
    assert "scenario empty-2@max_speed=0.4" in capsys.readouterr().out
    (ep,) = seen[0]
    assert ep.success and ep.commands[:, 0].max() == pytest.approx(0.4)
    (fast,) = real(*_straight_on("empty", 2))
    assert fast.commands[:, 0].max() == pytest.approx(0.6)  # the default robot's limit
    assert ep.duration > fast.duration * 1.3


def _straight_on(family, seed):
    from navkit.registry import follower_for, make_planner
    from navkit.scenarios import resolve_scenario

    p = make_planner("straight")
    return resolve_scenario(family, seed), p, follower_for(p)


def test_subcommands_load_only_when_run():
    # navkit list imports neither the evaluation nor the learning package; the listed
    # one-line help of a sub-command is its parser's own.
    import argparse
    import subprocess
    import sys

    code = (
        "import sys; from navkit.cli import main; main(['list']);"
        "print(sorted(m for m in sys.modules if m.startswith(('navkit.evaluation',"
        " 'navkit.learned', 'navkit.train_cli', 'pandas', 'torch'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"

    from navkit.cli import SUBCOMMANDS, build_parser

    def helps(parser):
        act = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        return {c.dest: c.help for c in act._choices_actions}

    full = helps(build_parser())
    for name, (_module, _hook, help_) in SUBCOMMANDS.items():
        assert full[name] == help_
        assert helps(build_parser(name)) == full


def test_demo_is_a_navkit_compare_run(tmp_path):
    from navkit import demo
    from navkit.cli import build_parser
    from navkit.registry import planner_ids
    from navkit.scenarios import is_family

    args = build_parser("compare").parse_args(demo.compare_argv(2, str(tmp_path)))
    assert args.episodes == 2 and args.out == str(tmp_path)
    assert set(args.planners.split(",")) <= set(planner_ids())
    assert all(is_family(s) for s in args.scenarios.split(","))
