import math

import pytest

from declutter.agents.oracle.parts import place_options
from declutter.simulation.primitives import normalize_grasp_yaw
from declutter.simulation.robot import WRIST_YAW_WINDOW, Panda
from declutter.simulation.world import PlanarPose
from declutter.tasks.metrics import yaw_error_deg


def _carry(obj: PlanarPose, grip_xy, grip_yaw, new_xy, new_yaw) -> PlanarPose:
    """Where a rigidly held object ends up when the gripper moves to (new_xy, new_yaw)."""
    c, s = math.cos(-grip_yaw), math.sin(-grip_yaw)
    dx, dy = obj.x - grip_xy[0], obj.y - grip_xy[1]
    u, v = c * dx - s * dy, s * dx + c * dy
    cn, sn = math.cos(new_yaw), math.sin(new_yaw)
    return PlanarPose(new_xy[0] + cn * u - sn * v, new_xy[1] + sn * u + cn * v, obj.yaw - grip_yaw + new_yaw)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_place_options_put_the_object_on_its_goal(order):
    obj = PlanarPose(0.42, -0.08, 2.6)
    grip, grip_yaw = (0.45, -0.07), 1.1
    goal = PlanarPose(0.6, 0.12, -2.9)
    options = place_options(obj, grip, grip_yaw, goal.x, goal.y, goal.yaw, order)
    assert options, "some equivalent goal yaw must fit the wrist window"
    for px, py, gy in options:
        assert Panda.wrist_can_turn_to(gy)
        landed = _carry(obj, grip, grip_yaw, (px, py), gy)
        assert math.hypot(landed.x - goal.x, landed.y - goal.y) < 1e-9
        assert yaw_error_deg(landed.yaw, goal.yaw, order) < 1e-6
    turns = [abs(gy - grip_yaw) for _, _, gy in options]
    assert turns == sorted(turns)  # least wrist turn first


def test_continuous_symmetry_keeps_the_object_yaw():
    obj = PlanarPose(0.4, 0.0, 0.7)
    (px, py, gy), *_ = place_options(obj, (0.41, 0.0), 1.5, 0.55, 0.1, 2.0, 0)
    assert gy == pytest.approx(1.5)
    assert _carry(obj, (0.41, 0.0), 1.5, (px, py), gy).x == pytest.approx(0.55)


def test_grasp_yaw_kept_inside_the_wrist_window_and_folded_outside():
    lo, hi = WRIST_YAW_WINDOW
    assert normalize_grasp_yaw(lo + 0.1) == pytest.approx(lo + 0.1)
    assert normalize_grasp_yaw(hi - 0.1) == pytest.approx(hi - 0.1)
    folded = normalize_grasp_yaw(hi + 0.5)
    assert 0 <= folded < math.pi and math.isclose((hi + 0.5 - folded) % math.pi, 0, abs_tol=1e-9)
    # The same hand pose a full turn round is inside the window: that, not the hand turned over.
    assert normalize_grasp_yaw(math.radians(337.5)) == pytest.approx(math.radians(-22.5))


class _FakeGroundTruth:
    """Just what OraclePlacer.plan reads: one held target whose goal another object blocks."""

    class _Robot:
        @staticmethod
        def grasp_target_pose():
            return (0.5, 0.0, 0.3), 0.0

    def __init__(self):
        from types import SimpleNamespace

        import numpy as np

        self.world = SimpleNamespace(robot=self._Robot())
        self.episode = SimpleNamespace(goal_poses={3: PlanarPose(0.4, 0.1, 0.0)})
        self._points = np.zeros((4, 3))

    def held_body(self):
        return 3

    def is_target(self, body):
        return body == 3

    def points(self, body):
        return self._points

    def active(self):
        return [3, 4]

    def goal_blockers(self, body):
        return [4]


def test_the_oracle_placer_keeps_a_target_on_the_table_and_moves_on_after_failed_places(monkeypatch):
    from declutter.agents.base import Action
    from declutter.agents.oracle.placer import MAX_REPEATS, OraclePlacer

    asked = []

    def buffer_pose(self, body, obstacles, turn=0.0, skip=0, on_goals=False):
        asked.append((skip, on_goals))
        if not on_goals:  # clutter: no spot off every goal
            return None
        return Action("place", 0.3 + 0.01 * skip, 0.0, 0.0, info={"object": body, "to": "buffer on a goal"})

    monkeypatch.setattr(OraclePlacer, "_buffer_pose", buffer_pose)
    placer = OraclePlacer()
    placer.reset(_FakeGroundTruth())
    first = placer.plan(None)
    assert first.primitive == "place" and first.info["to"] == "buffer on a goal"
    assert asked == [(0, False), (0, True)]
    # The hand did not move (the place could not be executed): the next spot, not the same one.
    second = placer.plan(None)
    assert second.primitive == "place" and second.x > first.x
    for _ in range(MAX_REPEATS - 2):
        placer.plan(None)
    assert placer.plan(None).primitive == "place_in_bin"  # gives up in the end: no endless loop


def test_the_oracle_grasper_plans_nothing_for_an_instance_that_is_no_body():
    """A graph sequencer's instance ids are bodies with oracle masks, but not a piece it split
    off an instance (``split_spills``): the oracle grasper has nothing to plan on there."""
    from types import SimpleNamespace

    from declutter.agents.oracle.parts import OracleGrasper

    grasper = OracleGrasper()
    grasper.reset(SimpleNamespace(world=SimpleNamespace(objects={5: None, 6: None})))
    assert grasper.plan(None, 99) is None


def test_the_oracle_placer_sets_a_target_back_where_it_was_picked_when_no_spot_is_free(monkeypatch):
    from declutter.agents.oracle.placer import MAX_REPEATS, OraclePlacer

    monkeypatch.setattr(OraclePlacer, "_buffer_pose", lambda self, *a, **k: None)  # not even on a goal
    placer = OraclePlacer()
    placer.reset(_FakeGroundTruth())
    back = placer.plan(None)
    assert back.primitive == "place" and back.info["to"] == "back"
    assert (back.x, back.y, back.yaw) == (0.5, 0.0, 0.0)  # under the hand, which has not moved since the grasp
    for _ in range(MAX_REPEATS - 1):
        placer.plan(None)
    assert placer.plan(None).primitive == "place_in_bin"
