"""Rendering of scenarios and episodes (kept apart from the simulation, as HighwayEnv does).

:func:`episode_figure` draws the arena, the occupancy grid of a map scene (free cells white,
occupied :data:`OCCUPIED_GREY`, unknown :data:`UNKNOWN_GREY`), static obstacles, the global
route of a routed episode (:data:`ROUTE_COLOUR`, dashed), agents' trajectories, the planned
paths and the driven trajectories; :func:`plot_episodes` writes it to a PNG.
:func:`animate_episodes` writes an animated GIF (matplotlib's Pillow writer) so crowd motion
can be watched.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from navkit.robot import footprint_box
from navkit.scenarios import Scenario
from navkit.sim import Episode

ROBOT_COLOURS = [
    "tab:blue",
    "tab:orange",
    "tab:purple",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:red",
]
OCCUPIED_GREY = 0.15
"""Grey level (0 black, 1 white) of an occupied map cell."""
UNKNOWN_GREY = 0.55
"""Grey level of an unknown map cell (solid in the simulated world, drawn apart)."""
ROUTE_COLOUR = "#e6ab02"
"""Colour of the global route (dark yellow: apart from the robots' and the plans' colours)."""


def _draw_map(ax: Any, scenario: Scenario) -> None:
    """The occupancy grid of a map scene as an image of its cells (scene frame)."""
    from navkit.maps import OCCUPIED, UNKNOWN

    grid = scenario.occupancy_map()
    if grid is None:
        return
    grey = np.ones(grid.cells.shape)
    grey[grid.cells == OCCUPIED] = OCCUPIED_GREY
    grey[grid.cells == UNKNOWN] = UNKNOWN_GREY
    ax.imshow(
        grey.T,  # cells[i, j]: i along x, j along y; imshow rows are y
        origin="lower",
        extent=(0.0, grid.width, 0.0, grid.height),
        cmap="gray",
        vmin=0.0,
        vmax=1.0,
        interpolation="nearest",
        zorder=0,
    )


def _draw_route(ax: Any, route: np.ndarray | None) -> None:
    if route is not None and len(route):
        ax.plot(route[:, 0], route[:, 1], "--", color=ROUTE_COLOUR, lw=2.0, zorder=1, label="route")


def _setup(scenario: Scenario) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    from navkit.geometry import rect_corners

    w, h = scenario.arena
    fig, ax = plt.subplots(figsize=(6, 6 * h / w), dpi=100)
    ax.set_xlim(-0.2, w + 0.2)
    ax.set_ylim(-0.2, h + 0.2)
    ax.set_aspect("equal")
    _draw_map(ax, scenario)
    ax.add_patch(Rectangle((0, 0), w, h, fill=False, lw=2 if scenario.walls else 0.5, ec="k"))
    for c in scenario.circles:
        ax.add_patch(Circle(c[:2], c[2], color="0.3"))
    if scenario.rects:
        for corners in rect_corners(scenario.rects_array):
            ax.add_patch(Polygon(corners, closed=True, color="0.3"))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return fig, ax, plt


def _robot_polygon(scenario: Scenario, pose: np.ndarray) -> np.ndarray:
    from navkit.geometry import rect_corners

    return rect_corners(footprint_box(scenario.robot, *pose)[None])[0]


def plot_episodes(
    scenario: Scenario, episodes: list[Episode], path: str | Path, title: str | None = None
) -> None:
    """Draw ``episodes`` (one per robot) of ``scenario`` to the image file ``path``."""
    import matplotlib.pyplot as plt

    fig = episode_figure(scenario, episodes, title)
    fig.savefig(path)
    plt.close(fig)


def episode_figure(scenario: Scenario, episodes: list[Episode], title: str | None = None) -> Any:
    """The matplotlib figure of ``episodes`` (one per robot) of ``scenario`` (the caller
    closes it)."""
    from matplotlib.patches import Circle, Polygon

    fig, ax, _plt = _setup(scenario)
    for ep in episodes:
        _draw_route(ax, ep.route)
    scene = episodes[0].scene if episodes else None
    if scene is not None and scene.agent_positions and len(scene.agent_radii):
        traj = np.array(scene.agent_positions)  # (T, N, 2)
        for j in range(traj.shape[1]):
            colour = "tab:green" if scene.agent_kinds[j] == "pedestrian" else "tab:gray"
            ax.plot(traj[:, j, 0], traj[:, j, 1], ".", ms=1.5, color=colour, alpha=0.5)
            ax.add_patch(Circle(traj[-1, j], scene.agent_radii[j], fc="none", ec=colour))
    for ep in episodes:
        colour = ROBOT_COLOURS[ep.robot_index % len(ROBOT_COLOURS)]
        for _, poses in ep.plans:
            ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:red", lw=0.8, alpha=0.6)
        ax.plot(ep.states[:, 0], ep.states[:, 1], "-", color=colour, lw=1.5)
        ax.add_patch(Polygon(_robot_polygon(scenario, ep.states[0, :3]), fc="none", ec=colour))
        ax.add_patch(Polygon(_robot_polygon(scenario, ep.states[-1, :3]), fc=colour, alpha=0.7))
        ax.plot(ep.goal[0], ep.goal[1], "*", color=colour, ms=12)
        ax.add_patch(
            Circle(
                (float(ep.goal[0]), float(ep.goal[1])),
                scenario.goal_tolerance,
                fc="none",
                ec=colour,
                ls="--",
            )
        )
    if title is None and episodes:
        e = episodes[0]
        outs = ", ".join(sorted({x.outcome.value for x in episodes}))
        title = f"{scenario.name} - {e.planner}" + (f" + {e.follower}" if e.follower else "")
        title += f" - {outs}"
    ax.set_title(title or scenario.name, fontsize=9)
    fig.tight_layout()
    return fig


def animate_episodes(
    scenario: Scenario, episodes: list[Episode], path: str | Path, fps: int = 10, every: int = 1
) -> None:
    """Write an animated GIF of the run (robots, their plans, agents) to ``path``."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.patches import Circle, Polygon

    scene = episodes[0].scene
    if scene is None:
        raise ValueError("episodes were run without record_scene; nothing to animate")
    fig, ax, plt = _setup(scenario)
    n_frames = len(scene.times)
    robot_patches = []
    trails = []
    for ep in episodes:
        _draw_route(ax, ep.route)
        colour = ROBOT_COLOURS[ep.robot_index % len(ROBOT_COLOURS)]
        patch = Polygon(_robot_polygon(scenario, ep.states[0, :3]), fc=colour, alpha=0.8)
        ax.add_patch(patch)
        robot_patches.append(patch)
        (trail,) = ax.plot([], [], "-", color=colour, lw=1.2)
        trails.append(trail)
        ax.plot(ep.goal[0], ep.goal[1], "*", color=colour, ms=10)
    plan_lines = [ax.plot([], [], "-", color="tab:red", lw=0.8)[0] for _ in episodes]
    agent_patches = []
    for j in range(len(scene.agent_radii)):
        colour = "tab:green" if scene.agent_kinds[j] == "pedestrian" else "tab:gray"
        c = Circle(scene.agent_positions[0][j], scene.agent_radii[j], fc=colour, alpha=0.7)
        ax.add_patch(c)
        agent_patches.append(c)
    label = ax.text(0.02, 0.98, "", transform=ax.transAxes, va="top", fontsize=8)

    def draw(k: int) -> list[Any]:
        for ep, patch, trail, pl in zip(episodes, robot_patches, trails, plan_lines, strict=True):
            kk = min(k, len(ep.states) - 1)
            patch.set_xy(_robot_polygon(scenario, ep.states[kk, :3]))
            trail.set_data(ep.states[: kk + 1, 0], ep.states[: kk + 1, 1])
            t = k * ep.dt
            current = [p for (tp, p) in ep.plans if tp <= t + 1e-9]
            if current:
                pl.set_data(current[-1][:, 0], current[-1][:, 1])
        for j, c in enumerate(agent_patches):
            c.center = tuple(scene.agent_positions[k][j])
        label.set_text(f"t = {scene.times[k]:.1f} s")
        return [*robot_patches, *trails, *plan_lines, *agent_patches, label]

    frames = range(0, n_frames, max(1, every))
    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(str(path), writer=PillowWriter(fps=max(1, math.ceil(fps / max(1, every)))))
    plt.close(fig)
