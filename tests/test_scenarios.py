"""Scenario validation, YAML round trip, and generated families."""

import re
import textwrap

import numpy as np
import pytest

from navkit.config import ConfigError
from navkit.scenarios import (
    FAMILIES,
    Scenario,
    load_scenario,
    make_scenario,
    save_scenario,
    scenario_from_dict,
)
from navkit.sim import Simulation

GOOD = {
    "arena": [8, 6],
    "circles": [[4, 3, 0.5]],
    "rects": [[2, 1, 0.5, 0.4, 0.3]],
    "robots": [{"start": [1, 3, 0], "goal": [7, 3, 0]}],
    "time_limit": 30,
}


def test_valid_dict_builds():
    sc = scenario_from_dict(GOOD)
    assert sc.arena == (8.0, 6.0) and sc.circles == ((4.0, 3.0, 0.5),)


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"arena": [-1, 5]}, "arena"),
        ({"colour": "red"}, "unknown key"),
        ({"circles": [[4, 3, -0.5]]}, "circles[0]"),
        ({"rects": [[2, 1, 0.0, 0.4, 0.3]]}, "rects[0]"),
        ({"robots": [{"start": [4, 3, 0], "goal": [7, 3, 0]}]}, "robots[0].start"),
        ({"robots": [{"start": [1, 3, 0], "goal": [4.2, 3, 0]}]}, "robots[0].goal"),
        ({"robots": [{"start": [1, 3, 0], "goal": [9, 3, 0]}]}, "not inside the arena"),
        ({"robots": [{"start": [1, 3, 0], "gaol": [7, 3, 0]}]}, "unknown key"),
        ({"robots": []}, "robots"),
        ({"time_limit": 0}, "time_limit"),
        ({"robot": {"max_speed": -1}}, "robot.max_speed"),
        ({"agents": [{"start": [4, 3]}]}, "agents[0].start"),
        ({"agent_params": {"orcaa": {}}}, "agent_params.orcaa"),
    ],
)
def test_invalid_scenarios_name_the_field(patch, field):
    data = {**GOOD, **patch}
    with pytest.raises(ConfigError, match=re.escape(field)):
        scenario_from_dict(data)


def test_yaml_round_trip(tmp_path):
    sc = make_scenario("dyn4x4", 5)
    p = tmp_path / "s.yaml"
    save_scenario(sc, p)
    assert load_scenario(p) == sc


def test_hand_written_yaml(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text(
        textwrap.dedent("""
        arena: [6, 4]
        circles:
          - [3, 2, 0.4]
        robots:
          - start: [0.8, 2, 0]
            goal: [5, 2, 0]
        agents:
          - start: [3, 0.5]
            waypoints: [[3, 3.5]]
            model: waypoint
            speed: 0.5
    """)
    )
    sc = load_scenario(p)
    assert len(sc.agents) == 1 and sc.agents[0].speed == 0.5


def test_bad_yaml_is_one_clear_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("arena: [1, 2\nrobots: {")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_scenario(p)
    with pytest.raises(ConfigError, match=r"missing\.yaml' does not exist"):
        load_scenario(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_scenario(tmp_path)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError, match=r"not .*text file"):
        load_scenario(binary)


def test_duplicate_key_is_refused_not_last_wins(tmp_path):
    """PyYAML keeps the last of two equal keys; a scenario file must not."""
    good = make_scenario("static4", 3)
    path = tmp_path / "s.yaml"
    save_scenario(good, path)
    text = path.read_text()
    assert load_scenario(path) == good
    path.write_text(text + "time_limit: 5.0\n")  # time_limit is already in the file
    with pytest.raises(ConfigError, match=r"duplicate key 'time_limit' \(first on line \d+\)"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("time_limit", 1e12, "time_limit: must be in"),
        ("time_limit", 0.0, "time_limit: must be in"),
        ("arena", [1e6, 10.0], "arena: width and height must be at most"),
    ],
)
def test_out_of_range_scene_values_are_refused(tmp_path, key, value, needle):
    data = make_scenario("empty", 0).to_dict()
    data[key] = value
    with pytest.raises(ConfigError, match=needle):
        scenario_from_dict(data)


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_families_are_deterministic_and_valid(family):
    a = make_scenario(family, 7)
    b = make_scenario(family, 7)
    assert a == b
    assert make_scenario(family, 8) != a
    for r in a.robots:
        d = np.hypot(r.goal[0] - r.start[0], r.goal[1] - r.start[1])
        lo, hi = (12.0, 16.0) if family.startswith("long_routes") else (4.0, 6.0)
        assert lo - 1e-9 <= d <= hi + 1e-9


@pytest.mark.parametrize(("family", "n_obs"), [("static4", 4), ("static16", 16), ("static24", 24)])
def test_static_family_counts(family, n_obs):
    for seed in range(5):
        sc = make_scenario(family, seed)
        assert len(sc.circles) + len(sc.rects) == n_obs
        assert not sc.agents


def test_dynamic_families_have_agents_that_do_not_overlap():
    for family, n in (("dyn4x4", 4), ("ped6", 6)):
        sc = make_scenario(family, 1)
        assert len(sc.agents) == n
        p = np.array([a.start for a in sc.agents])
        r = np.array([a.radius for a in sc.agents])
        d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert (d > r[:, None] + r[None]).all()
    assert len(make_scenario("agents8", 0).robots) == 8
    lr = make_scenario("long_routes", 0)
    assert 25 <= len(lr.agents) <= 35


def test_unknown_family():
    with pytest.raises(ConfigError, match="known families"):
        make_scenario("static17", 0)


def test_generated_starts_are_collision_free():
    for seed in range(10):
        sc = make_scenario("static24", seed)
        sim = Simulation(sc)
        rep = sim.step([(0.0, 0.0)])
        assert rep.collision[0] is None


def test_static_long_routes_share_routes_with_crowded_ones():
    a = make_scenario("long_routes", 3)
    b = make_scenario("long_routes_static", 3)
    assert a.robots == b.robots and a.circles == b.circles and a.rects == b.rects
    assert a.agents and not b.agents


def _corridor_full_grid(sc: Scenario, start: tuple, goal: tuple, res: float = 0.05) -> bool:
    """Reference for corridor_exists: every grid cell tested against every obstacle."""
    from scipy import ndimage

    from navkit.geometry import point_rect_distance

    w, h = sc.arena
    nx, ny = int(np.ceil(w / res)), int(np.ceil(h / res))
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * res, (np.arange(ny) + 0.5) * res, indexing="ij")
    pts = np.stack((gx.ravel(), gy.ravel()), axis=1)
    infl = 0.5 * sc.robot.width + 0.05
    free = np.ones(len(pts), bool)
    for cx, cy, r in sc.circles_array:
        free &= np.hypot(pts[:, 0] - cx, pts[:, 1] - cy) > r + infl
    if len(sc.rects_array):
        free &= (point_rect_distance(pts, sc.rects_array) > infl).all(axis=1)
    if sc.walls:
        free &= (pts[:, 0] > infl) & (pts[:, 1] > infl) & (pts[:, 0] < w - infl)
        free &= pts[:, 1] < h - infl
    labels, _ = ndimage.label(free.reshape(nx, ny))

    def lab(p: tuple) -> int:
        return int(
            labels[min(max(int(p[0] / res), 0), nx - 1), min(max(int(p[1] / res), 0), ny - 1)]
        )

    return lab(start) != 0 and lab(start) == lab(goal)


def test_corridor_windowed_grid_equals_full_grid() -> None:
    from navkit.scenarios import corridor_exists

    rng = np.random.default_rng(3)
    answers = []
    for fam in ("static16", "static24", "long_routes_static"):
        for seed in range(8):
            sc = make_scenario(fam, seed)
            w, h = sc.arena
            for _ in range(4):
                st = (rng.uniform(0, w), rng.uniform(0, h), 0.0)
                gl = (rng.uniform(0, w), rng.uniform(0, h), 0.0)
                got = corridor_exists(sc, st, gl)
                assert got == _corridor_full_grid(sc, st, gl), (fam, seed, st, gl)
                answers.append(got)
    assert any(answers) and not all(answers)  # both outcomes were exercised


def test_variant_overrides_only_the_robot_limits():
    """``family@key=value`` is read by the core, so ``navkit run`` and ``compare`` agree."""
    import dataclasses

    from navkit.scenarios import resolve_scenario

    base = resolve_scenario("static16", 3)
    var = resolve_scenario("static16@max_speed=0.4;max_steer=0.5", 3)
    assert (var.robot.max_speed, var.robot.max_steer) == (0.4, 0.5)
    assert var.name == "static16-3@max_speed=0.4;max_steer=0.5"
    assert dataclasses.replace(var, robot=base.robot, name=base.name) == base
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['maxspeed'\]"):
        resolve_scenario("static16@maxspeed=0.4", 3)
    with pytest.raises(ConfigError, match="is not key=value"):
        resolve_scenario("static16@max_speed", 3)
