"""navkit's ORCA against a stored RVO2 trajectory: the port is faithful.

The reference positions below were computed by RVO2 2.0 (the C++ library through the
sybrenstuvel/Python-RVO2 binding, every ``float`` of the library and the binding changed
to ``double``, built with ``-O3``) on the scene of :func:`_scene`: ten agents crossing a 6 m
x 6 m arena around a rotated box, the arena walls given to RVO2 as the four convex blocks
navkit's ORCA places outside the bounds, the preferred velocity set each step exactly as
``OrcaAgents.preferred_velocities_dt`` computes it. With ``safety_margin: 0`` navkit
reproduces them to 1.3e-13 m (both backends), linearProgram3 (93 agent-steps) and the
obstacle lines included; RVO2 as shipped (float32) differs from them by up to 3e-5 m. RVO2 is
not needed to run this test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit.agents import AgentContext, AgentSpec
from navkit.crowds.orca import OrcaAgents

DT = 0.1
BOUNDS = (0.0, 0.0, 6.0, 6.0)
BOX = (3.0, 3.0, 0.8, 0.5, 0.6)  # centre [m], length and width [m], heading [rad]

REFERENCE: dict[int, list[tuple[float, float]]] = {
    20: [
        (4.2184804928702535, 2.790249273584262),
        (3.7548132467217012, 3.6337014094157327),
        (3.5392790602060114, 4.20470167614571),
        (2.813648910616418, 4.316751731285137),
        (1.9098429729278774, 3.791176160132701),
        (1.7364410401824504, 2.9933622537337747),
        (2.211950919871004, 2.393893973049245),
        (2.5826831165337825, 1.7695298264672752),
        (3.320599660892084, 2.1512798875359413),
        (3.9249717946338167, 2.120041667187624),
    ],
    40: [
        (3.619269450787914, 2.3315554009854815),
        (3.672800102734579, 3.2418664864262445),
        (3.8039780566467782, 3.7661333467896254),
        (3.3247613814180395, 4.037423258405449),
        (2.676213302849432, 3.8337590130580494),
        (2.417418596059216, 3.2661085508414134),
        (2.3378002479615616, 2.749495357172937),
        (2.4791411859612484, 2.2042162285561417),
        (3.0680691281548227, 2.3637868938500457),
        (3.0385987763183135, 1.8396674498360939),
    ],
    60: [
        (3.1352850341046015, 2.0148461182939386),
        (3.5404430768810338, 2.575095938402815),
        (3.801027937474139, 3.037133866896314),
        (3.7470337388246584, 3.560921944560081),
        (3.395070987926556, 3.9376109651768694),
        (2.973706513883707, 3.6142927435244414),
        (2.485915102513837, 3.4332250999650737),
        (2.2682102427588555, 2.9714194037149504),
        (2.662248340671541, 2.3399453944802486),
        (1.7041335540726419, 2.688410199582041),
    ],
    80: [
        (1.5909097776123855, 2.3476053749899384),
        (2.1228254994799007, 1.821023627176453),
        (3.272282019309569, 1.4320361183507964),
        (3.83626010507045, 1.8542100263553758),
        (4.715892751654042, 2.742591109404173),
        (4.288774102328316, 3.52190828360834),
        (3.680448950238725, 4.183115784911537),
        (2.7053971136909136, 4.408130871681091),
        (2.1981585851483483, 3.852108455448296),
        (0.8059075062054863, 3.6898971870319306),
    ],
}
"""RVO2 (float64) positions [m] of the ten agents after the given number of steps."""


def _scene() -> list[AgentSpec]:
    specs = []
    for k in range(10):
        a = 2 * math.pi * k / 10 + 0.13 * math.sin(3.7 * k)
        start = (3.0 + 2.4 * math.cos(a), 3.0 + 2.4 * math.sin(a))
        goal = (3.0 - 2.3 * math.cos(a + 0.2), 3.0 - 2.3 * math.sin(a + 0.2))
        specs.append(
            AgentSpec(
                start=start,
                waypoints=(goal,),
                model="orca",
                radius=0.25 + 0.01 * (k % 3),
                speed=0.8 + 0.05 * (k % 5),
            )
        )
    return specs


@pytest.mark.parametrize("backend", ["numba", "python"])
def test_orca_reproduces_the_float64_rvo2_trajectory(backend: str) -> None:
    group = OrcaAgents(
        _scene(), np.random.default_rng(0), params={"safety_margin": 0.0, "backend": backend}
    )
    ctx = AgentContext(rects=np.array([BOX]), bounds=BOUNDS)
    for k in range(1, max(REFERENCE) + 1):
        group.step(DT, ctx)
        if k in REFERENCE:
            np.testing.assert_allclose(group.positions, REFERENCE[k], rtol=0.0, atol=1e-9)
    assert group.infeasible_count > 0  # linearProgram3 was exercised


def test_the_reference_scene_needs_the_obstacles() -> None:
    """Without the box the agents take other paths: the comparison above does test the
    obstacle lines."""
    group = OrcaAgents(_scene(), np.random.default_rng(0), params={"safety_margin": 0.0})
    ctx = AgentContext(bounds=BOUNDS)
    for _ in range(max(REFERENCE)):
        group.step(DT, ctx)
    assert np.abs(group.positions - REFERENCE[max(REFERENCE)]).max() > 0.05
