import numpy as np
import torch

from declutter.perception.learned import LearnedSegmenter
from declutter.perception.matching import MatchNet, MatchNetConfig
from declutter.perception.matching.matcher import LearnedMatcher
from declutter.perception.segmentation import SegNet, SegNetConfig
from declutter.training.checkpoint import load_checkpoint
from declutter.training.matching import MatchTrainConfig, train_matcher
from declutter.training.segmentation import SegTrainConfig, make_targets, train_segmentation

TINY_SEG = SegNetConfig(widths=(4, 8, 8))
TINY_MATCH = MatchNetConfig(widths=(4, 8), embedding=8)


def _weights(folder):
    tensors, _ = load_checkpoint(folder)
    return {k: v for k, v in tensors.items() if k.startswith("model.")}


def test_segmentation_trains_and_resumes_exactly(scene_data, tmp_path):
    tc = SegTrainConfig(iterations=4, batch_size=2, crop=(64, 64), checkpoint_every=1, validate_every=2, val_images=2)
    train_segmentation(scene_data, tmp_path / "a", tc, TINY_SEG, progress=False)
    train_segmentation(scene_data, tmp_path / "b", tc, TINY_SEG, progress=False, stop_after=2)
    assert not (tmp_path / "b" / "model").exists()
    train_segmentation(scene_data, tmp_path / "b", tc, TINY_SEG, progress=False)
    a, b = _weights(tmp_path / "a" / "checkpoint"), _weights(tmp_path / "b" / "checkpoint")
    assert all(torch.equal(a[k], b[k]) for k in a)
    model = SegNet.from_pretrained(tmp_path / "a" / "model")
    assert (tmp_path / "a" / "log.csv").read_text().count("\n") >= 2
    seg = LearnedSegmenter(model)
    from declutter.perception.data import load_scene

    r = load_scene(scene_data / "scene_00000.npz")
    out = seg.segment(r.start_rgb, r.start_depth, r.intrinsics, r.extrinsics)
    assert out.shape == r.start_depth.shape


def test_segmentation_targets_point_at_centroids():
    seg = np.full((20, 30), -1, np.int16)
    seg[2:8, 3:9] = 0
    t = make_targets(seg, SegNetConfig(offset_scale=1.0)).astype(np.float32)
    assert t[0].sum() == 36
    r, c = np.unravel_index(np.argmax(t[1]), t[1].shape)
    assert (r, c) in {(4, 5), (5, 5), (4, 6), (5, 6)}  # centroid (4.5, 5.5)
    assert np.isclose(t[2, 2, 3], 2.5) and np.isclose(t[3, 2, 3], 2.5)


def test_matcher_trains_resumes_and_matches(scene_data, tmp_path):
    tc = MatchTrainConfig(iterations=4, scenes_per_batch=2, checkpoint_every=1, validate_every=2)
    train_matcher(scene_data, tmp_path / "a", tc, TINY_MATCH, progress=False)
    train_matcher(scene_data, tmp_path / "b", tc, TINY_MATCH, progress=False, stop_after=3)
    train_matcher(scene_data, tmp_path / "b", tc, TINY_MATCH, progress=False)
    a, b = _weights(tmp_path / "a" / "checkpoint"), _weights(tmp_path / "b" / "checkpoint")
    assert all(torch.equal(a[k], b[k]) for k in a)
    from declutter.agents.base import Observation
    from declutter.perception.data import load_scene

    r = load_scene(scene_data / "scene_00000.npz")
    matcher = LearnedMatcher(MatchNet.from_pretrained(tmp_path / "a" / "model"))
    obs = Observation(r.start_rgb, r.start_depth, r.goal_rgb, r.goal_depth, r.intrinsics, r.extrinsics, False)
    cur, goal = r.start_seg.astype(np.int32), r.goal_seg.astype(np.int32)
    match = matcher.match(obs, cur, goal)
    assert set(match) == set(np.unique(cur)) - {-1}
    matched = [g for g in match.values() if g is not None]
    assert len(matched) == len(set(matched)) <= len(set(np.unique(goal)) - {-1})
    assert set(matcher.rotations(match)) == {i for i, g in match.items() if g is not None}
