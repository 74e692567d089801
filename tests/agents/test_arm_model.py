"""The agent's model of its arm answers as the executor's reach check does."""

import math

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
    flipped = grasp_yaw_for_turn(0.2, turn, reaches=lambda grasp_yaw, release_yaw: grasp_yaw > 1.0)
    assert flipped == pytest.approx(0.2 + math.pi)  # ...but only half a turn round reaches the goal
    assert grasp_yaw_for_turn(0.2, turn, reaches=lambda *_: False) == 0.2  # none reaches: as before
