"""Global routes and sub-goals (:mod:`navkit.routes`), and the guarantee that scenes without a
map or a route behave exactly as before routes existed.

The fingerprints below were computed from the code before maps and routes were added: for each
episode, a hash of the ``states`` array rounded to 1e-9 and the metrics. Any change in how an
existing scene is simulated, sensed or planned shows up here.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from navkit.metrics import episode_metrics
from navkit.registry import make_planner
from navkit.scenarios import make_scenario
from navkit.sim import run_episode

_KEYS = ("outcome", "n_collisions", "length", "time", "curvature", "delta_theta", "min_clearance")

#: "family/planner/seed" -> per robot [states hash, *metrics of _KEYS].
FINGERPRINTS: dict[str, list[list[object]]] = {
    "static16/straight/0": [
        ["de976bb1553b25fe", "collision_static", 1.0, 1.17, 2.2, 0.375638329, 0.044839078, 0.0]
    ],
    "static16/straight/1": [
        ["6be044d571481770", "collision_static", 1.0, 1.65, 3.0, 0.017430599, 0.00412247, 0.0]
    ],
    "static16/straight/2": [
        ["f87dcbd5d5cf9d6d", "collision_static", 1.0, 0.69, 1.4, 0.428333732, 0.057395493, 0.0]
    ],
    "static16/teb/0": [
        [
            "45f020300936a50a",
            "success",
            0.0,
            5.197923193,
            9.0,
            0.153535267,
            0.010011622,
            0.059715757,
        ]
    ],
    "static16/teb/1": [
        [
            "8a7fe1af25db3f75",
            "success",
            0.0,
            6.025585781,
            10.4,
            0.37853844,
            0.024542946,
            0.062194124,
        ]
    ],
    "static16/teb/2": [
        [
            "eee2dfe7796a33ed",
            "success",
            0.0,
            6.507123849,
            11.2,
            0.495161878,
            0.027138683,
            0.043572301,
        ]
    ],
    "dyn4x4/straight/0": [
        ["75aa45a63f58c2e9", "collision_static", 1.0, 2.37, 4.2, 0.014717262, 0.003556773, 0.0]
    ],
    "dyn4x4/straight/1": [
        [
            "6044e325e899db45",
            "collision_static",
            1.0,
            1.469358745,
            2.7,
            0.72352406,
            0.057087338,
            0.0,
        ]
    ],
    "dyn4x4/straight/2": [
        ["8ce51b457245cf7f", "success", 0.0, 4.77, 8.2, 0.096103604, 0.012130291, 0.071789904]
    ],
    "agents8/straight/0": [
        ["40265f2a8b683ebe", "collision_static", 1.0, 0.87, 1.7, 0.0, 0.0, 0.0],
        ["47d07558d598a877", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["2b8eacb80faa03fa", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["b4f1dde26d4218d7", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["019a36a3a6fade9e", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["6ce2d3e8737573df", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["9abbc790490f962f", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
        ["46a7f588245f9039", "collision_robot", 1.0, 2.19, 3.9, 0.0, 0.0, 0.0],
    ],
    "agents8/straight/1": [
        ["34f5cc9fe4a1e038", "collision_robot", 1.0, 2.01, 3.6, 0.0, 0.0, 0.0],
        ["9d8ac917aca576ba", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["2107dfe486c8b744", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["033a2d2c4eb7ea3d", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["d3ea189c12502bc6", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["7c44a19b32ba8098", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["8dd2cb752834b3c9", "collision_robot", 1.0, 2.07, 3.7, 0.0, 0.0, 0.0],
        ["f904ba83a1f82cbb", "collision_robot", 1.0, 2.01, 3.6, 0.0, 0.0, 0.0],
    ],
    "agents8/straight/2": [
        ["2a4c853c1c70f01e", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["5ed8153fa300398d", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["02d763496d94930f", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["990752b01b2cc2a5", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["642fe9d464a4478d", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["a2553862a01e0ff5", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["a4cf0bf5c091f849", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
        ["af28b9e88e0fd8eb", "collision_robot", 1.0, 1.83, 3.3, 0.0, 0.0, 0.0],
    ],
    "static16/pathrl/0": [
        [
            "b4a6bfee1bd1cb1e",
            "success",
            0.0,
            5.593588339,
            9.6,
            0.484173213,
            0.023780706,
            0.018891016,
        ]
    ],
    "static16/ompl/0": [
        [
            "ae4f49cf4c8df464",
            "timeout",
            0.0,
            5.123173582,
            10.0,
            0.233014447,
            0.013172959,
            0.107653574,
        ]
    ],
    "dyn4x4/teb/0": [
        [
            "65a69cf169879616",
            "success",
            0.0,
            4.143523904,
            9.1,
            0.380595846,
            0.029994801,
            0.060045867,
        ]
    ],
}
_MAX_STEPS = {"straight": 200, "teb": 120, "pathrl": 150, "ompl": 100}
_MAX_STEPS_OF = {"agents8/straight": 150, "dyn4x4/teb": 100}


def _fingerprint(family: str, planner: str, seed: int) -> list[list[object]]:
    steps = _MAX_STEPS_OF.get(f"{family}/{planner}", _MAX_STEPS[planner])
    sc = make_scenario(family, seed)
    eps = run_episode(sc, make_planner(planner), seed=seed, max_steps=steps, record_scene=False)
    rows: list[list[object]] = []
    for ep in eps:
        m = episode_metrics(ep)
        h = hashlib.sha256(np.round(ep.states, 9).tobytes()).hexdigest()[:16]
        rows.append([h] + [m[k] if isinstance(m[k], str) else round(float(m[k]), 9) for k in _KEYS])
    return rows


_FAST = [k for k in FINGERPRINTS if "/straight/" in k or k == "static16/teb/0"]
_SLOW = [k for k in FINGERPRINTS if k not in _FAST]


@pytest.mark.parametrize("key", _FAST)
def test_existing_scenes_unchanged(key: str) -> None:
    family, planner, seed = key.split("/")
    assert _fingerprint(family, planner, int(seed)) == FINGERPRINTS[key]


@pytest.mark.slow
@pytest.mark.parametrize("key", _SLOW)
def test_existing_scenes_unchanged_all(key: str) -> None:
    family, planner, seed = key.split("/")
    assert _fingerprint(family, planner, int(seed)) == FINGERPRINTS[key]
