import math

import pytest

from declutter.tasks.metrics import min_feedback_vertex_set, yaw_error_deg


@pytest.mark.parametrize(
    "yaw, goal, order, expected",
    [
        (0.0, math.radians(170), 1, 170.0),
        (0.0, math.radians(190), 1, 170.0),
        (0.0, math.pi, 2, 0.0),
        (0.0, math.radians(100), 2, 80.0),
        (math.radians(95), 0.0, 4, 5.0),
        (math.radians(-44), 0.0, 4, 44.0),
    ],
)
def test_symmetric_rotation_error(yaw, goal, order, expected):
    assert yaw_error_deg(yaw, goal, order) == pytest.approx(expected, abs=1e-9)


def test_continuous_symmetry_has_no_rotation_error():
    assert math.isnan(yaw_error_deg(1.0, 2.0, 0))


def test_feedback_vertex_set():
    assert min_feedback_vertex_set([1, 2, 3], set()) == 0
    assert min_feedback_vertex_set([1, 2], {(1, 2), (2, 1)}) == 1
    two_swaps = {(1, 2), (2, 1), (3, 4), (4, 3)}
    assert min_feedback_vertex_set([1, 2, 3, 4], two_swaps) == 2
    triangle_with_chord = {(1, 2), (2, 3), (3, 1), (1, 3)}
    assert min_feedback_vertex_set([1, 2, 3], triangle_with_chord) == 1
    chain = {(1, 2), (2, 3)}
    assert min_feedback_vertex_set([1, 2, 3], chain) == 0
