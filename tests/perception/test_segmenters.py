import numpy as np
import pytest
import torch

from declutter.perception.data import load_scene
from declutter.perception.geometric import GeometricSegmenter
from declutter.perception.learned import LearnedSegmenter
from declutter.perception.metrics import pool_scores, segmentation_scores
from declutter.perception.segmentation import SegNet, SegNetConfig
from declutter.perception.segmentation.cluster import cluster_instances

TINY = SegNetConfig(widths=(4, 8, 8))


def test_geometric_segmenter_finds_separate_objects(scene_data):
    r = load_scene(scene_data / "scene_00000.npz")  # sparse: 3-7 objects apart
    pred = GeometricSegmenter().segment(r.start_rgb, r.start_depth, r.intrinsics, r.extrinsics)
    pooled = pool_scores([segmentation_scores(pred, r.start_seg.astype(np.int32))])
    assert pooled["object_f"] >= 0.8


def test_segmenters_return_nothing_for_an_empty_table(scene_data):
    r = load_scene(scene_data / "scene_00000.npz")
    # A depth image of the bare table plane, from the same camera.
    from declutter.simulation.camera import depth_to_points

    pts = depth_to_points(np.ones_like(r.start_depth), r.intrinsics, r.extrinsics)
    origin = r.extrinsics[:3, 3]
    t = origin[2] / (origin[2] - pts[..., 2])
    table = t.astype(np.float32)  # depth along the ray to z = 0 (depth_to_points scales linearly)
    rgb = np.full(r.start_rgb.shape, 128, np.uint8)
    for seg in (GeometricSegmenter(), LearnedSegmenter(SegNet(TINY))):
        out = seg.segment(rgb, table, r.intrinsics, r.extrinsics)
        assert out.shape == table.shape and out.dtype == np.int32
        if isinstance(seg, GeometricSegmenter):
            assert out.max() == -1


def test_clustering_reads_instances_off_the_heads():
    cfg = SegNetConfig(min_pixels=4)
    h, w = 40, 60
    fg = np.full((h, w), -10.0, np.float32)
    centre = np.full((h, w), -10.0, np.float32)
    offset = np.zeros((2, h, w), np.float32)
    rr, cc = np.mgrid[0:h, 0:w]
    for r0, c0 in ((10, 10), (25, 40)):
        m = (abs(rr - r0) <= 4) & (abs(cc - c0) <= 4)
        fg[m] = 10.0
        centre[r0, c0] = 10.0
        offset[0][m] = (r0 - rr[m]) / cfg.offset_scale
        offset[1][m] = (c0 - cc[m]) / cfg.offset_scale
    import torch

    out = {
        "foreground": torch.tensor(fg)[None],
        "centre": torch.tensor(centre)[None],
        "offset": torch.tensor(offset)[None],
    }
    labels = cluster_instances(out, cfg)
    assert len(set(np.unique(labels)) - {-1}) == 2
    assert labels[10, 10] != labels[25, 40] and labels[0, 0] == -1


def test_missing_or_corrupted_weights_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        LearnedSegmenter(tmp_path)
    SegNet(TINY).save_pretrained(tmp_path / "w")
    LearnedSegmenter(tmp_path / "w")
    (tmp_path / "w" / "model.safetensors").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="corrupted"):
        LearnedSegmenter(tmp_path / "w")


def test_shipped_weights_load():
    seg = LearnedSegmenter()
    assert isinstance(seg.model, SegNet)


def test_learned_v2_loads_its_own_weights():
    from declutter.perception.registry import make_segmenter

    v1, v2 = make_segmenter("learned"), make_segmenter("learned-v2")
    w1, w2 = v1.model.state_dict(), v2.model.state_dict()
    assert w1.keys() == w2.keys()
    assert any(not torch.equal(w1[k], w2[k]) for k in w1 if w1[k].is_floating_point())


def test_learned_edge_is_the_learned_segmenter_with_the_top_split_and_grids_follow_it():
    from declutter.agents.graspers.masks import EDGE_BAND_M, SequencerInstanceMasks
    from declutter.perception.registry import make_segmenter

    plain, edge = make_segmenter("learned"), make_segmenter("learned-edge")
    assert not plain.top_split and edge.top_split and plain.cfg == edge.cfg
    w1, w2 = plain.model.state_dict(), edge.model.state_dict()
    assert all(torch.equal(w1[k], w2[k]) for k in w1)

    class _Sequencer:
        uses_ground_truth = False

        def __init__(self, segmenter):
            self.segmenter = segmenter

    assert SequencerInstanceMasks(_Sequencer(plain)).edge_band() == 0.0
    assert SequencerInstanceMasks(_Sequencer(edge)).edge_band() == EDGE_BAND_M


def test_the_top_split_judges_the_current_image_only(monkeypatch):
    """Goal objects stand on the workspace: the goal image keeps the 2 cm rule (a spoon near the
    edge was cut from the goal by its top surface, rot episode 49)."""
    from declutter.agents.base import Observation
    from declutter.perception import inputs
    from declutter.perception.registry import make_segmenter

    seen = []

    def split(labels, *args, top_split=False, **kwargs):
        seen.append(top_split)
        return labels, np.full_like(labels, -1)

    monkeypatch.setattr(inputs, "split_by_workspace", split)
    edge = make_segmenter("learned-edge")
    monkeypatch.setattr(edge, "segment_image", lambda *a: np.zeros((8, 8), np.int32))
    img, depth = np.zeros((8, 8, 3), np.uint8), np.ones((8, 8), np.float32)
    obs = Observation(img, depth, img, depth, np.eye(3), np.eye(4), holding=False)
    edge.reset()
    edge.segment_goal(obs)
    edge.segment_current(obs)
    assert seen == [False, True]


def test_the_flip_and_volume_matchers_differ_only_in_their_own_setting():
    from dataclasses import replace

    from declutter.perception.registry import make_matcher

    plain, flip = make_matcher("learned"), make_matcher("learned-flip")
    assert plain.cfg.half_turn_shift_cells == 0 and flip.cfg.half_turn_shift_cells > 0
    assert replace(flip.cfg, half_turn_shift_cells=0) == plain.cfg
    volume = make_matcher("learned-volume")
    assert volume.cfg.volume_weight > 0 and volume.cfg.tracking.volume_ratio is not None
    assert replace(volume.cfg, volume_weight=0.0, tracking=plain.cfg.tracking) == plain.cfg
    claim, both = make_matcher("learned-claim"), make_matcher("learned-claim-volume")
    assert replace(both.cfg, claim_margin=plain.cfg.claim_margin) == volume.cfg  # volume's cues,
    assert replace(both.cfg, volume_weight=0.0, tracking=plain.cfg.tracking) == claim.cfg  # claim's rule
    claim_flip = make_matcher("learned-claim-flip")
    assert replace(claim_flip.cfg, half_turn_shift_cells=0) == claim.cfg
    assert replace(claim_flip.cfg, claim_margin=plain.cfg.claim_margin) == flip.cfg
    with pytest.raises(ValueError, match="unknown matcher"):
        make_matcher("learned-flop")


def test_zero_depth_gives_an_empty_segmentation(scene_data):
    r = load_scene(scene_data / "scene_00000.npz")
    zero = np.zeros_like(r.start_depth)
    for seg in (GeometricSegmenter(), LearnedSegmenter(SegNet(TINY))):
        assert seg.segment(r.start_rgb, zero, r.intrinsics, r.extrinsics).max() == -1


def test_matcher_handles_empty_scenes_and_bad_weights(scene_data, tmp_path):
    from declutter.agents.base import Observation
    from declutter.perception.matching import MatchNet, MatchNetConfig
    from declutter.perception.matching.matcher import LearnedMatcher

    r = load_scene(scene_data / "scene_00000.npz")
    matcher = LearnedMatcher(MatchNet(MatchNetConfig(widths=(4,), embedding=4)))
    obs = Observation(r.start_rgb, r.start_depth, r.goal_rgb, r.goal_depth, r.intrinsics, r.extrinsics, False)
    empty = np.full(r.start_depth.shape, -1, np.int32)
    assert matcher.match(obs, empty, r.goal_seg.astype(np.int32)) == {}
    cur = r.start_seg.astype(np.int32)
    assert set(matcher.match(obs, cur, empty).values()) == {None}
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        LearnedMatcher(tmp_path)
    SegNet(TINY).save_pretrained(tmp_path / "seg")
    with pytest.raises(ValueError, match="not a MatchNet"):
        LearnedMatcher(tmp_path / "seg")


def test_boundary_clustering_keeps_long_objects_whole_and_cuts_at_boundaries():
    import torch

    cfg = SegNetConfig(boundary_head=True, instances="boundaries", min_pixels=4)
    h, w = 30, 60
    fg = np.full((h, w), -10.0, np.float32)
    fg[5:10, 2:58] = 10.0  # one long thin object
    fg[15:25, 10:40] = 10.0  # two objects touching at column 25
    boundary = np.full((h, w), -10.0, np.float32)
    boundary[15:25, 24:26] = 10.0
    zeros = torch.zeros((1, h, w))
    out = {
        "foreground": torch.tensor(fg)[None],
        "centre": zeros,
        "offset": torch.zeros((1, 2, h, w)),
        "boundary": torch.tensor(boundary)[None],
    }
    labels = cluster_instances(out, cfg)
    assert len(set(np.unique(labels)) - {-1}) == 3
    assert len(np.unique(labels[5:10, 2:58])) == 1
    assert labels[20, 15] != labels[20, 35] and (labels[15:25, 24:26] >= 0).all()


def test_a_grown_head_starts_from_the_trained_rows(tmp_path):
    from declutter.training.segmentation import _init_from

    old = SegNet(TINY)
    old.save_pretrained(tmp_path / "old")
    new = SegNet(SegNetConfig(widths=(4, 8, 8), boundary_head=True))
    _init_from(new, tmp_path / "old")
    assert torch_equal(new.head.weight[:4], old.head.weight) and torch_equal(new.enc[0][0].weight, old.enc[0][0].weight)


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a.detach(), b.detach()))


def test_a_left_over_object_pairs_with_a_merged_goal_that_has_room_for_it():
    # Two touching goal objects segmented as one instance: the object the Hungarian pairing
    # leaves over still gets that goal if it fits in the rest and looks like it; a dissimilar
    # one, or one with no room left, stays a non-target.
    from declutter.perception.matching.crops import TopDownScene
    from declutter.perception.matching.matcher import LearnedMatcher

    z = np.zeros((64, 64))
    cur = np.full((64, 64), -1, np.int32)
    cur[5:15, 5:15], cur[30:40, 30:40], cur[50:60, 5:10] = 0, 1, 2  # areas 100, 100, 50
    goal = np.full((64, 64), -1, np.int32)
    goal[5:15, 40:60] = 0  # area 200: room for two
    current, goal_scene = TopDownScene(z, z, cur), TopDownScene(z, z, goal)
    matcher = LearnedMatcher.__new__(LearnedMatcher)
    from declutter.perception.matching.matcher import MatcherConfig

    matcher.cfg = MatcherConfig()
    for sim, expect in (([[1.5, 0.9, 0.9]], {0: 0, 1: 0, 2: None}), ([[1.5, 0.3, 0.1]], {0: 0, 1: None, 2: None})):
        out = {0: 0, 1: None, 2: None}
        matcher._pair_into_merged_goals(out, np.array(sim), current, goal_scene, [0], [0, 1, 2])
        assert out == expect


def test_left_overs_pair_only_with_unfilled_goals_and_above_the_loose_threshold():
    # The end-of-episode pairing: Hungarian over the left-over objects and the given goals only,
    # at the looser ``leftover_similarity``; far below it an object stays a non-target.
    from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig

    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.cfg = MatcherConfig(leftover_similarity=-0.5)
    sim = np.array([[1.2, 0.1, -0.2, 0.0], [0.0, -0.3, -0.9, 0.4], [0.0, 0.0, 0.0, 0.9]])
    matcher.last = {"similarity": sim, "goal_ids": [7, 8, 9], "ids": [0, 1, 2, 3]}
    assert matcher.pair_leftovers([1, 2], [8]) == {1: 8}  # 1 fits 8 better than 2 does
    assert matcher.pair_leftovers([2], [8]) == {}  # -0.9: too unlike
    assert matcher.pair_leftovers([1, 2], []) == {}
    assert matcher.pair_leftovers([1, 2], [7, 8]) == {2: 7, 1: 8}  # the best total, not greedy


def test_an_object_split_off_a_merged_instance_is_scored_and_can_pair_with_its_goal(scene_data):
    # A neighbour the segmenter merged with a placed object is cut out afterwards (the spill
    # split): unscored, it could never pair with its own goal and went to the bin.
    from declutter.agents.base import Observation
    from declutter.perception.matching.crops import top_down
    from declutter.perception.matching.matcher import LearnedMatcher

    r = load_scene(scene_data / "scene_00000.npz")
    goal = r.start_seg.astype(np.int32)  # the same view as current and goal
    a, b = [int(i) for i in np.unique(goal) if i >= 0][:2]
    merged = np.where(goal == b, a, goal)
    obs = Observation(r.start_rgb, r.start_depth, r.start_rgb, r.start_depth, r.intrinsics, r.extrinsics, False)
    matcher = LearnedMatcher()
    matcher.match(obs, merged, goal)
    new = int(goal.max()) + 1
    cells = top_down(r.start_rgb, r.start_depth, goal, r.intrinsics, r.extrinsics).labels == b
    labels = np.where(cells, new, matcher.last["current"].labels)
    assert matcher.pair_leftovers([new], [b]) == {}
    matcher.score_new_instances(labels, [new])
    assert matcher.pair_leftovers([new], [b]) == {new: b}


def test_a_piece_split_off_a_placed_instance_takes_its_goal_from_a_less_similar_object():
    # rot-swap-sel episode 29: the plum, merged with the placed can, is cut out as instance 5; the
    # brick (4), a non-target, had been paired with the plum's goal 8 meanwhile.
    from types import SimpleNamespace

    from declutter.perception.matching.matcher import LearnedMatcher

    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.model = SimpleNamespace(config=SimpleNamespace(min_similarity=0.3))
    sim = np.array([[0.92, 0.2, 0.7], [0.97, 1.36, 1.8]])  # goals 7 (the can's), 8; instances 1 (can), 4, 5
    matcher.last = {"similarity": sim, "goal_ids": [7, 8], "ids": [1, 4, 5]}
    match = {1: 7, 4: 8, 5: None}
    assert matcher.pair_new_instances(match, [5], keep={1}) == {1: 7, 4: None, 5: 8}
    # Less like the goal than its partner, or below the threshold: nothing changes.
    matcher.last["similarity"] = np.array([[0.92, 0.2, 0.7], [0.97, 1.36, 1.2]])
    assert matcher.pair_new_instances(match, [5], keep={1}) == match
    matcher.last["similarity"] = np.array([[0.92, 0.2, 0.7], [0.97, -1.0, 0.2]])
    assert matcher.pair_new_instances({1: 7, 4: None, 5: None}, [5], keep={1}) == {1: 7, 4: None, 5: None}
    # The placed object's goal is never taken from it.
    matcher.last["similarity"] = np.array([[0.92, 0.2, 2.0], [0.97, 1.36, 0.1]])
    assert matcher.pair_new_instances(match, [5], keep={1}) == match


def test_an_object_on_its_way_to_the_bin_takes_a_goal_it_looks_more_like_than_its_holder():
    # rot-clutter-sel episode 37: the plum (4) held the screwdriver's goal 8 at 1.11, the
    # screwdriver (5), uncovered since the first pairing, scored 1.57 against it.
    from types import SimpleNamespace

    from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig

    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.model = SimpleNamespace(config=SimpleNamespace(min_similarity=0.3))
    matcher.cfg = MatcherConfig(claim_margin=0.0)
    matcher._inherited = {}
    sim = np.array([[1.6, 0.2, 1.9], [0.9, 1.11, 1.57]])  # goals 7, 8; instances 1 (placed), 4, 5
    matcher.last = {"similarity": sim, "goal_ids": [7, 8], "ids": [1, 4, 5]}
    match = {1: 7, 4: 8, 5: None}
    assert matcher.outclaimed_goal(5, match, keep={1}) == 8  # goal 7 stays the placed object's
    assert matcher.outclaimed_goal(4, match, keep={1}) is None  # paired already
    matcher._inherited = {(8, 4): 1.7}  # the plum's pairing was passed on with a better look
    assert matcher.outclaimed_goal(5, match, keep={1}) is None
    matcher._inherited = {}
    assert matcher.outclaimed_goal(5, match, keep={1, 4}) is None  # a placed holder keeps its goal
    matcher.cfg = MatcherConfig(claim_margin=0.5)
    assert matcher.outclaimed_goal(5, match, keep={1}) is None  # within the margin
    matcher.cfg = MatcherConfig()
    assert matcher.outclaimed_goal(5, match, keep={1}) is None  # off by default
    # The claim rewrites the remembered pairing: the holder is unpaired, the claimant holds it.
    labels = np.zeros((4, 4), np.int32)
    matcher._previous = (0, labels, dict(match), {1: 1.6, 4: 1.11})
    matcher.observe_claim(5, 8)
    _, _, paired, claims = matcher._previous
    assert paired == {1: 7, 4: None, 5: 8} and claims == {1: 1.6, 5: 1.57}


def test_an_unmoved_object_keeps_its_last_pairing_to_a_goal_or_to_none():
    # rot-sel episode 9: the screwdriver (a non-target, left unpaired) lay still while a missed
    # grasp knocked the Rubik's cube away; re-paired from scratch it took the cube's goal.
    from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig

    matcher = LearnedMatcher.__new__(LearnedMatcher)
    matcher.cfg = MatcherConfig(still_iou=0.5, still_bonus=0.5)
    matcher._goal, matcher.last, matcher._inherited = ("goal", None, None), {}, {}
    before = np.full((32, 32), -1, np.int32)
    before[2:10, 2:10], before[20:28, 20:28], before[2:6, 20:30] = 0, 1, 2
    matcher.observe_pairing(before, {0: 7, 1: None, 2: 8})
    now = np.full((32, 32), -1, np.int32)
    now[3:11, 2:10] = 5  # object 0 nudged by a cell: IoU 0.78, still the same object
    now[20:28, 20:28] = 6  # object 1, where it was
    now[12:16, 2:12] = 4  # object 2 moved away: no prior for it
    prior = matcher._still_prior(now, [7, 8], [4, 5, 6])
    assert prior.tolist() == [[0.0, 0.5, -0.5], [0.0, 0.0, -0.5]]
    matcher._goal = ("another goal image", None, None)  # a new episode's goal: nothing carries over
    assert not matcher._still_prior(now, [7, 8], [4, 5, 6]).any()
