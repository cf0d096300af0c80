"""Occupancy-grid worlds (:mod:`navkit.maps`): loading map_server files, the grid kernels
against exact box geometry, map scenes and their bad input."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from navkit import _kernels as K
from navkit.config import ConfigError
from navkit.maps import FREE, OCCUPIED, UNKNOWN, OccupancyMap, load_map, save_map
from navkit.scenarios import MAP_FAMILIES, load_scenario, make_scenario
from navkit.sim import Simulation


def _grid(seed: int = 0, nx: int = 120, ny: int = 90) -> OccupancyMap:
    rng = np.random.default_rng(seed)
    cells = np.where(rng.uniform(size=(nx, ny)) < 0.03, OCCUPIED, FREE).astype(np.uint8)
    cells[40:44, 10:70] = OCCUPIED
    cells[80:100, 60:64] = UNKNOWN
    return OccupancyMap(cells, 0.05)


def _write_map(tmp: Path, img: np.ndarray, **meta: object) -> Path:
    Image.fromarray(img).save(tmp / "m.pgm")
    data = {"image": "m.pgm", "resolution": 0.1, "origin": [-1.0, 2.0, 0.0], **meta}
    (tmp / "m.yaml").write_text(yaml.safe_dump(data))
    return tmp / "m.yaml"


def test_load_classifies_pixels_and_flips_rows(tmp_path: Path) -> None:
    img = np.full((3, 4), 254, dtype=np.uint8)  # 3 rows (y), 4 columns (x)
    img[0, 0] = 0  # top-left pixel: occupied, the highest row of cells
    img[2, 3] = 205  # bottom-right: unknown (p = 0.196..0.65)
    grid = load_map(_write_map(tmp_path, img))
    assert grid.cells.shape == (4, 3)
    assert grid.cells[0, 2] == OCCUPIED
    assert grid.cells[3, 0] == UNKNOWN
    assert (grid.cells == FREE).sum() == 10
    assert grid.resolution == 0.1 and grid.origin == (-1.0, 2.0)
    assert grid.width == pytest.approx(0.4) and grid.height == pytest.approx(0.3)
    np.testing.assert_allclose(grid.to_map_frame(np.array([0.0, 0.0])), [-1.0, 2.0])
    np.testing.assert_allclose(grid.to_scene(grid.to_map_frame(np.array([0.3, 0.1]))), [0.3, 0.1])


def test_negate_and_thresholds(tmp_path: Path) -> None:
    img = np.array([[0, 100, 254]], dtype=np.uint8)
    a = load_map(_write_map(tmp_path, img)).cells[:, 0]
    assert list(a) == [OCCUPIED, UNKNOWN, FREE]
    b = load_map(_write_map(tmp_path, img, negate=1)).cells[:, 0]
    assert list(b) == [FREE, UNKNOWN, OCCUPIED]
    # p(100) = 0.608: occupied once the threshold is below it
    c = load_map(_write_map(tmp_path, img, occupied_thresh=0.5)).cells[:, 0]
    assert list(c) == [OCCUPIED, OCCUPIED, FREE]


def test_save_load_round_trip(tmp_path: Path) -> None:
    g = _grid()
    back = load_map(save_map(g, tmp_path / "g.yaml"))
    assert np.array_equal(back.cells, g.cells)
    assert back.resolution == g.resolution


def test_transparent_pixels_are_unknown(tmp_path: Path) -> None:
    rgba = np.zeros((1, 2, 4), dtype=np.uint8)
    rgba[..., :3] = 254
    rgba[0, 0, 3] = 255
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    (tmp_path / "a.yaml").write_text("image: a.png\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert list(load_map(tmp_path / "a.yaml").cells[:, 0]) == [FREE, UNKNOWN]


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        ({"image": "nope.pgm"}, "does not exist"),
        ({"colour": 1}, "unknown key(s) ['colour']"),
        ({"resolution": -0.05}, "resolution: must be positive"),
        ({"occupied_thresh": 1.5}, "occupied_thresh: must be in [0, 1]"),
        ({"free_thresh": -0.1}, "free_thresh: must be in [0, 1]"),
        ({"origin": [0, 0, 0.5]}, "rotated map"),
        ({"mode": "raw"}, "mode raw is not supported"),
        ({"negate": 2}, "negate: must be 0 or 1"),
    ],
)
def test_bad_map_yaml_is_one_line_naming_the_file(
    tmp_path: Path, edit: dict[str, object], needle: str
) -> None:
    p = _write_map(tmp_path, np.full((2, 2), 254, dtype=np.uint8), **edit)
    with pytest.raises(ConfigError) as e:
        load_map(p)
    msg = str(e.value)
    assert needle in msg and str(p) in msg and "\n" not in msg


def test_unreadable_image_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "m.pgm").write_bytes(b"P5 garbage, not an image")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigError, match=r"not a readable image|cannot be read"):
        load_map(tmp_path / "m.yaml")


def test_rectangles_cover_the_solid_cells_exactly() -> None:
    g = _grid(3)
    cover = np.zeros(g.cells.shape, dtype=int)
    for i0, i1, j0, j1 in K.grid_rectangles(g.solid):
        cover[i0:i1, j0:j1] += 1
    assert np.array_equal(cover, g.solid.astype(int))
    assert len(g.rects) < int(g.solid.sum())  # runs are merged


def test_grid_laser_equals_exact_ray_box_ranges() -> None:
    """The grid laser against the exact laser on the map's cells as boxes."""
    g = _grid(1)
    rng = np.random.default_rng(5)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    worst = 0.0
    for _ in range(60):
        x, y, th = rng.uniform(0, g.width), rng.uniform(0, g.height), rng.uniform(-3, 3)
        a = K.grid_laser_scan(x, y, th, np.cos(angles), np.sin(angles), g.runs, g.resolution, 4.0)
        b = K.laser_scan(x, y, th, angles, np.zeros((0, 3)), g.rects, g.width, g.height, True, 4.0)
        worst = max(worst, float(np.abs(a - b).max()))
    assert worst < 1e-6


@pytest.mark.parametrize("buffer", [48, 1])
def test_map_laser_equals_exact_ranges(buffer: int) -> None:
    """The map laser (block index of boxes; with a 1-box buffer, the grid march) against the
    exact laser on all the map's boxes."""
    from navkit.maps import RectIndex

    g = _grid(4)
    ix = g.rect_index
    ix.buffer = np.zeros(buffer, dtype=np.int64)
    rng = np.random.default_rng(8)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 180)
    for _ in range(60):
        x, y, th = rng.uniform(0, g.width), rng.uniform(0, g.height), rng.uniform(-3, 3)
        got = np.full(len(angles), 4.0)
        g.scan_into(got, x, y, th, np.cos(angles), np.sin(angles), 4.0)
        b = K.laser_scan(x, y, th, angles, np.zeros((0, 3)), g.rects, g.width, g.height, True, 4.0)
        assert np.abs(got - b).max() < 1e-6
    assert RectIndex.MAX_GATHERED == 48


@pytest.mark.parametrize("buffer", [48, 1])
def test_grid_clearance_equals_exact_box_clearance(buffer: int) -> None:
    g = _grid(2)
    g.rect_index.buffer = np.zeros(buffer, dtype=np.int64)
    rng = np.random.default_rng(6)
    for _ in range(200):
        box = np.array(
            [rng.uniform(0, g.width), rng.uniform(0, g.height), 0.3, 0.2, rng.uniform(-3, 3)]
        )
        exact = K.box_clearance(box, np.zeros((0, 3)), g.rects, g.width, g.height, True)
        got = g.box_clearance(box, cap=2.0)
        if exact < 2.0:
            assert got == pytest.approx(exact, abs=1e-9)
        else:
            assert got >= 2.0 - 1e-9


def _scene(tmp_path: Path, **extra: object) -> Path:
    cells = np.zeros((100, 60), dtype=np.uint8)
    cells[50:52, 0:45] = OCCUPIED  # a wall with a gap at the top
    cells[0:10, 50:60] = UNKNOWN
    save_map(OccupancyMap(cells, 0.05), tmp_path / "room.yaml")
    data = {
        "map": "room.yaml",
        "robots": [{"start": [1.0, 1.0, 0.0], "goal": [4.0, 1.0, 0.0]}],
        **extra,
    }
    (tmp_path / "scene.yaml").write_text(yaml.safe_dump(data))
    return tmp_path / "scene.yaml"


def test_map_scene_loads_relative_map_and_takes_its_extent(tmp_path: Path) -> None:
    sc = load_scenario(_scene(tmp_path))
    assert sc.arena == pytest.approx((5.0, 3.0))
    assert Path(str(sc.map)).is_absolute()
    sim = Simulation(sc)
    # Facing the wall at x = 2.5 m: the beam nearest straight ahead hits it.
    ranges = sim.scan(0)
    x, _, _ = sim.sensor_pose(0)
    k = int(np.abs(sim.laser.angles).argmin())
    assert ranges[k] == pytest.approx((2.5 - x) / math.cos(sim.laser.angles[k]), abs=1e-6)
    obs = sim.observe(0)
    assert len(obs.rects) >= 1  # planners see the wall as boxes


@pytest.mark.parametrize(
    ("start", "needle"),
    [([2.5, 1.0, 0.0], "occupied cell"), ([0.2, 2.8, 0.0], "unknown cell")],
)
def test_start_in_a_solid_cell_is_refused(tmp_path: Path, start: list[float], needle: str) -> None:
    p = _scene(tmp_path)
    data = yaml.safe_load(p.read_text())
    data["robots"][0]["start"] = start
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert needle in str(e.value) and "robots[0].start" in str(e.value)


def test_map_scene_refuses_other_arena_and_orca(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="differs from the extent"):
        load_scenario(_scene(tmp_path, arena=[10.0, 10.0]))
    agent = {"start": [1.0, 2.0], "waypoints": [[1.5, 2.0]], "model": "orca"}
    with pytest.raises(ConfigError, match="ORCA agents cannot see map walls"):
        load_scenario(_scene(tmp_path, agents=[agent]))


def test_missing_map_file_is_one_line(tmp_path: Path) -> None:
    p = _scene(tmp_path)
    (tmp_path / "room.yaml").unlink()
    with pytest.raises(ConfigError) as e:
        load_scenario(p)
    assert "room.yaml" in str(e.value) and "\n" not in str(e.value)


def test_circles_on_top_of_a_map_collide(tmp_path: Path) -> None:
    sc = load_scenario(_scene(tmp_path, circles=[[1.8, 1.0, 0.2]]))
    sim = Simulation(sc)
    box = np.array([1.8, 1.0, 0.3, 0.2, 0.0])
    assert sim.world.static_clearance(box) == 0.0
    far = np.array([1.0, 2.5, 0.3, 0.2, 0.0])
    assert sim.world.static_clearance(far) > 0.0


@pytest.mark.parametrize("family", sorted(MAP_FAMILIES))
def test_map_families_are_valid_and_deterministic(family: str) -> None:
    a = make_scenario(family, 0)
    assert a == make_scenario(family, 0)
    assert a.map is not None and a.route == "auto"
    if family.endswith("_crowd"):
        assert 25 <= len(a.agents) <= 35
        assert {ag.model for ag in a.agents} == {"social_force"}


def test_pedestrians_stay_out_of_map_walls() -> None:
    sc = make_scenario("hall_crowd", 0)
    sim = Simulation(sc)
    g = sim.world.grid
    assert g is not None
    for _ in range(100):
        sim.step([(0.0, 0.0)])
    pos, _, rad, _ = sim.world.agent_discs()
    for p, r in zip(pos, rad, strict=True):
        c = g.cell_of(float(p[0]), float(p[1]))
        assert c is not None and g.distance[c] > r - g.resolution


def test_one_route_of_a_map_family() -> None:
    from navkit.scenarios import MAP_ROUTES, is_family, resolve_scenario

    for seed in range(4):
        sc = resolve_scenario("office_route1", seed)
        assert sc.robots[0].start == MAP_ROUTES["office"][1][0]
        assert sc.family == "office_route1"
    crowd = [make_scenario("hall_crowd_route0", s) for s in (0, 1)]
    assert crowd[0].robots == crowd[1].robots and crowd[0].agents != crowd[1].agents
    assert is_family("warehouse_route2") and not is_family("warehouse_route9x")
    with pytest.raises(ConfigError, match="hall has routes 0-1, not 5"):
        make_scenario("hall_route5", 0)
