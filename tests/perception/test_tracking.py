import numpy as np

from declutter.perception.matching.crops import TopDownScene
from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig
from declutter.perception.matching.tracking import (
    SameVolume,
    TrackingConfig,
    inherited_pairings,
    overlaps,
    reidentified,
)

CFG = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=None)  # by footprint only


def grid(*boxes) -> np.ndarray:
    out = np.full((64, 64), -1, np.int32)
    for i, (r, c, h, w) in boxes:
        out[r : r + h, c : c + w] = i
    return out


BEFORE = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)))  # 0: the can, paired with goal 7; 1: a non-target
GOAL = grid((7, (5, 50, 8, 8)))  # the can's goal, far from both


def inherit(now, best, claims=None, before=BEFORE, paired=None):
    """``best``: goal 7's best similarity in this frame (an instance that is not the can's)."""
    claims = {0: 1.4} if claims is None else claims
    paired = {0: 7, 1: None} if paired is None else paired
    return inherited_pairings(now, before, paired, claims, {7: {99: best}}, GOAL, 0.5, CFG)


def test_overlaps_are_footprint_iou():
    now = grid((3, (5, 9, 8, 8)))  # half of object 0's footprint
    assert overlaps(now, BEFORE) == {(3, 0): 32 / 96}


def test_a_knocked_object_that_looks_otherwise_keeps_its_goal():
    # Knocked 10 cells and lying on its side: nothing looks like goal 7 as the can did.
    now = grid((5, (15, 5, 6, 10)), (6, (40, 40, 8, 8)))
    assert inherit(now, 0.7) == {(7, 5): 1.4}


def test_a_goal_that_still_sees_its_object_passes_nothing_on():
    now = grid((5, (15, 5, 6, 10)), (6, (40, 40, 8, 8)))
    assert inherit(now, 1.0) == {}  # within the 0.5 drop of 1.4
    assert inherit(now, 0.7, claims={}) == {}  # no claim: the goal had no object


def test_a_partner_on_a_merged_goal_does_not_hide_the_loss():
    # rot episode 46: the can and the foam brick shared a goal instance the segmenter merged;
    # the brick, unmoved, still looked like it when the can was knocked over.
    before = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)), (2, (25, 5, 8, 8)))
    paired, claims = {0: 7, 1: None, 2: 7}, {0: 1.4, 2: 1.6}
    now = grid((5, (15, 20, 6, 10)), (6, (40, 40, 8, 8)), (3, (25, 5, 8, 8)))
    looks = {7: {5: -0.2, 6: 0.1, 3: 1.6}}
    assert inherited_pairings(now, before, paired, claims, looks, GOAL, 0.5, CFG) == {(7, 5): 1.4}


def test_the_successor_is_the_same_footprint_then_the_goal_then_the_nearest():
    # Where it lay, looking otherwise (tipped in place): the unmoved instance.
    assert inherit(grid((5, (5, 5, 8, 8)), (6, (40, 40, 8, 8))), 0.0) == {(7, 5): 1.4}
    # Put on its goal by the robot, far away: the new instance there, not a nearer new one.
    now = grid((5, (5, 50, 8, 8)), (6, (16, 5, 8, 8)), (8, (40, 40, 8, 8)))
    assert inherit(now, 0.0) == {(7, 5): 1.4}
    # Of two new instances near it, the nearer.
    now = grid((5, (25, 5, 8, 8)), (6, (14, 5, 8, 8)), (8, (40, 40, 8, 8)))
    assert inherit(now, 0.0) == {(7, 6): 1.4}


def test_a_knocked_object_is_no_speck_nearer_its_old_place():
    # rot-swap episode 56: the knocked can (64 cells before, 60 lying) is farther than a 4-cell
    # sliver that appeared beside where it stood; the sliver is no successor.
    now = grid((5, (15, 5, 6, 10)), (9, (5, 14, 2, 2)), (6, (40, 40, 8, 8)))
    assert inherit(now, 0.7) == {(7, 5): 1.4}
    assert inherit(grid((9, (5, 14, 2, 2)), (6, (40, 40, 8, 8))), 0.7) == {}  # the sliver alone


def test_of_the_new_instances_near_a_knocked_object_the_one_of_its_volume_succeeds_it():
    # rot-clutter-sel episode 1: a push knocked a placed can onto its side, farther away than
    # a plum it uncovered beside the can's old place.
    now = grid((6, (14, 5, 5, 5)), (5, (25, 5, 6, 10)), (8, (40, 40, 8, 8)))
    # 8 x 8 cells of 2 mm and 3 cm tall: a can in this small world, and no long object.
    height = {"before": np.where(BEFORE == 0, 0.03, np.where(BEFORE == 1, 0.015, 0.0))}
    height["now"] = np.select([now == 6, now == 5, now == 8], [0.015, 0.02, 0.015], 0.0)
    heights = (height["now"], height["before"])
    args = ({0: 7, 1: None}, {0: 1.4}, {7: {99: 0.0}}, GOAL, 0.5)
    on = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=None, volume_ratio=2.5)
    assert inherited_pairings(now, BEFORE, *args, on) == {(7, 6): 1.4}  # no heights: the nearer
    assert inherited_pairings(now, BEFORE, *args, on, heights=heights) == {(7, 5): 1.4}  # the can
    assert TrackingConfig().volume_ratio is None  # off by default
    assert inherited_pairings(now, BEFORE, *args, CFG, heights=heights) == {(7, 6): 1.4}
    # Nothing near of its volume: the nearer, as before.
    alone = np.where(now == 5, 0.003, heights[0])
    assert inherited_pairings(now, BEFORE, *args, on, heights=(alone, heights[1])) == {(7, 6): 1.4}


def test_an_object_merged_where_it_lay_with_a_newcomer_passes_nothing_on():
    # rot episode 23: a plum placed beside the spoon merged with it into one larger instance.
    goal = grid((7, (5, 50, 8, 8)), (8, (3, 13, 12, 8)))  # goal 8: where the plum was put
    for box, iou in (((3, 3, 12, 16), 0.33), ((5, 5, 8, 13), 0.62)):  # all of 0's footprint, and more
        now = grid((5, box), (6, (40, 40, 8, 8)))
        assert round(overlaps(now, BEFORE)[(5, 0)], 2) == iou
        assert inherited_pairings(now, BEFORE, {0: 7, 1: None}, {0: 1.4}, {7: {99: 0.0}}, goal, 0.5, CFG) == {}
    # Grown where it stood, on no other goal: a can tipped over there keeps its goal.
    assert inherit(grid((5, (5, 5, 8, 13)), (6, (40, 40, 8, 8))), 0.0) == {(7, 5): 1.4}


def test_a_new_instance_on_another_goal_is_that_goals_object_not_a_knocked_one():
    # rot episode 72: the can set on its goal beside the screwdriver.
    goal = grid((7, (5, 50, 8, 8)), (8, (15, 5, 8, 10)))
    now = grid((5, (15, 5, 6, 10)), (6, (40, 40, 8, 8)))  # near the can's old place, on goal 8
    args = ({0: 7, 1: None}, {0: 1.4}, {7: {99: 0.0}}, goal, 0.5, CFG)
    assert inherited_pairings(now, BEFORE, *args) == {}
    assert inherit(now, 0.0) == {(7, 5): 1.4}  # on no goal: knocked


def test_a_far_new_instance_succeeds_only_if_it_was_the_only_one_to_come_and_go():
    far = grid((5, (40, 5, 8, 8)), (6, (40, 40, 8, 8)))  # 35 cells away: carried to a buffer
    assert inherit(far, 0.0) == {(7, 5): 1.4}
    two_new = grid((5, (40, 5, 8, 8)), (6, (40, 22, 4, 4)), (8, (40, 40, 8, 8)))
    assert inherit(two_new, 0.0) == {}
    both_gone = grid((5, (40, 5, 8, 8)))  # the non-target went to the bin as well
    assert inherit(both_gone, 0.0) == {}


def test_a_carried_object_passes_its_goal_to_what_lies_where_the_robot_set_it_down():
    # rot-clutter-sel episode 10: set down off most of its goal (upside down), while a neighbour
    # the grasp knocked lies nearer to where it was.
    now = grid((5, (5, 40, 6, 12)), (6, (15, 5, 8, 8)), (8, (40, 40, 8, 8)))
    assert inherit(now, 0.0) == {(7, 6): 1.4}  # by the rules for objects that moved by themselves
    carried = {0: (8, 45)}  # the place point, inside instance 5
    on = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=None, carried_radius_cells=20)
    args = ({0: 7, 1: None}, {0: 1.4}, {7: {99: 0.0}}, GOAL, 0.5, on)
    assert inherited_pairings(now, BEFORE, *args, carried=carried) == {(7, 5): 1.4}
    # Even while another instance looks like its goal as much as it did.
    looks = {7: {6: 1.3, 5: 0.2}}
    assert inherited_pairings(now, BEFORE, args[0], args[1], looks, GOAL, 0.5, on) == {}
    assert inherited_pairings(now, BEFORE, args[0], args[1], looks, GOAL, 0.5, on, carried=carried) == {(7, 5): 1.4}
    # Nothing new near the place point (it rolled away): the old rules again.
    assert inherited_pairings(now, BEFORE, *args, carried={0: (60, 5)}) == {(7, 6): 1.4}
    # Off (the default), the place point is not used.
    assert TrackingConfig().carried_radius_cells is None
    assert inherited_pairings(now, BEFORE, *args[:-1], CFG, carried=carried) == {(7, 6): 1.4}


def _matcher() -> LearnedMatcher:
    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.cfg = MatcherConfig(still_iou=0.5, still_bonus=0.5, tracking=CFG)
    matcher._goal, matcher.last, matcher._inherited, matcher._previous = ("goal", None, None), {}, {}, None
    matcher._previous_looks, matcher._looks_now, matcher._carried = {}, {}, {}
    return matcher


def test_the_matcher_uses_where_the_robot_set_an_object_down_for_the_next_frame_only():
    matcher = _matcher()
    matcher.cfg = MatcherConfig(
        still_iou=0.5,
        still_bonus=0.5,
        tracking=TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=None, carried_radius_cells=20),
    )
    z = np.zeros((64, 64))
    goal_scene = TopDownScene(z, z, GOAL)
    matcher.last = {"similarity": np.array([[1.4, 0.1]]), "goal_ids": [7], "ids": [0, 1]}
    matcher.observe_pairing(BEFORE, {0: 7, 1: None})
    matcher.observe_carried(0, (8, 45))
    now = grid((5, (5, 40, 6, 12)), (6, (15, 5, 8, 8)), (8, (40, 40, 8, 8)))
    similarity = np.array([[0.0, 0.0, 0.0]])
    scored = similarity.copy()
    matcher._inherit(scored, similarity, TopDownScene(z, z, now), goal_scene, [7], [5, 6, 8])
    assert matcher._inherited == {(7, 5): 1.4}
    matcher.observe_pairing(now, {5: 7, 6: None, 8: None})
    assert matcher._carried == {}


def test_the_matcher_keeps_a_knocked_objects_pairing_frame_after_frame():
    # rot-swap-sel episode 37: the can (1.43) knocked over looked like its goal at -0.26; the
    # screwdriver, a non-target (0.69), would have taken the goal.
    matcher = _matcher()
    z = np.zeros((64, 64))
    goal_scene = TopDownScene(z, z, GOAL)
    matcher.last = {"similarity": np.array([[1.43, 0.69]]), "goal_ids": [7], "ids": [0, 1]}
    matcher.observe_pairing(BEFORE, {0: 7, 1: None})
    for frame in range(2):  # knocked, then lying there still
        now = grid((5, (15, 5, 6, 10)), (6, (40, 40, 8, 8)))
        similarity = np.array([[-0.26, 0.69]])
        scored = similarity + matcher._still_prior(now, [7], [5, 6])
        matcher._inherit(scored, similarity, TopDownScene(z, z, now), goal_scene, [7], [5, 6])
        assert scored[0, 0] > scored[0, 1] and scored[0, 0] >= 1.43, frame
        matcher.last = {"similarity": similarity, "goal_ids": [7], "ids": [5, 6]}
        matcher.observe_pairing(now, {5: 7, 6: None})
        assert matcher._previous[3] == {5: 1.43}
    off = _matcher()
    off.cfg = MatcherConfig(tracking=None)
    off.last = {"similarity": np.array([[1.43, 0.69]]), "goal_ids": [7], "ids": [0, 1]}
    off.observe_pairing(BEFORE, {0: 7, 1: None})
    scored = np.array([[-0.26, 0.69]])
    off._inherit(scored, scored.copy(), TopDownScene(z, z, now), goal_scene, [7], [5, 6])
    assert scored.tolist() == [[-0.26, 0.69]]


def test_an_object_dropped_on_a_knocked_objects_goal_is_recognised_by_its_look():
    # rot-clutter-sel episode 26: the can (0) stood on its goal; the plum (1), carried to the
    # bin, fell on it. The plum lies half on the can's goal now (5), the can on its side beside it (6).
    goal = grid((7, (5, 5, 8, 8)))
    before = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)))
    now = grid((5, (5, 9, 8, 8)), (6, (20, 5, 6, 10)))
    paired, claims = {0: 7, 1: None}, {0: 1.6}
    appearance = {(5, 0): 0.82, (5, 1): 1.0, (6, 0): -0.3, (6, 1): -0.4}
    by_look = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8)
    assert reidentified([5, 6], [0, 1], appearance, 0.8) == {5: 1}
    assert reidentified([5, 6], [0, 1], appearance, None) == {}
    for plum_look, without in ((0.9, {(7, 5): 1.6}), (1.2, {})):
        looks = {7: {5: plum_look, 6: -0.2}}
        # Without looks: the new instance on the goal is the can's successor, or the goal
        # still sees its object in the plum; with them, the plum is the plum and the can is left.
        assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, CFG, appearance) == without
        assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, by_look) == without
        assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, by_look, appearance) == {(7, 6): 1.6}


def test_a_new_instance_of_another_volume_is_not_re_identified_as_a_lost_object():
    # rot-clutter-sel episode 1: a push knocked the can (0) away and uncovered the plum, which
    # scored 0.85 against the can's last descriptor; the can lies on its side farther off (6).
    before = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)))
    now = grid((5, (14, 5, 5, 5)), (6, (25, 5, 6, 10)), (8, (40, 40, 8, 8)))
    height_before = np.where(before == 0, 0.03, np.where(before == 1, 0.015, 0.0))
    height_now = np.select([now == 5, now == 6, now == 8], [0.015, 0.02, 0.015], 0.0)
    appearance = {(5, 0): 0.85, (6, 0): -0.3}
    by_look = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8, volume_ratio=2.5)
    args = (now, before, {0: 7, 1: None}, {0: 1.4}, {7: {5: 0.2, 6: -0.2}}, GOAL, 0.5)
    assert inherited_pairings(*args, by_look, appearance) == {(7, 5): 1.4}  # the plum, by look
    assert inherited_pairings(*args, by_look, appearance, heights=(height_now, height_before)) == {(7, 6): 1.4}
    assert reidentified([5, 6], [0], appearance, 0.8, alike=lambda i, j: i != 5) == {}


def test_a_piece_of_a_long_object_has_the_objects_volume_enough():
    # A screwdriver (40 x 6 cells, 2 cm tall) cut in two: its shaft piece holds a fifth of it.
    before = grid((0, (5, 5, 6, 40)))
    now = grid((5, (5, 5, 6, 8)), (6, (30, 30, 8, 8)))
    height_before = np.where(before == 0, 0.02, 0.0)
    height_now = np.select([now == 5, now == 6], [0.02, 0.2], 0.0)
    cfg = TrackingConfig(volume_ratio=2.5)
    alike = SameVolume((height_now, height_before), now, before, cfg)
    assert alike(5, 0)  # the piece: less of a long object
    assert not alike(6, 0)  # more, 2.7 times its volume, is no piece
    assert not SameVolume(
        (height_now, height_before), now, before, TrackingConfig(volume_ratio=2.5, volume_max_elongation=np.inf)
    )(5, 0)


def test_the_matcher_keeps_descriptors_for_tracking_by_look_only_when_asked():
    rng = np.random.default_rng(0)
    labels = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)))
    scene = TopDownScene(rng.integers(0, 255, (64, 64, 3)).astype(np.uint8), (labels >= 0) * 0.05, labels)
    on = LearnedMatcher(config=MatcherConfig(tracking=TrackingConfig(same_look=0.8)))
    on.last = {"current": scene}
    on.observe_pairing(labels, {0: None, 1: None})
    assert sorted(on._previous_looks) == [0, 1]
    on._looks_now = dict(zip(*on.describe(scene)))
    described = dict(on._previous_looks)
    on.observe_pairing(labels, {0: None, 1: None})  # this time from what match described
    assert all(np.array_equal(on._previous_looks[i], described[i]) for i in (0, 1))
    look = on._appearance()
    assert set(look) == {(i, j) for i in (0, 1) for j in (0, 1)}
    assert look[(0, 0)] > 0.99  # unit descriptors: the same crop scores 1
    off = LearnedMatcher(config=MatcherConfig(tracking=TrackingConfig(same_look=None)))
    off.last = {"current": scene}
    off.observe_pairing(labels, {0: None, 1: None})
    assert off._previous_looks == {} and off._appearance() is None


def test_a_copy_placed_on_its_own_goal_does_not_hide_the_loss_when_tracking_by_look():
    # Episode 26 again: the second soup can (2), unmoved on its own goal (8), looks like the
    # lost can's goal (7) as well as the can did.
    goal = grid((7, (5, 5, 8, 8)), (8, (40, 5, 8, 8)))
    before = grid((0, (5, 5, 8, 8)), (2, (40, 5, 8, 8)))
    now = grid((6, (20, 5, 6, 10)), (3, (40, 5, 8, 8)))
    paired, claims, looks = {0: 7, 2: 8}, {0: 1.6, 2: 1.6}, {7: {3: 1.46, 6: -0.2}, 8: {3: 1.6, 6: -0.2}}
    by_look = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8)
    assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, CFG) == {}
    assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, by_look) == {(7, 6): 1.6}


def test_pieces_of_one_object_carried_together_are_no_other_object_when_tracking_by_look():
    # rot-sel episode 23: the segmenter cut the screwdriver into a handle (4) and a shaft (3),
    # both paired with its goal (3). Carried to the goal together, the handle lands on it and
    # the goal sees it; the shaft, re-identified as the shaft, must not inherit the goal.
    goal = grid((3, (40, 40, 8, 8)))
    before = grid((3, (5, 5, 6, 10)), (4, (5, 15, 8, 8)))
    now = grid((5, (30, 40, 6, 10)), (6, (40, 40, 8, 8)))
    paired, claims = {3: 3, 4: 3}, {3: 1.15, 4: 1.5}
    looks = {3: {5: 0.3, 6: 1.5}}
    appearance = {(5, 3): 1.0, (5, 4): 0.1, (6, 3): 0.1, (6, 4): 1.0}
    by_look = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8)
    assert reidentified([5, 6], [3, 4], appearance, 0.8) == {5: 3, 6: 4}
    assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, CFG, appearance) == {}
    assert inherited_pairings(now, before, paired, claims, looks, goal, 0.5, by_look, appearance) == {}


def test_a_non_target_lying_still_does_not_hide_the_loss_when_tracking_by_look():
    # rot-swap-sel episode 39: the can (0, goal 7) was knocked onto its side; the foam brick (1),
    # a non-target that has not moved, looks like goal 7 within the drop of the can's claim.
    before = grid((0, (5, 5, 8, 8)), (1, (40, 40, 8, 8)))
    now = grid((6, (15, 5, 6, 10)), (3, (40, 40, 8, 8)))
    paired, claims, looks = {0: 7, 1: None}, {0: 1.4}, {7: {3: 1.1, 6: -0.3}}
    by_look = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8)
    assert inherited_pairings(now, before, paired, claims, looks, GOAL, 0.5, by_look) == {(7, 6): 1.4}
    old = TrackingConfig(drop=0.5, radius_cells=20, on_goal_share=0.5, same_look=0.8, still_unpaired_are_others=False)
    assert inherited_pairings(now, before, paired, claims, looks, GOAL, 0.5, old) == {}
