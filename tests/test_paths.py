"""TrackedPath's end curvature and extension, and pure pursuit on an arc (analytic answers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navkit.followers.pure_pursuit import PurePursuit
from navkit.paths import TrackedPath
from navkit.planning import PathPlan, PlanResult, PlanStatus, validate_result
from navkit.robot import RobotConfig, RobotState


def arc(kappa: float, length: float, n: int = 200) -> np.ndarray:
    """Poses of a left arc of curvature ``kappa`` [1/m] from the origin along +x."""
    s = np.linspace(0.0, length, n)
    th = kappa * s
    return np.stack([np.sin(th) / kappa, (1 - np.cos(th)) / kappa, th], axis=1)


@pytest.mark.parametrize("kappa", [0.5, 2.0, -3.0])
def test_end_curvature_and_arc_extension_lie_on_the_circle(kappa: float) -> None:
    tp = TrackedPath(PathPlan(arc(kappa, 0.4), extension="arc"))
    assert tp.end_curvature() == pytest.approx(kappa, rel=1e-3)
    centre = np.array([0.0, 1.0 / kappa])
    for extra in (0.05, 0.3, 0.6):
        x, y, th = tp.extended_point(tp.length + extra, max_curvature=5.0)
        assert math.hypot(x - centre[0], y - centre[1]) == pytest.approx(1 / abs(kappa), rel=1e-3)
        assert th == pytest.approx(kappa * (tp.length + extra), rel=1e-3)
    # clipped to max_curvature 0: straight along the last pose's heading
    x, y, th = tp.extended_point(tp.length + 0.3, max_curvature=0.0)
    xe, ye, the = tp.poses[-1]
    assert np.allclose([x, y, th], [xe + 0.3 * math.cos(the), ye + 0.3 * math.sin(the), the])
    # the straight extension follows the last segment's direction, whatever the curvature
    for straight in (TrackedPath(PathPlan(arc(kappa, 0.4))), tp):
        ext = None if straight is not tp else "straight"
        x, y, th = straight.extended_point(tp.length + 0.3, 5.0, ext)
        end = straight.point_at(straight.length)
        assert np.allclose(
            [x, y], [end[0] + 0.3 * math.cos(end[2]), end[1] + 0.3 * math.sin(end[2])]
        )
        assert th == end[2]


def test_pure_pursuit_holds_the_arc_steering_with_arc_extension() -> None:
    """On an arc with its look-ahead past the end, pure pursuit's target is on the same
    circle, so its curvature 2 sin(alpha) / l_d is the arc's and delta = atan(L kappa);
    the straight extension aims inside the circle's tangent and steers less."""
    robot = RobotConfig()
    kappa = 2.0
    pp = PurePursuit()
    pp.reset(robot)
    st = RobotState(0.0, 0.0, 0.0, 0.6, math.atan(robot.wheelbase * kappa))
    want = math.atan(robot.wheelbase * kappa)
    got = {}
    for ext in ("arc", "straight"):
        tp = TrackedPath(PathPlan(arc(kappa, 0.3), speed=0.6, extension=ext))  # type: ignore[arg-type]
        got[ext] = pp.command(st, tp, goal_is_path_end=False).delta
    assert got["arc"] == pytest.approx(want, abs=2e-3)
    assert got["straight"] < want - 0.02
    # a path that ends at the goal is always extended straight (arrive aligned)
    tp = TrackedPath(PathPlan(arc(kappa, 0.3), speed=0.6, extension="arc"))
    assert pp.command(st, tp, goal_is_path_end=True).delta == pytest.approx(got["straight"])


def test_unknown_extension_is_an_invalid_output() -> None:
    res = validate_result(
        PlanResult(PlanStatus.OK, PathPlan(arc(1.0, 0.4), extension="spiral")), "path"
    )  # type: ignore[arg-type]
    assert res.status is PlanStatus.INVALID_OUTPUT
    assert "extension 'spiral'" in res.info["error"]
