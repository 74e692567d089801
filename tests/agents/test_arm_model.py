"""The agent's model of its arm answers as the executor's reach check does."""

import math

import numpy as np
import pytest

from declutter.agents.arm_model import ArmModel
from declutter.agents.placers.learned import grasp_yaw_for_turn
from declutter.simulation.primitives import reachable_from_above
from declutter.simulation.world import World


@pytest.fixture(scope="module")
def arm():
    model = ArmModel()
    yield model
    model.close()


def test_the_arm_model_agrees_with_the_executors_check(arm):
    world = World()
    try:
        poses = [(0.5, 0.0, 0.3, 0.02), (0.28, -0.18, 4.0, 0.02), (0.28, -0.18, 0.87, 0.02), (0.9, 0.4, 1.0, 0.02)]
        said = [arm.reaches(*p) for p in poses]
        assert said == [reachable_from_above(world.robot, *p) for p in poses]
        assert said == [True, False, True, False]  # near the base the yaw decides; beyond the arm nothing reaches
    finally:
        world.close()


def test_a_grasp_yaw_whose_place_the_arm_reaches_is_taken_over_a_roomier_one():
    turn = 0.5
    assert grasp_yaw_for_turn(0.2, turn) == 0.2  # the wrist has most room to turn from here...
    flipped = grasp_yaw_for_turn(0.2, turn, reaches=lambda grasp_yaw, release_yaw: 1 + (grasp_yaw > 1.0))
    assert flipped == pytest.approx(0.2 + math.pi)  # ...but only half a turn round reaches the goal
    assert grasp_yaw_for_turn(0.2, turn, reaches=lambda *_: 1) == 0.2  # no place reaches: as before
    kept = grasp_yaw_for_turn(0.2, turn, reaches=lambda grasp_yaw, release_yaw: 1 if grasp_yaw < 1.0 else 0)
    assert kept == 0.2  # the grasp itself is out of reach half a turn round


def test_grasp_candidates_out_of_the_arms_reach_are_passed_over():
    import torch

    from declutter.policies.push_grasp import PushGraspConfig, PushGraspNet
    from declutter.policies.push_grasp.policy import PushGraspPolicy

    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[120:136, 120:136] = 0.03
    mask = height > 0.01
    cfg = PushGraspConfig(trunk="tiny", width=8, head_width=8)
    q = torch.full((2, cfg.rotations, 128, 128), -1.0)
    q[1, 4, 64, 64] = 2.0  # the best grasp, closing along y...
    q[1, 0, 64, 64] = 1.0  # ...then the same closing along x
    policy = PushGraspPolicy(PushGraspNet(cfg))
    best = policy.decide(color, height, mask, q=q, keep_clear=True)
    reachable = policy.decide(color, height, mask, q=q, keep_clear=True, reaches=lambda d: d.rotation != 4)
    assert best.rotation == 4 and reachable.rotation == 0
