"""Plots of map scenes (:mod:`navkit.render`): the occupancy grid and the global route are
drawn, read back from the rendered pixels at known scene points."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_rgb
from scipy import ndimage

from navkit.maps import FREE, OCCUPIED
from navkit.registry import make_follower, make_planner
from navkit.render import ROUTE_COLOUR, episode_figure
from navkit.scenarios import Scenario, make_scenario
from navkit.sim import Episode, run_episode


def _pixels(fig: Any) -> tuple[np.ndarray, Any]:
    fig.canvas.draw()
    rgb = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].astype(float) / 255.0
    return rgb, fig.axes[0]


def _at(rgb: np.ndarray, ax: Any, x: float, y: float) -> np.ndarray:
    """The colour of the pixel at scene point (x, y) [m]."""
    px, py = ax.transData.transform((x, y))
    return rgb[round(float(rgb.shape[0] - py)), round(float(px))]


def _deepest(mask: np.ndarray, h: float) -> tuple[float, float]:
    """Scene point [m] of the cell of ``mask`` farthest from any cell outside it."""
    d = ndimage.distance_transform_edt(mask)
    i, j = np.unravel_index(int(np.argmax(d)), d.shape)
    return (i + 0.5) * h, (j + 0.5) * h


@pytest.fixture(scope="module")
def hall() -> tuple[Scenario, Episode]:
    sc = make_scenario("hall_route0", 0)
    ep = run_episode(
        sc, make_planner("straight"), make_follower("pure_pursuit"), max_steps=5, record_scene=False
    )[0]
    return sc, ep


def test_occupied_cells_are_dark_and_free_cells_light(hall: tuple[Scenario, Episode]) -> None:
    import matplotlib.pyplot as plt

    sc, ep = hall
    grid = sc.occupancy_map()
    assert grid is not None and ep.route is not None
    fig = episode_figure(sc, [ep])
    rgb, ax = _pixels(fig)
    plt.close(fig)
    ox, oy = _deepest(grid.cells == OCCUPIED, grid.resolution)
    assert grid.state_at(ox, oy) == OCCUPIED
    assert _at(rgb, ax, ox, oy).max() < 0.3
    # A free cell far from walls, the route and the robot's few steps.
    free = grid.cells == FREE
    for p in np.vstack((ep.route[:, :2], ep.states[:, :2])):
        i, j = int(p[0] / grid.resolution), int(p[1] / grid.resolution)
        free[max(i - 30, 0) : i + 30, max(j - 30, 0) : j + 30] = False
    fx, fy = _deepest(free, grid.resolution)
    assert _at(rgb, ax, fx, fy).min() > 0.9


def _route_share(sc: Scenario, ep: Episode, route: np.ndarray) -> float:
    """Share of points along the route's segments drawn in the route colour."""
    import matplotlib.pyplot as plt

    fig = episode_figure(sc, [ep])
    rgb, ax = _pixels(fig)
    plt.close(fig)
    want = np.array(to_rgb(ROUTE_COLOUR))
    hits = []
    for a, b in zip(route[1:-2, :2], route[2:-1, :2], strict=True):  # away from start and goal
        for t in np.linspace(0.1, 0.9, 25):
            p = a + t * (b - a)
            hits.append(np.abs(_at(rgb, ax, *p) - want).max() < 0.1)
    return float(np.mean(hits))


def test_the_global_route_is_drawn(hall: tuple[Scenario, Episode]) -> None:
    sc, ep = hall
    assert ep.route is not None and len(ep.route) >= 4
    # Dashed: most, not all, points of the line carry its colour.
    assert _route_share(sc, ep, ep.route) > 0.4
    # Without a route on the episode, those points are not in the route colour.
    bare = Episode(**{**ep.__dict__, "route": None})
    assert _route_share(sc, bare, ep.route) < 0.05
