"""``navkit ros`` without the ROS 2 extra: help works, the command says how to install it."""

from __future__ import annotations

import subprocess
import sys

import pytest

from navkit.cli import main


def test_help_does_not_import_rclpy():
    code = (
        "import sys, contextlib, io\n"
        "from navkit.cli import build_parser\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    try:\n"
        "        build_parser().parse_args(['--help'])\n"
        "    except SystemExit:\n"
        "        pass\n"
        "assert 'ros' in out.getvalue(), out.getvalue()\n"
        "assert 'rclpy' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_without_the_extra_one_line_and_exit_2(monkeypatch, capsys):
    import navkit.ros.cli as ros_cli

    monkeypatch.setenv("FASTDDS_BUILTIN_TRANSPORTS", "SHM")  # restored after the test
    real = ros_cli.importlib.util.find_spec
    monkeypatch.setattr(
        ros_cli.importlib.util,
        "find_spec",
        lambda name, *a: None if name == "rclpy" else real(name, *a),
    )
    rc = main(["ros", "--planner", "pathrl"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "pip install 'navkit[ros]'" in err[0], err


@pytest.mark.parametrize(
    "argv",
    [
        ["ros"],  # --planner is required
        ["ros", "--planner", "straight", "--transport", "carrier-pigeon"],
        ["ros", "--planner", "straight", "--domain-id", "300"],
        ["ros", "--planner", "straight", "--command-type", "ackermann"],
    ],
)
def test_bad_flags_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
