import numpy as np

from declutter.perception.metrics import pool_scores, segmentation_scores


def _labels():
    t = np.full((60, 80), -1, np.int32)
    t[5:25, 5:25] = 0
    t[30:50, 40:70] = 1
    return t


def test_perfect_prediction_scores_one():
    t = _labels()
    s = segmentation_scores(t.copy(), t)
    assert s["overlap_f"] == s["boundary_f"] == 1.0 and s["tp"] == 2


def test_merging_two_objects_costs_object_f():
    t = _labels()
    merged = np.where(t >= 0, 0, -1)
    pooled = pool_scores([segmentation_scores(merged, t)])
    # The merged instance still overlaps the larger object with IoU 0.6: one of two found.
    assert pooled["object_p"] == 1.0 and pooled["object_r"] == 0.5
    assert pooled["overlap_f"] < 1.0


def test_empty_images():
    empty = np.full((10, 10), -1, np.int32)
    s = segmentation_scores(empty, empty)
    assert s["overlap_f"] == 1.0 and s["n_true"] == 0
    s = segmentation_scores(empty, _labels()[:10, :10])
    assert s["overlap_f"] == 0.0
