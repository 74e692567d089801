"""Sorted 3D extents: the same for an object standing or lying, different for another object."""

import numpy as np

from declutter.perception.matching.crops import TopDownScene
from declutter.perception.matching.extents import (
    extent_mismatch,
    extent_penalties,
    heightmap_volume,
    sorted_extents,
    volume_penalties,
)
from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig

N = 160  # 2 mm cells: 32 cm


def _scene(shapes) -> TopDownScene:
    """shapes: (id, mask, height in metres) each."""
    colour = np.zeros((N, N, 3), np.uint8)
    height = np.zeros((N, N), np.float32)
    labels = np.full((N, N), -1, np.int32)
    for i, mask, h in shapes:
        labels[mask], height[mask] = i, h
    return TopDownScene(colour, height, labels)


def _disc(centre, radius_m):
    rr, cc = np.mgrid[0:N, 0:N]
    return np.hypot(rr - centre[0], cc - centre[1]) * 0.002 <= radius_m


def _rect(centre, length_m, width_m, yaw):
    rr, cc = np.mgrid[0:N, 0:N].astype(float)
    c, s = np.cos(yaw), np.sin(yaw)
    u = (c * (rr - centre[0]) + s * (cc - centre[1])) * 0.002
    v = (-s * (rr - centre[0]) + c * (cc - centre[1])) * 0.002
    return (np.abs(u) <= length_m / 2) & (np.abs(v) <= width_m / 2)


def test_a_can_standing_and_lying_has_the_same_sorted_extents_and_a_plum_does_not():
    standing = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    lying = _scene([(1, _rect((100, 100), 0.10, 0.066, 0.7), 0.066), (2, _disc((40, 120), 0.025), 0.05)])
    can_up, can_down, plum = sorted_extents(standing, 0), sorted_extents(lying, 1), sorted_extents(lying, 2)
    assert np.allclose(can_up, [0.066, 0.066, 0.10], atol=0.006)
    assert extent_mismatch(can_up, can_down) < 0.1
    assert extent_mismatch(can_up, plum) > 0.5  # log(10 / 5)
    assert extent_mismatch(None, plum) == 0.0  # unknown: no evidence either way


def test_low_cells_past_a_tall_objects_silhouette_do_not_stretch_its_footprint():
    # The learned mask reaching onto the table behind a standing can, down the camera ray.
    smear = _rect((40, 70), 0.03, 0.06, 0.0) & ~_disc((40, 40), 0.033)
    scene = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    scene.labels[smear], scene.height[smear] = 0, 0.002
    assert sorted_extents(scene, 0)[1] < 0.075
    assert sorted_extents(scene, 0, top_share=0.0)[2] > 0.10


def test_a_tiny_instance_has_no_extents():
    scene = _scene([(0, _disc((40, 40), 0.0019), 0.02)])
    assert len(scene.instance_cells(0)) < 5 and sorted_extents(scene, 0) is None


def test_penalties_grow_past_the_tolerance_and_stop_at_the_cap():
    goal = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    current = _scene(
        [
            (3, _rect((100, 100), 0.10, 0.066, 0.2), 0.066),
            (4, _disc((40, 120), 0.025), 0.05),
            (5, _disc((120, 30), 0.01), 0.01),
        ]
    )
    pen = extent_penalties(goal, [0], current, [3, 4, 5], weight=2.0, tolerance=0.2, top_share=0.5, cap=0.6)
    assert pen.shape == (1, 3)
    assert pen[0, 0] == 0.0  # the lying can
    assert 0.0 < pen[0, 1] <= 0.6  # the plum
    assert pen[0, 2] == np.float32(0.6)  # a button: capped
    assert not extent_penalties(goal, [0], current, [3, 4], 0.0, 0.2, 0.5).any()  # weight 0: off
    assert extent_penalties(goal, [], current, [3], 2.0, 0.2, 0.5).shape == (0, 1)


def test_the_matcher_takes_its_penalty_settings_from_its_config():
    goal = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    current = _scene([(4, _disc((40, 120), 0.025), 0.05)])
    matcher = LearnedMatcher.__new__(LearnedMatcher)
    for cfg, expect in (
        (MatcherConfig(extent_weight=2.0), 0.6),
        (MatcherConfig(extent_weight=2.0, extent_cap=0.3), 0.3),
        (MatcherConfig(), 0.0),  # off by default
    ):
        matcher.cfg = cfg
        assert matcher._extent_penalties(goal, [0], current, [4])[0, 0] == np.float32(expect)


def test_a_piece_of_a_long_object_is_judged_by_its_width_and_height_only():
    # A spoon's goal, 16 x 4 cm; the segmenter cut the spoon now, and one piece is 7 cm long.
    goal = _scene([(0, _rect((80, 80), 0.16, 0.04, 0.0), 0.02)])
    current = _scene([(1, _rect((40, 40), 0.07, 0.04, 0.3), 0.02), (2, _disc((110, 110), 0.025), 0.05)])
    args = dict(weight=2.0, tolerance=0.2, top_share=0.5, cap=0.6)
    whole = extent_penalties(goal, [0], current, [1, 2], **args)
    piece = extent_penalties(goal, [0], current, [1, 2], **args, max_elongation=2.2)
    assert whole[0, 0] > 0.5  # log(16 / 7): the piece lost its own goal
    assert piece[0, 0] == 0.0
    assert piece[0, 1] > 0.5  # a plum is 5 cm wide and tall against the spoon's 4 and 2
    # Two compact objects are compared on all three extents, as before.
    can = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    plum = _scene([(2, _disc((110, 110), 0.025), 0.05)])
    assert extent_penalties(can, [0], plum, [2], **args, max_elongation=2.2)[0, 0] == np.float32(0.6)


def test_a_tiny_instance_beside_a_long_one_costs_nothing():
    goal = _scene([(0, _rect((80, 80), 0.16, 0.04, 0.0), 0.02)])
    current = _scene([(1, _disc((40, 40), 0.0019), 0.02)])  # no extents (under MIN_CELLS)
    pen = extent_penalties(goal, [0], current, [1], 2.0, 0.2, 0.5, 0.6, max_elongation=2.2)
    assert pen[0, 0] == 0.0


VOLUME = dict(weight=2.0, tolerance=2.5, cap=1.5, max_elongation=2.5)


def test_a_plum_loses_a_soup_cans_goal_by_volume_and_the_can_lying_does_not():
    goal = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    current = _scene([(3, _rect((100, 100), 0.10, 0.066, 0.2), 0.066), (4, _disc((40, 120), 0.025), 0.05)])
    ratio = heightmap_volume(current, 4) / heightmap_volume(goal, 0)
    assert 0.25 < ratio < 0.32  # (2.5 / 3.3)^2 / 2
    pen = volume_penalties(goal, [0], current, [3, 4], **VOLUME)
    assert pen[0, 0] == 0.0  # the lying can: 1.3 times (a flat top over its curve)
    assert np.isclose(pen[0, 1], 2.0 * (np.log(1 / ratio) - np.log(2.5)), atol=1e-4)
    assert volume_penalties(current, [4], goal, [0], **VOLUME)[0, 0] == pen[0, 1]  # larger: the same
    assert not volume_penalties(goal, [0], current, [3, 4], 0.0, 2.5, 1.5, 2.5).any()  # weight 0: off
    assert volume_penalties(goal, [0], _scene([(5, _disc((40, 40), 0.005), 0.01)]), [5], **VOLUME)[0, 0] == 1.5


def test_a_piece_of_a_long_object_may_hold_less_volume_but_not_more():
    spoon = _scene([(0, _rect((80, 80), 0.16, 0.04, 0.0), 0.02)])
    piece = _scene([(1, _disc((40, 40), 0.012), 0.02)])  # the bowl, cut off: a sixth of it
    assert volume_penalties(spoon, [0], piece, [1], **VOLUME)[0, 0] == 0.0
    box = _scene([(2, _rect((40, 40), 0.075, 0.05, 0.0), 0.10)])  # 3 times the spoon
    assert volume_penalties(spoon, [0], box, [2], **VOLUME)[0, 0] > 0.0


def test_the_matcher_adds_the_volume_penalty_when_its_config_asks():
    goal = _scene([(0, _disc((40, 40), 0.033), 0.10)])
    current = _scene([(4, _disc((40, 120), 0.025), 0.05)])
    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.cfg = MatcherConfig(volume_weight=2.0)
    with_volume = matcher._extent_penalties(goal, [0], current, [4])[0, 0]
    matcher.cfg = MatcherConfig(volume_weight=2.0, extent_weight=2.0)
    assert with_volume > 0.0 and np.isclose(matcher._extent_penalties(goal, [0], current, [4])[0, 0], with_volume + 0.6)
