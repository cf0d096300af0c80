"""Registry, options, entry points and the contract checker over every registered id."""

import subprocess
import sys

import pytest

from navkit.check import PlannerCheckError, check_follower, check_planner
from navkit.config import ConfigError
from navkit.planning import Planner
from navkit.registry import (
    UnknownIdError,
    follower_ids,
    make_follower,
    make_planner,
    parse_spec,
    planner_ids,
)


@pytest.mark.parametrize("pid", planner_ids())
def test_check_planner_over_every_registered_id(pid):
    check_planner(pid)


@pytest.mark.parametrize("fid", follower_ids())
def test_check_follower_over_every_registered_id(fid):
    check_follower(fid)


def test_parse_spec():
    assert parse_spec("teb:solver=ipopt,horizon=30") == (
        "teb",
        {"solver": "ipopt", "horizon": "30"},
    )
    with pytest.raises(ConfigError):
        parse_spec("teb:solver")


def test_unknown_ids_name_the_known_ones():
    with pytest.raises(UnknownIdError, match="straight"):
        make_planner("nope")
    with pytest.raises(UnknownIdError, match="pure_pursuit"):
        make_follower("nope")


def test_options_are_typed_and_unknown_keys_rejected():
    p = make_planner("straight:spacing=0.1")
    assert p.config.spacing == 0.1
    with pytest.raises(ConfigError, match="known keys"):
        make_planner("straight:spacng=0.1")
    with pytest.raises(ConfigError, match="spacing"):
        make_planner("straight:spacing=-1")


def test_listing_imports_neither_torch_nor_casadi():
    code = (
        "import sys; from navkit.registry import planner_ids; planner_ids();"
        "import navkit.cli; navkit.cli.build_parser();"
        "print(any(m in sys.modules for m in ('torch', 'casadi', 'ompl',"
        " 'stable_baselines3')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


class NonDeterministic(Planner):
    kind = "command"

    def _reset(self, ctx):
        import random

        self.r = random.Random()

    def _plan(self, obs):
        from navkit.planning import CommandPlan, PlanResult, PlanStatus

        return PlanResult(PlanStatus.OK, CommandPlan(0.3, self.r.uniform(-0.5, 0.5)))


def test_checker_catches_nondeterminism():
    with pytest.raises(PlannerCheckError, match="deterministic"):
        check_planner(NonDeterministic())


def test_entry_point_group_registers_a_planner(tmp_path):
    """A package that declares a ``navkit.planners`` entry point appears in the registry."""
    pkg = tmp_path / "myplan"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        "from navkit.planners.straight import StraightLinePlanner\n"
        "class Mine(StraightLinePlanner):\n    pass\n"
    )
    dist = tmp_path / "myplan-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: myplan\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[navkit.planners]\nmine = myplan:Mine\n")
    code = (
        "from navkit.registry import planner_ids, make_planner\n"
        "from navkit.check import check_planner\n"
        "assert 'mine' in planner_ids(), planner_ids()\n"
        "check_planner('mine')\n"
        "print(type(make_planner('mine')).__name__)\n"
    )
    import os

    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "Mine"
