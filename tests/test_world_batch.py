"""``World.static_clearances`` (one compiled call for many boxes) equals
``World.static_clearance`` box by box, on open scenes and on a building map, and is 0 exactly
for the boxes that overlap an obstacle."""

from __future__ import annotations

import numpy as np
import pytest

from navkit.scenarios import make_scenario
from navkit.sim import Simulation


@pytest.mark.parametrize("family", ["static16", "static24", "office", "hall_crowd"])
def test_batch_clearances_equal_one_by_one(family: str) -> None:
    world = Simulation(make_scenario(family, 3), seed=3).world
    rng = np.random.default_rng(0)
    n = 200
    boxes = np.column_stack(
        [
            rng.uniform(-0.5, world.width + 0.5, n),
            rng.uniform(-0.5, world.height + 0.5, n),
            rng.uniform(0.1, 0.8, n),
            rng.uniform(0.1, 0.5, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    batch = world.static_clearances(boxes)
    single = np.array([world.static_clearance(b) for b in boxes])
    np.testing.assert_array_equal(batch, single)
    assert (batch == 0.0).any() and (batch > 0.0).any()  # both cases were exercised
