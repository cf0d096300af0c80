"""Property-based tests: any scenario file, planner/follower spec or command line either runs
or is refused with one clear line (a :class:`~navkit.config.NavkitError`), never a traceback.

Profiles (``HYPOTHESIS_PROFILE``): ``ci`` (the default run: derandomised, so the same examples
every run, and bounded to about a minute in all) and ``long`` (``make test-all``: many more
examples, still derandomised).
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navkit import cli
from navkit.config import NavkitError
from navkit.registry import make_follower, make_planner
from navkit.scenarios import Scenario, load_scenario, make_scenario
from navkit.sim import run_episode

for _name, _examples in (("ci", 40), ("long", 1500)):
    settings.register_profile(
        _name,
        max_examples=_examples,
        derandomize=True,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    )
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")

MAX_STEPS = 15
"""Control steps of the short episode run on every scene that loads (enough to reset every
planner, step every agent model and sense once)."""

BASES = [make_scenario(f, 3).to_dict() for f in ("static4", "dyn4x4", "agents8")]

SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-50, 50),
    st.text(max_size=6),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(st.floats(-30, 30), max_size=6),
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.text(max_size=6), SCALARS, max_size=3),
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


def _parent(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path[:-1]:
        doc = doc[k]
    return doc


@st.composite
def scene_documents(draw: st.DrawFn) -> Any:
    """A valid scene's plain data with 1-4 random edits: a value replaced, a key dropped, an
    unknown key added, a list shortened, or the whole document replaced by another type."""
    doc = copy.deepcopy(draw(st.sampled_from(BASES)))
    if draw(st.integers(0, 19)) == 0:
        return draw(VALUES)
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(doc)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _parent(doc, path)
        op = draw(st.sampled_from(["set", "set", "set", "drop", "add", "shorten"]))
        if op == "set":
            parent[path[-1]] = draw(VALUES)
        elif op == "drop":
            del parent[path[-1]]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
        elif op == "shorten" and isinstance(parent[path[-1]], list):
            parent[path[-1]] = parent[path[-1]][: draw(st.integers(0, 2))]
    return doc


def _exercise(scene: Scenario) -> None:
    """A short episode of the straight planner on a scene that loaded: it must run."""
    planner = make_planner("straight")
    follower = make_follower("pure_pursuit")
    episodes = run_episode(scene, planner, follower, seed=0, max_steps=MAX_STEPS)
    assert len(episodes) == len(scene.robots)
    for ep in episodes:
        assert ep.error is None, ep.error
        assert np.isfinite(ep.states).all()


def _load_or_refuse(path: Path) -> Scenario | None:
    try:
        return load_scenario(path)
    except NavkitError as e:
        msg = str(e)
        assert msg and "\n" not in msg.strip(), msg  # one line
        return None


@settings(settings.get_profile(PROFILE))
@given(doc=scene_documents())
def test_any_scene_document_runs_or_is_refused(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("scene") / "s.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
    scene = _load_or_refuse(path)
    if scene is not None:
        _exercise(scene)


@settings(settings.get_profile(PROFILE))
@given(
    cut=st.integers(0, 4000),
    junk=st.one_of(st.text(max_size=12), st.binary(max_size=12).map(lambda b: b.hex())),
)
def test_any_edit_of_a_scene_file_runs_or_is_refused(tmp_path_factory, cut, junk):
    """Text-level damage: a scene file truncated at any point and joined to junk."""
    text = yaml.safe_dump(BASES[1], sort_keys=False)
    cut = min(cut, len(text))
    path = tmp_path_factory.mktemp("scene") / "s.yaml"
    path.write_text(text[:cut] + junk + text[cut:][len(junk) :])
    scene = _load_or_refuse(path)
    if scene is not None:
        _exercise(scene)


@settings(settings.get_profile(PROFILE))
@given(data=st.binary(max_size=200))
def test_any_bytes_as_a_scene_file_are_refused_or_load(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("scene") / "s.yaml"
    path.write_bytes(data)
    scene = _load_or_refuse(path)
    if scene is not None:
        _exercise(scene)


# -- planner and follower specs ----------------------------------------------------------------

SPEC_IDS = ["straight", "teb", "ompl", "pathrl", "ppo", "pure_pursuit", "mpc", "nope", ""]
SPEC_KEYS = ["speed", "checkpoint", "horizon", "look_ahead", "max_iter", "x", "", "shield"]
SPEC_VALUES = st.one_of(
    st.sampled_from(["", "0", "-1", "1e9", "nan", "inf", "true", "maybe", "0.3", "a,b", "="]),
    st.text(max_size=6),
)


@st.composite
def specs(draw: st.DrawFn) -> str:
    id_ = draw(st.sampled_from(SPEC_IDS))
    opts = draw(st.lists(st.tuples(st.sampled_from(SPEC_KEYS), SPEC_VALUES), max_size=3))
    body = ",".join(f"{k}={v}" for k, v in opts)
    sep = draw(st.sampled_from([":", ":", "::", " : ", ""]))
    return id_ + (sep + body if body or draw(st.booleans()) else "")


@settings(settings.get_profile(PROFILE))
@given(spec=specs())
def test_any_planner_or_follower_spec_builds_or_is_refused(spec):
    for make in (make_planner, make_follower):
        try:
            make(spec)
        except NavkitError as e:
            assert str(e) and "Traceback" not in str(e)


# -- command lines ---------------------------------------------------------------------------

FLAG_VALUES = st.one_of(
    st.sampled_from(["0", "-1", "3", "x", "", "1e3", "nan", "empty", "static4", "straight"]),
    st.text(max_size=5),
)


@st.composite
def run_argvs(draw: st.DrawFn) -> list[str]:
    argv = ["run"]
    if draw(st.integers(0, 9)):
        argv += ["--planner", draw(st.sampled_from(["straight", "straight:speed=0.3", "nope"]))]
    if draw(st.integers(0, 9)):
        argv += ["--scenario", draw(st.sampled_from(["empty", "static4", "nofamily", "x.yaml"]))]
    for flag in draw(
        st.lists(
            st.sampled_from(["--seed", "--follower", "--plot", "--gif-every", "--bogus"]),
            max_size=3,
        )
    ):
        value = draw(FLAG_VALUES)
        if flag == "--plot":
            value = draw(st.sampled_from(["p.png", "p.xyz", "nodir/p.png", "p"]))
        argv += [flag, value]
    return argv


@settings(
    settings.get_profile(PROFILE),
    max_examples=max(10, settings.get_profile(PROFILE).max_examples // 2),
)
@given(argv=run_argvs())
def test_any_run_command_line_runs_or_is_one_line(tmp_path_factory, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path_factory.mktemp("cwd"))
    # a bounded episode: every scene in this test ends after MAX_STEPS control steps
    import navkit.sim

    real = navkit.sim.run_episode
    monkeypatch.setattr(
        navkit.sim, "run_episode", lambda *a, **k: real(*a, **{**k, "max_steps": MAX_STEPS})
    )
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse's usage errors
        rc = int(e.code or 0)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert rc in (0, 2), err
    if rc == 2:
        assert err.strip(), "a refusal says why"


@st.composite
def compare_argvs(draw: st.DrawFn) -> list[str]:
    argv = ["compare", "--no-progress", "--workers", "0", "--resamples", "100"]
    weird = st.lists(st.sampled_from(["straight", "straight:speed=0.3", "nope", "", "s:x=1"]))
    planners = draw(st.one_of(st.just(["straight"]), st.just(["straight"]), weird))
    argv += ["--planners", ",".join(planners)]
    odd_scenes = st.lists(st.sampled_from(["empty", "nofamily", "x.yaml", ""]), max_size=2)
    scenes = draw(st.one_of(st.just(["empty"]), st.just(["empty"]), odd_scenes))
    argv += ["--scenarios", ",".join(scenes)]
    per_flag = {
        "--episodes": st.sampled_from(["0", "-2", "1", "2", "x"]),
        "--seed": st.one_of(st.sampled_from(["0", "7", "-1"]), FLAG_VALUES),
        "--confidence": st.sampled_from(["0.9", "0.95", "1.5", "0", "nan", "x"]),
        "--reference": st.sampled_from(["straight", "nope", ""]),
        "--follower": st.sampled_from(["pure_pursuit", "mpc", "nope", "pure_pursuit:x=1"]),
        "--out": st.sampled_from(["out", "afile/out", "afile"]),
    }
    for flag in draw(st.lists(st.sampled_from(sorted(per_flag)), max_size=2, unique=True)):
        argv += [flag, draw(per_flag[flag])]
    if "--out" not in argv:
        argv += ["--out", "out"]
    if "--episodes" not in argv:
        argv += ["--episodes", "1"]
    return argv


@settings(
    settings.get_profile(PROFILE),
    max_examples=max(10, settings.get_profile(PROFILE).max_examples // 4),
)
@given(argv=compare_argvs())
def test_any_compare_command_line_runs_or_is_one_line(tmp_path_factory, monkeypatch, argv):
    """``navkit compare`` with any mix of flags: results, or one line with exit 2."""
    cwd = tmp_path_factory.mktemp("cwd")
    (cwd / "afile").write_text("")
    monkeypatch.chdir(cwd)
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli.main(argv)
        except SystemExit as e:
            rc = int(e.code or 0)
    text = err.getvalue()
    assert "Traceback" not in text
    assert rc in (0, 2), text
    if rc == 2:
        assert text.strip()
