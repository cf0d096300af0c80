"""Tests of the PathRL Bézier action: geometry, curvature bound, rewards."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from navkit.learned import bezier

from navkit.config import ConfigError
from navkit.robot import RobotConfig


def test_straight_action_is_straight() -> None:
    ctrl = bezier.control_points(np.zeros(3))
    t = np.linspace(0, 1, 101)
    assert np.allclose(bezier.curvature(ctrl, t), 0.0)
    assert bezier.path_length(ctrl) == pytest.approx(0.4, abs=1e-12)
    assert bezier.curvature_reward(ctrl) == 0.0
    assert bezier.straight_reward(ctrl) == pytest.approx(0.0, abs=1e-9)
    b, _, _ = bezier.evaluate(ctrl, np.array([0.0, 1.0]))
    assert np.allclose(b, [[0, 0], [0.4, 0]])


def test_endpoints_and_longitudinal_linearity() -> None:
    a = np.array([0.3, -0.7, 0.9])
    ctrl = bezier.control_points(a)
    b, db, _ = bezier.evaluate(ctrl, np.linspace(0, 1, 11))
    assert np.allclose(b[0], 0) and np.allclose(b[-1], [0.4, 0.9 * bezier.H_MAX])
    assert np.allclose(b[:, 0], 0.4 * np.linspace(0, 1, 11))  # x(t) = 3 d t
    assert np.allclose(db[:, 0], 0.4)


def test_constant_curvature_of_known_quadratic() -> None:
    # h = (0, h2, 3 h2) ... compare with the closed form 3d|y''|/(9d^2+y'^2)^1.5 at t = 0.
    a = np.array([0.5, -0.2, 0.8])
    h = a * bezier.H_MAX
    d = bezier.D_LONG
    k0 = 3 * d * abs(6 * (h[1] - 2 * h[0])) / (9 * d**2 + (3 * h[0]) ** 2) ** 1.5
    assert bezier.curvature(bezier.control_points(a), np.array([0.0]))[0] == pytest.approx(k0)


def test_mirrored_actions_give_mirrored_paths() -> None:
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, (20, 3)):
        c1, c2 = bezier.control_points(a), bezier.control_points(-a)
        t = np.linspace(0, 1, 51)
        b1, b2 = bezier.evaluate(c1, t)[0], bezier.evaluate(c2, t)[0]
        assert np.allclose(b1[:, 0], b2[:, 0]) and np.allclose(b1[:, 1], -b2[:, 1])
        assert np.allclose(bezier.curvature(c1, t), bezier.curvature(c2, t))
        assert bezier.path_length(c1) == pytest.approx(bezier.path_length(c2))
        assert bezier.curvature_reward(c1) == pytest.approx(bezier.curvature_reward(c2))


def test_straight_reward_negative_off_straight() -> None:
    ctrl = bezier.control_points(np.array([1.0, 1.0, 1.0]))
    assert bezier.path_length(ctrl) > 0.4
    assert bezier.straight_reward(ctrl) < 0
    # eps2 * (L_min - L) scaling.
    assert bezier.straight_reward(ctrl, eps2=100) == pytest.approx(
        0.5 * bezier.straight_reward(ctrl)
    )


def test_every_path_in_box_is_feasible_for_the_robot() -> None:
    k_robot = RobotConfig().max_curvature
    assert k_robot == pytest.approx(5.0, rel=1e-3)
    rng = np.random.default_rng(1)
    actions = list(rng.uniform(-1, 1, (3000, 3)))
    actions += [np.array(v) for v in itertools.product((-1.0, 1.0), repeat=3)]
    worst = max(bezier.max_curvature(a) for a in actions)
    assert worst <= k_robot
    k_box, _ = bezier.box_max_curvature(bezier.H_MAX)
    assert k_box <= k_robot
    assert k_box > 0.95 * k_robot  # the range is not needlessly small


def test_bound_is_tight_just_above_h_max() -> None:
    k_robot = RobotConfig().max_curvature
    h_over = 0.056
    assert bezier.max_curvature(np.array([-1.0, 1.0, 1.0]), h_over) > k_robot


def test_world_poses_follow_robot_pose() -> None:
    ctrl = bezier.control_points(np.zeros(3))
    p = bezier.world_poses(ctrl, np.array([1.0, 2.0, math.pi / 2]), samples=5)
    assert np.allclose(p[:, 0], 1.0) and np.allclose(p[:, 1], 2.0 + np.linspace(0, 0.4, 5))
    assert np.allclose(p[:, 2], math.pi / 2)


def test_bad_action_rejected() -> None:
    with pytest.raises(ConfigError, match="action"):
        bezier.control_points(np.zeros(2))
    with pytest.raises(ConfigError, match="finite"):
        bezier.control_points(np.array([0.0, np.nan, 0.0]))


def test_second_difference_map_is_feasible_and_tight() -> None:
    k_robot = RobotConfig().max_curvature
    bound = bezier.second_difference_bound()
    assert bound == pytest.approx(2 * bezier.S_MAX / (3 * bezier.D_LONG**2))
    assert bound <= k_robot
    rng = np.random.default_rng(2)
    actions = list(rng.uniform(-1, 1, (3000, 3)))
    actions += [np.array(v) for v in itertools.product((-1.0, 1.0), repeat=3)]
    worst = max(bezier.max_curvature(a, action_map="second_difference") for a in actions)
    assert worst <= bound + 1e-9
    # h1 = 0 and s1 = s_max: y'(0) = 0 and |y''(0)| = 6 s_max, so k(0) equals the bound.
    tight = bezier.control_points(np.array([0.0, 1.0, 1.0]), action_map="second_difference")
    assert bezier.curvature(tight, np.array([0.0]))[0] == pytest.approx(bound, rel=1e-9)


def test_second_difference_map_offsets_and_turn() -> None:
    a = np.array([0.5, -0.25, 1.0])
    h = bezier.control_points(a, action_map="second_difference")[1:, 1]
    h1 = 0.5 * bezier.H_MAX
    h2 = 2 * h1 - 0.25 * bezier.S_MAX
    assert np.allclose(h, [h1, h2, 2 * h2 - h1 + bezier.S_MAX])
    # Mirroring the action mirrors the path (the map is odd), as the augmentation assumes.
    m = bezier.control_points(-a, action_map="second_difference")[1:, 1]
    assert np.allclose(m, -h)
    # The sharpest left turn ends far more rotated than the box allows.
    d = bezier.D_LONG
    end = bezier.control_points(np.ones(3), action_map="second_difference")
    box = bezier.control_points(np.array([-1.0, 1.0, 1.0]))
    heading = math.atan2(end[3, 1] - end[2, 1], d)
    assert heading > math.radians(60) > math.atan2(box[3, 1] - box[2, 1], d)
    with pytest.raises(ConfigError, match="action_map"):
        bezier.control_points(a, action_map="spline")


def test_steering_relative_map_is_feasible_for_every_steering() -> None:
    bound = bezier.second_difference_bound()
    rng = np.random.default_rng(5)
    k_robot = RobotConfig().max_curvature
    worst = 0.0
    for _ in range(2000):
        a, k_now = rng.uniform(-1, 1, 3), float(rng.uniform(-k_robot, k_robot))
        worst = max(worst, bezier.max_curvature(a, action_map="steering_relative", kappa_now=k_now))
    for v in itertools.product((-1.0, 1.0), repeat=3):
        for k_now in (-k_robot, 0.0, k_robot):
            k = bezier.max_curvature(np.array(v), action_map="steering_relative", kappa_now=k_now)
            worst = max(worst, k)
    assert worst <= bound + 1e-9
    # the map is used at its bound: full steering plus a full jump reaches it
    tight = bezier.control_points(
        np.array([0.0, 1.0, 0.0]), action_map="steering_relative", kappa_now=k_robot
    )
    assert bezier.curvature(tight, np.array([0.0]))[0] == pytest.approx(bound, rel=1e-9)


@pytest.mark.parametrize("h1_action", [0.0, 0.8, -1.0])
@pytest.mark.parametrize("k_now", [0.0, 1.3, -3.0])
def test_steering_relative_map_starts_at_the_current_curvature(
    h1_action: float, k_now: float
) -> None:
    """a2 = 0: the path's signed start curvature is the robot's, exactly (analytic k(0));
    a2 = +-1 moves it by k_jump; a3 = 0 gives equal second differences (y'' constant)."""

    def signed_k0(ctrl: np.ndarray) -> float:
        _, db, ddb = bezier.evaluate(ctrl, np.array([0.0]))
        return float((db[0, 0] * ddb[0, 1] - db[0, 1] * ddb[0, 0]) / np.hypot(*db[0]) ** 3)

    rel = {"action_map": "steering_relative", "kappa_now": k_now}
    c0 = bezier.control_points(np.array([h1_action, 0.0, 0.4]), **rel)  # type: ignore[arg-type]
    assert signed_k0(c0) == pytest.approx(k_now, abs=1e-9)
    assert c0[1, 1] == pytest.approx(h1_action * bezier.H1_REL)
    up = bezier.control_points(np.array([h1_action, 1.0, 0.0]), **rel)  # type: ignore[arg-type]
    assert signed_k0(up) == pytest.approx(k_now + bezier.K_JUMP, abs=1e-9)
    h = np.concatenate(([0.0], up[1:, 1]))
    s1, s2 = h[2] - 2 * h[1] + h[0], h[3] - 2 * h[2] + h[1]
    assert s1 == pytest.approx(s2, abs=1e-12)
    # odd in (action, steering) jointly: the mirror augmentation's assumption
    a = np.array([0.3, -0.6, 0.9])
    m = bezier.control_points(-a, action_map="steering_relative", kappa_now=-k_now)
    assert np.allclose(m[:, 1], -bezier.control_points(a, **rel)[:, 1])  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="kappa_now"):
        bezier.control_points(a, action_map="steering_relative", kappa_now=math.nan)


def test_batched_world_poses_and_end_curvature_match_the_single_path_functions() -> None:
    rng = np.random.default_rng(3)
    ctrls = np.stack([bezier.control_points(rng.uniform(-1, 1, 3), 0.1) for _ in range(6)])
    pose = np.array([2.0, -1.0, 0.7])
    batch = bezier.world_poses_batch(ctrls, pose, samples=9)
    for k, c in enumerate(ctrls):
        assert np.allclose(batch[k], bezier.world_poses(c, pose, samples=9), atol=1e-12)
    kappa = bezier.end_curvature(ctrls)
    assert np.allclose(np.abs(kappa), [bezier.curvature(c, np.array([1.0]))[0] for c in ctrls])
    # sign: a last control point to the left bends the end of the path counter-clockwise
    left = bezier.control_points(np.array([0.0, 0.0, 1.0]), 0.1)[None]
    assert bezier.end_curvature(left)[0] > 0
