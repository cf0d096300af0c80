"""Geometry queries against hand-computed answers."""

import math

import numpy as np
import pytest

from navkit.geometry import (
    box_clearance,
    box_collides,
    point_circle_distance,
    point_rect_distance,
    rect_corners,
)


def test_point_rect_distance_axis_and_rotated():
    rect = np.array([[0.0, 0.0, 2.0, 1.0, 0.0]])
    pts = np.array([[2.0, 0.0], [0.0, 1.5], [2.0, 1.5], [0.2, 0.1]])
    d = point_rect_distance(pts, rect)[:, 0]
    assert d == pytest.approx([1.0, 1.0, math.hypot(1.0, 1.0), 0.0])
    rot = np.array([[0.0, 0.0, 2.0, 1.0, math.pi / 2]])
    assert point_rect_distance(np.array([[0.0, 2.0]]), rot)[0, 0] == pytest.approx(1.0)


def test_point_circle_distance():
    d = point_circle_distance(np.array([[3.0, 4.0], [0.1, 0.0]]), np.array([[0.0, 0.0, 1.0]]))
    assert d[:, 0] == pytest.approx([4.0, 0.0])


def test_box_box_clearance_and_overlap():
    a = np.array([0.0, 0.0, 2.0, 2.0, 0.0])
    b = np.array([[3.0, 0.0, 2.0, 2.0, 0.0]])
    assert box_clearance(a, np.zeros((0, 3)), b)[1] == pytest.approx(1.0)
    # A diamond whose corner points at the box: distance from (1,0) to the corner (3-sqrt2,0).
    c = np.array([[3.0, 0.0, 2.0, 2.0, math.pi / 4]])
    assert box_clearance(a, np.zeros((0, 3)), c)[1] == pytest.approx(2.0 - math.sqrt(2.0))
    # Crossing bars overlap without any corner inside the other.
    bar1 = np.array([0.0, 0.0, 4.0, 0.2, 0.0])
    bar2 = np.array([[0.0, 0.0, 4.0, 0.2, math.pi / 2]])
    assert box_collides(bar1, np.zeros((0, 3)), bar2)
    assert box_clearance(bar1, np.zeros((0, 3)), bar2)[1] == 0.0


def test_box_circle_collision():
    box = np.array([0.0, 0.0, 0.3, 0.2, 0.0])
    assert box_collides(box, np.array([[0.3, 0.0, 0.16]]), np.zeros((0, 5)))
    assert not box_collides(box, np.array([[0.3, 0.0, 0.14]]), np.zeros((0, 5)))
    assert box_clearance(box, np.array([[0.3, 0.0, 0.1]]), np.zeros((0, 5)))[0] == pytest.approx(
        0.05
    )


def test_rect_corners_ccw():
    c = rect_corners(np.array([[1.0, 1.0, 2.0, 1.0, 0.0]]))[0]
    assert c.tolist() == [[2.0, 1.5], [0.0, 1.5], [0.0, 0.5], [2.0, 0.5]]
