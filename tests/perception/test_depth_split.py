import numpy as np

from declutter.perception.segmentation.depth_split import split_at_depth_jumps
from declutter.simulation.camera import look_at

# A camera 1 m straight above the table: depth along the optical axis is 1 - height.
K = np.array([[150.0, 0.0, 80.0], [0.0, 150.0, 60.0], [0.0, 0.0, 1.0]])
POSE = look_at((0.5, 0.0, 1.0), (0.5, 0.0, 0.0), (1.0, 0.0, 0.0))


def _scene(*boxes):
    """Depth (H, W) of boxes given as (rows, cols, height in m) on a bare table, and one label
    for all of them, as a segmenter that merged them would give."""
    depth = np.ones((120, 160), np.float32)
    labels = np.full(depth.shape, -1, np.int32)
    for rows, cols, height in boxes:
        depth[rows, cols] = 1.0 - height
        labels[rows, cols] = 0
    return depth, labels


def test_a_tall_object_in_front_of_another_is_split_off():
    depth, labels = _scene((slice(20, 60), slice(20, 50), 0.10), (slice(20, 60), slice(50, 80), 0.05))
    out = split_at_depth_jumps(labels, depth, K, POSE)
    ids = set(np.unique(out)) - {-1}
    assert len(ids) == 2
    assert out[40, 30] != out[40, 70] and out[0, 0] == -1
    # The larger piece (here the tall one, ties go to the first found) keeps the id.
    assert 0 in ids and (out == -1).sum() == (labels == -1).sum()


def test_noise_small_steps_and_small_pieces_do_not_split():
    rng = np.random.default_rng(0)
    # One object, with 2 mm jitter: no closed line of 1 cm jumps.
    depth, labels = _scene((slice(20, 60), slice(20, 80), 0.05))
    noisy = depth + np.where(labels >= 0, rng.normal(0, 0.002, depth.shape), 0).astype(np.float32)
    assert np.array_equal(split_at_depth_jumps(labels, noisy, K, POSE), labels)
    # Two levels 4 mm apart: one object's own relief.
    depth, labels = _scene((slice(20, 60), slice(20, 50), 0.054), (slice(20, 60), slice(50, 80), 0.05))
    assert np.array_equal(split_at_depth_jumps(labels, depth, K, POSE), labels)
    # A tall part of 100 pixels (a shackle, a handle) stays with its object.
    depth, labels = _scene((slice(20, 60), slice(20, 80), 0.05), (slice(25, 35), slice(25, 35), 0.09))
    assert np.array_equal(split_at_depth_jumps(labels, depth, K, POSE), labels)


def test_missing_readings_never_cut():
    depth, labels = _scene((slice(20, 60), slice(20, 80), 0.05))
    depth[:, 48:52] = 0.0  # a band of dropout across the object
    assert np.array_equal(split_at_depth_jumps(labels, depth, K, POSE), labels)


def test_an_empty_segmentation_is_returned_as_it_is():
    depth, labels = _scene()
    assert np.array_equal(split_at_depth_jumps(labels, depth, K, POSE), labels)


def test_the_learned_segmenter_splits_and_learned_network_does_not():
    from declutter.perception.registry import make_segmenter

    assert make_segmenter("learned").cfg.split_step > 0
    assert make_segmenter("learned-network").cfg.split_step == 0
