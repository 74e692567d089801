import numpy as np

from declutter.evaluation.perception import copy_aware_correct, score_matching


def test_copies_of_one_model_are_interchangeable():
    # Two copies of "a": the target copy was called non-target and the other one target.
    assert copy_aware_correct(["a", "a", "b"], [True, False, True], [False, True, True]) == 3
    # One copy missed by segmentation is wrong whatever the other gets.
    assert copy_aware_correct(["a", "a"], [True, False], [None, True]) == 1
    assert copy_aware_correct(["a", "b"], [True, False], [False, True]) == 0


def test_score_matching_counts_right_and_wrong_pairs():
    true_c = np.full((20, 20), -1, np.int32)
    true_c[0:5, 0:5], true_c[10:15, 10:15], true_c[0:5, 10:15] = 0, 1, 2
    true_g = np.full((20, 20), -1, np.int32)
    true_g[10:15, 0:5], true_g[15:20, 15:20] = 0, 1  # objects 0 and 1 are targets, 2 is not
    pred_c, pred_g = true_c + 0, true_g + 0  # a perfect segmentation, same ids
    names, is_target = ["a", "b", "c"], [True, True, False]
    yaw = [0.0, 0.0, 0.0]
    goal_yaw = [0.5, 0.0, np.nan]
    good = score_matching(
        {0: 0, 1: 1, 2: None},
        {0: 0.5, 1: 0.0},
        pred_c,
        pred_g,
        true_c,
        true_g,
        names,
        is_target,
        yaw,
        goal_yaw,
        [1, 1, 1],
    )
    assert (good["right"], good["total"], good["cls_right"], good["cls_total"]) == (2, 2, 3, 3)
    assert all(e < 1e-6 for e, _ in good["rot"])
    bad = score_matching(
        {0: 0, 1: None, 2: 1}, {}, pred_c, pred_g, true_c, true_g, names, is_target, yaw, goal_yaw, [1, 1, 1]
    )
    assert (bad["right"], bad["cls_right"]) == (1, 1)
