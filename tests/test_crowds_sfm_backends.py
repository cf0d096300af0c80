"""Social force: the compiled backend steps bit for bit as the numpy reference.

The numba kernels repeat the reference's float operations in its order, with numpy's
pairwise summation for the sums over agents and obstacles and numpy's own ``arctan2`` and
``exp`` (see the module docstring of :mod:`navkit.crowds.social_force`). These tests run
both backends side by side on crowds that exercise every term: agent pairs (fewer and more
than 8 and than 128 per row, where numpy's summation changes its grouping), robots in
``ctx.others``, discs, boxes (an agent starting inside one), the walls, arrival on a final
goal and every ``on_arrival`` rule.
"""

from __future__ import annotations

import numpy as np
import pytest

from navkit.agents import AgentContext, AgentSpec, ExternalAgents
from navkit.config import ConfigError
from navkit.crowds.social_force import SocialForceAgents, SocialForceParams, _nb_sum

DT = 0.1


def _crowd(
    n: int, seed: int, backend: str, arena: float, on_arrival: str, **params: object
) -> SocialForceAgents:
    rng = np.random.default_rng(seed)
    specs = [
        AgentSpec(
            start=(float(rng.uniform(0.5, arena - 0.5)), float(rng.uniform(0.5, arena - 0.5))),
            waypoints=tuple(
                (float(rng.uniform(0.5, arena - 0.5)), float(rng.uniform(0.5, arena - 0.5)))
                for _ in range(2)
            ),
            model="social_force",
            speed=float(rng.uniform(0.3, 1.2)),
            radius=float(rng.uniform(0.15, 0.3)),
            on_arrival=on_arrival,  # type: ignore[arg-type]
        )
        for _ in range(n)
    ]
    return SocialForceAgents(
        specs, np.random.default_rng(seed), params={"backend": backend, **params}
    )


@pytest.mark.parametrize(
    ("n", "n_circles", "n_rects", "n_robots", "on_arrival", "walls"),
    [
        (1, 0, 0, 0, "stop", True),  # a lone agent: no pair term at all
        (2, 4, 0, 1, "loop", True),  # dyn4x4's social-force half
        (3, 0, 0, 1, "pingpong", True),
        (9, 3, 2, 2, "new_goal", False),  # rows of 11 > 8 summands
        (20, 2, 140, 3, "loop", True),  # 140 boxes per row > 128: numpy splits the sum
        (130, 0, 1, 0, "stop", True),  # rows of 130 agents
    ],
)
def test_numba_steps_bit_for_bit_as_numpy(
    n: int, n_circles: int, n_rects: int, n_robots: int, on_arrival: str, walls: bool
) -> None:
    arena = 10.0 if n < 20 else 25.0
    rng = np.random.default_rng(n * 1000 + n_rects)
    circles = np.column_stack(
        (rng.uniform(0, arena, (n_circles, 2)), rng.uniform(0.1, 0.6, n_circles))
    )
    rects = np.column_stack(
        (
            rng.uniform(0, arena, (n_rects, 2)),
            rng.uniform(0.2, 1.5, (n_rects, 2)),
            rng.uniform(-3.0, 3.0, n_rects),
        )
    )
    ref = _crowd(n, n, "numpy", arena, on_arrival, walls=walls)
    fast = _crowd(n, n, "numba", arena, on_arrival, walls=walls)
    if n_rects:  # one agent starts inside a box: the force pushes it out through a face
        for g in (ref, fast):
            g.positions = g.positions.copy()
            g.positions[0] = rects[0, :2] + 0.01
    start = fast.positions.copy()
    steps = 60 if n > 100 else 150
    for _ in range(steps):
        robots = ExternalAgents(
            rng.uniform(0, arena, (n_robots, 2)),
            rng.normal(size=(n_robots, 2)) * 0.4,
            np.full(n_robots, 0.3),
        )
        ctx = AgentContext(circles, rects, (0.0, 0.0, arena, arena), robots)
        ref.step(DT, ctx)
        fast.step(DT, ctx)
        np.testing.assert_array_equal(fast.positions, ref.positions)
        np.testing.assert_array_equal(fast.velocities, ref.velocities)
        np.testing.assert_array_equal(fast.goals, ref.goals)
    assert np.isfinite(fast.positions).all()
    assert np.abs(fast.positions - start).max() > 0.5  # the crowd moved


def test_helbing_interaction_agrees_across_backends() -> None:
    """``helbing`` runs the numpy code under either backend setting."""
    a = _crowd(6, 3, "numpy", 10.0, "loop", interaction="helbing")
    b = _crowd(6, 3, "numba", 10.0, "loop", interaction="helbing")
    ctx = AgentContext(bounds=(0.0, 0.0, 10.0, 10.0))
    for _ in range(50):
        a.step(DT, ctx)
        b.step(DT, ctx)
    np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.parametrize("size", [1, 2, 7, 8, 9, 15, 16, 17, 100, 128, 129, 130, 257, 1000, 4099])
def test_kernel_sum_is_numpys_row_sum(size: int) -> None:
    """Summands of very different magnitudes: any other order of additions (a plain loop,
    or the first element as the start value) rounds differently for most of these rows."""
    rng = np.random.default_rng(size)
    rows = rng.normal(size=(20, size)) * np.exp(rng.normal(size=(20, size)) * 6)
    want = rows.sum(axis=1)
    got = np.array([_nb_sum(np.ascontiguousarray(r), size) for r in rows])
    np.testing.assert_array_equal(got, want)
    if size >= 9:
        plain = np.array([sum(r.tolist()) for r in rows])
        assert (plain != want).any()  # the test can tell the orders apart


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ConfigError, match="backend"):
        SocialForceParams(backend="cuda")  # type: ignore[arg-type]
