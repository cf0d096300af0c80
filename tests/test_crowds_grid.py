"""The ORCA kernel's grid queries against brute force, and the kernel against the reference
backend on crowds large enough for the grids to matter."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from navkit.agents import AgentContext, AgentSpec, ExternalAgents
from navkit.crowds.orca import (
    OrcaAgents,
    cell_index,
    nearest_neighbors,
    static_grid,
)
from navkit.crowds.spawn import sample_agent_specs, sample_free_positions


def _brute_knn(pos: np.ndarray, radius: float, k: int) -> list[list[int]]:
    d2 = ((pos[:, None, :] - pos[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return [[int(j) for j in row if d2[i, j] < radius * radius] for i, row in enumerate(order)]


def _knn(pos: np.ndarray, radius: float, k: int) -> list[list[int]]:
    n = len(pos)
    nbr = np.full((n, max(k, 1)), -1, dtype=np.int64)
    cnt = np.full(n, -1, dtype=np.int64)
    nearest_neighbors(np.ascontiguousarray(pos, dtype=float), radius, k, nbr, cnt)
    return [nbr[i, : cnt[i]].tolist() for i in range(n)]


@pytest.mark.parametrize(
    "n, side, radius, k",
    [(1, 5.0, 4.0, 10), (30, 10.0, 4.0, 10), (200, 40.0, 3.0, 7), (60, 3.0, 4.0, 5),
     (50, 1000.0, 2.0, 10), (40, 20.0, 4.0, 0)],
)  # fmt: skip
def test_nearest_neighbors_equal_a_stable_brute_force_sort(
    n: int, side: float, radius: float, k: int
) -> None:
    """Sparse, dense, spread far apart (the grid coarsens) and k = 0."""
    pos = np.random.default_rng(n).uniform(-side / 2, side / 2, (n, 2)) + 123.0
    assert _knn(pos, radius, k) == _brute_knn(pos, radius, k)


def test_nearest_neighbors_break_exact_ties_by_index() -> None:
    """Points on a lattice (many exactly equal distances), shuffled, with duplicates and one
    point exactly at the radius (excluded, as RVO2's strict test does)."""
    g = np.arange(8, dtype=float) * 0.5
    pos = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    pos = pos[np.random.default_rng(0).permutation(len(pos))]
    pos = np.concatenate((pos, pos[:5]))
    res = _knn(pos, 1.0, 6)
    assert res == _brute_knn(pos, 1.0, 6)
    i = int(np.flatnonzero((pos == (1.5, 1.5)).all(1))[0])
    assert len(res[i]) == 6  # 4 lattice neighbours at 0.5 m, 4 at 0.707 m: ties cut by index
    at_radius = np.flatnonzero(np.isclose(np.hypot(*(pos - pos[i]).T), 1.0))
    assert len(at_radius) and not set(at_radius) & set(_knn(pos, 1.0, 30)[i])


def test_static_grid_cells_hold_every_box_that_meets_a_query_square() -> None:
    rng = np.random.default_rng(1)
    lo = rng.uniform(0.0, 20.0, (80, 2))
    hi = lo + rng.uniform(0.0, 3.0, (80, 2)) * (rng.random((80, 1)) < 0.8)  # some points
    geom, start, items = static_grid(lo, hi, 1.0)
    x0, y0, inv, nx, ny = float(geom[0]), float(geom[1]), float(geom[2]), int(geom[3]), int(geom[4])
    assert nx * ny <= max(16, 4 * len(lo))
    for p in rng.uniform(-3.0, 23.0, (300, 2)):
        reach = float(rng.uniform(0.1, 2.5))
        got: set[int] = set()
        for cy in range(
            cell_index(p[1] - reach, y0, inv, ny), cell_index(p[1] + reach, y0, inv, ny) + 1
        ):
            for cx in range(
                cell_index(p[0] - reach, x0, inv, nx), cell_index(p[0] + reach, x0, inv, nx) + 1
            ):
                c = cy * nx + cx
                got.update(items[start[c] : start[c + 1]].tolist())
        meets = ((lo <= p + reach) & (hi >= p - reach)).all(axis=1)
        assert set(np.flatnonzero(meets)) <= got
    empty = static_grid(np.zeros((0, 2)), np.zeros((0, 2)), 1.0)
    assert len(empty[2]) == 0 and empty[1].tolist() == [0, 0]


def _big_world(seed: int, n: int) -> tuple[AgentContext, list]:
    """A 24 m x 24 m arena with 10 discs and 30 rotated boxes, ``n`` agents."""
    rng = np.random.default_rng(seed)
    bounds = (0.0, 0.0, 24.0, 24.0)
    cr = rng.uniform(0.2, 0.6, 10)
    cxy = sample_free_positions(rng, cr + 0.3, bounds)
    sizes = rng.uniform(0.4, 1.5, (30, 2))
    rxy = sample_free_positions(
        rng, 0.5 * np.hypot(*sizes.T) + 0.3, bounds, occupied=np.column_stack((cxy, cr + 0.3))
    )
    circles = np.column_stack((cxy, cr))
    rects = np.column_stack((rxy, sizes, rng.uniform(-np.pi, np.pi, 30)))
    ctx = AgentContext(circles=circles, rects=rects, bounds=bounds)
    return ctx, sample_agent_specs(rng, n, bounds, circles, rects)


@pytest.mark.parametrize("offset", [0.0, 1e7])
def test_kernel_equals_the_reference_backend_on_a_large_crowd(offset: float) -> None:
    """80 agents, two robots, 40 obstacles: the grids cover many cells, and the compiled
    kernel still moves every agent bit for bit as the all-pairs Python reference does, also
    with the whole scene 10,000 km from the origin (where rounding is coarse)."""
    ctx, specs = _big_world(3, 80)
    shift = np.array([offset, -offset])
    ctx = AgentContext(
        circles=ctx.circles + np.array([offset, -offset, 0.0]),
        rects=ctx.rects + np.array([offset, -offset, 0.0, 0.0, 0.0]),
        bounds=(offset, -offset, 24.0 + offset, 24.0 - offset),
    )
    specs = [
        replace(
            s,
            start=tuple((np.array(s.start) + shift).tolist()),
            waypoints=tuple(tuple((np.array(w) + shift).tolist()) for w in s.waypoints),
        )
        for s in specs
    ]
    groups = [
        OrcaAgents(specs, np.random.default_rng(3), params={"backend": b, "max_neighbors": 6})
        for b in ("python", "numba")
    ]
    for k in range(120):
        rp = np.array([[2.0 + 0.15 * k, 12.0], [20.0, 3.0 + 0.1 * k]]) + shift
        c = AgentContext(
            circles=ctx.circles,
            rects=ctx.rects,
            bounds=ctx.bounds,
            others=ExternalAgents(rp, np.array([[1.5, 0.0], [0.0, 1.0]]), np.array([0.3, 0.4])),
        )
        for g in groups:
            g.step(0.1, c)
        np.testing.assert_array_equal(groups[0].positions, groups[1].positions)
        np.testing.assert_array_equal(groups[0].velocities, groups[1].velocities)
    assert groups[0].infeasible_count == groups[1].infeasible_count > 0


def test_far_apart_and_non_finite_positions_neither_hang_nor_crash() -> None:
    """A fourth agent a million kilometres away, at infinity or at NaN: the grid coarsens
    or falls back to one cell and the step runs; the three finite agents near each other
    move exactly as the reference backend moves them."""
    specs = [
        AgentSpec(start=(x, 0.0), waypoints=((-x, 0.3),), model="orca", radius=0.3)
        for x in (-2.0, 2.0, 0.5, 3.0)
    ]
    ctx = AgentContext(bounds=(-1e13, -10.0, 1e13, 10.0))
    for extra in ([1e12, 5.0], [np.inf, 0.0], [np.nan, 1.0]):
        groups = []
        for backend in ("python", "numba"):
            g = OrcaAgents(specs, np.random.default_rng(0), params={"backend": backend})
            g.positions[3] = extra
            groups.append(g)
        with np.errstate(invalid="ignore"):
            for _ in range(5):
                for g in groups:
                    g.step(0.1, ctx)
        assert np.isfinite(groups[1].positions[:3]).all()
        np.testing.assert_array_equal(groups[0].positions[:3], groups[1].positions[:3])
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [np.nan, 0.0], [np.inf, 1.0], [1e300, -1e300]])
    assert _knn(pos, 2.0, 3)[:2] == [[1], [0]]
