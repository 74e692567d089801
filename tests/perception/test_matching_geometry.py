"""Top-down crops, the instance-cell index and template rotation estimates, on drawn scenes."""

import math

import numpy as np
import pytest

from declutter.perception.matching.crops import TopDownScene, _mean_pool, object_crop
from declutter.perception.matching.rotation import estimate_rotation


def _scene(objects, n=96):
    """objects: (id, centre (row, col), yaw, colour) of an L-shaped block each."""
    colour = np.zeros((n, n, 3), np.uint8)
    height = np.zeros((n, n), np.float32)
    labels = np.full((n, n), -1, np.int32)
    rr, cc = np.mgrid[0:n, 0:n].astype(float)
    for i, (r0, c0), yaw, rgb in objects:
        c, s = math.cos(yaw), math.sin(yaw)
        # Object frame: turn the grid back by the object's yaw.
        u = c * (rr - r0) + s * (cc - c0)
        v = -s * (rr - r0) + c * (cc - c0)
        body = ((np.abs(u) <= 12) & (np.abs(v) <= 3)) | ((u >= 6) & (u <= 12) & (np.abs(v - 6) <= 6))
        labels[body], colour[body], height[body] = i, rgb, 0.03
    return TopDownScene(colour, height, labels)


def test_instance_cells_are_row_major_as_argwhere_lists_them():
    rng = np.random.default_rng(0)
    labels = rng.integers(-1, 6, size=(40, 50)).astype(np.int32)
    labels[labels == 3] = -1  # an id that is absent
    scene = TopDownScene(np.zeros((40, 50, 3), np.uint8), np.zeros((40, 50), np.float32), labels)
    assert scene.ids == [0, 1, 2, 4, 5]
    for i in scene.ids:
        assert np.array_equal(scene.instance_cells(i), np.argwhere(labels == i))
        assert np.allclose(scene.centroid(i), np.argwhere(labels == i).mean(axis=0))
    assert scene.instance_cells(3).shape == (0, 2)


@pytest.mark.parametrize("stride", [2, 4])
def test_crop_pooling_is_the_block_mean(stride):
    x = np.random.default_rng(stride).random((5, 32, 32)).astype(np.float32)
    expected = x.reshape(5, 32 // stride, stride, 32 // stride, stride).mean(axis=(2, 4))
    assert np.allclose(_mean_pool(x, stride), expected, rtol=1e-6, atol=0)


def test_a_crop_holds_only_its_object_centred():
    scene = _scene([(0, (30, 30), 0.0, (200, 40, 40)), (1, (60, 62), 0.5, (40, 40, 200))])
    crop = object_crop(scene, 0, 64, 1)
    assert crop.shape == (5, 64, 64)
    mask = crop[4] > 0
    assert mask.sum() == len(scene.instance_cells(0))  # all of it, none of the neighbour
    assert np.abs(np.argwhere(mask).mean(axis=0) - 31.5).max() < 1.5
    assert crop[2][mask].max() < 0.2 and crop[0][mask].min() > 0.7  # red, not the blue neighbour


def test_rotation_estimate_recovers_the_turn_and_scores_the_right_object_higher():
    current = _scene([(0, (40, 40), 0.0, (200, 40, 40)), (1, (40, 75), 0.0, (40, 40, 200))])
    goal = _scene([(5, (50, 50), math.radians(40), (200, 40, 40))])
    yaw, score = estimate_rotation(current, 0, goal, 5)
    assert abs(math.degrees(yaw) - 40) <= 3 and score > 0.8
    _, other = estimate_rotation(current, 1, goal, 5)  # same shape, other colour
    assert other < 0.5 * score
    assert estimate_rotation(current, 9, goal, 5) == (0.0, 0.0)  # an id not in the scene


def _tool(i, yaw, shaft, n=128):
    """A handle (12 x 7 cells) with a thin shaft of ``shaft`` cells, one colour, centred at the
    middle of an n x n view: a screwdriver whose shaft one view's mask may hold less of."""
    colour = np.zeros((n, n, 3), np.uint8)
    height = np.zeros((n, n), np.float32)
    labels = np.full((n, n), -1, np.int32)
    rr, cc = np.mgrid[0:n, 0:n].astype(float) - n // 2
    u = math.cos(yaw) * rr + math.sin(yaw) * cc
    v = -math.sin(yaw) * rr + math.cos(yaw) * cc
    body = ((u >= -12) & (u <= 0) & (np.abs(v) <= 3)) | ((u > 0) & (u <= shaft) & (np.abs(v) <= 2))
    labels[body], colour[body], height[body] = i, (150, 150, 60), 0.02
    return TopDownScene(colour, height, labels)


def test_the_half_turn_check_mends_a_turn_flipped_by_a_shorter_goal_mask():
    # The whole tool now, a quarter of its shaft in the goal: the centroids lie apart along it,
    # and the overlay at the centroids prefers the half turn (session 29's screwdriver).
    current, goal = _tool(0, 0.0, 40), _tool(5, math.radians(30), 10)
    plain = math.degrees(estimate_rotation(current, 0, goal, 5)[0])
    checked = math.degrees(estimate_rotation(current, 0, goal, 5, shift_cells=15)[0])
    assert abs(abs(plain - 30) - 180) <= 5
    assert abs(checked - 30) <= 3


def test_the_half_turn_check_keeps_a_right_turn():
    current = _scene([(0, (40, 40), 0.0, (200, 40, 40))])
    goal = _scene([(5, (50, 50), math.radians(40), (200, 40, 40))])
    assert estimate_rotation(current, 0, goal, 5, shift_cells=15) == estimate_rotation(current, 0, goal, 5)
