"""How a place lets go: the order of the freeing moves, without physics (a recording robot)."""

from types import SimpleNamespace

import pytest

from declutter.simulation import primitives as P
from declutter.simulation.robot import FINGERTIP_BELOW_TARGET


class RecordingRobot:
    def __init__(self):
        self.moves = []

    def move_to(self, pos, yaw, slow=False, **_):
        self.moves.append((tuple(round(v, 4) for v in pos), round(yaw, 4)))
        return True

    def wait(self, steps):
        pass

    def finger_load(self):
        return 0.0


def _primitives(monkeypatch, caught_checks: int):
    """Primitives whose fingers read loaded for the first ``caught_checks`` checks."""
    robot = RecordingRobot()
    prim = P.Primitives(SimpleNamespace(robot=robot))
    answers = iter([True] * caught_checks)
    monkeypatch.setattr(prim, "_caught", lambda: next(answers, False))
    return prim, robot


def test_a_free_object_is_left_at_the_first_lift(monkeypatch):
    prim, robot = _primitives(monkeypatch, caught_checks=0)
    assert prim._lift_free(0.5, 0.0, 0.3, z=0.05, rest_z=0.04)
    assert [m[0][2] for m in robot.moves] == [0.05, 0.05, 0.09]


def test_a_wedged_object_is_set_on_the_surface_before_the_fingers_turn(monkeypatch):
    in_air = 6  # stay, two slides, a sideways slide, two wrist turns
    prim, robot = _primitives(monkeypatch, caught_checks=in_air + 1)
    assert prim._lift_free(0.5, 0.0, 0.3, z=0.05, rest_z=0.04)
    heights = [m[0][2] for m in robot.moves]
    assert set(heights[: 3 * in_air]) == {0.05, 0.09}  # in the air first
    low = round(0.04 - P.REST_PRESS, 4)
    assert heights[3 * in_air : 3 * in_air + 2] == [low, low]  # then resting on the surface
    # The second on-surface move is the wrist turn, made while the surface holds the object.
    (_, yaw_before), (_, yaw_turned) = robot.moves[3 * in_air + 3], robot.moves[3 * in_air + 4]
    assert yaw_turned == pytest.approx(yaw_before + P.RELEASE_TWIST)


def test_a_low_grasp_keeps_the_fingertips_off_the_table(monkeypatch):
    prim, robot = _primitives(monkeypatch, caught_checks=100)
    assert not prim._lift_free(0.5, 0.0, 0.3, z=0.02, rest_z=FINGERTIP_BELOW_TARGET)
    assert min(m[0][2] for m in robot.moves) == pytest.approx(FINGERTIP_BELOW_TARGET + 0.001)


class GrippingRobot(RecordingRobot):
    """Fingers that close on the wedged object (gap 5 cm) and read it held while closed."""

    def __init__(self):
        super().__init__()
        self.closed = False

    def open_gripper(self, steps=40):
        self.closed = False

    def close_gripper(self, steps=60):
        self.closed = True

    def finger_gap(self):
        return 0.05 if self.closed else 0.08


def test_an_object_stuck_on_release_is_gripped_again_and_kept_until_the_regrips_run_out(monkeypatch):
    robot = GrippingRobot()
    prim = P.Primitives(SimpleNamespace(robot=robot))
    monkeypatch.setattr(prim, "_lift_free", lambda *a: False)  # it stays wedged however the fingers move
    parked = []
    monkeypatch.setattr(prim, "park", lambda: parked.append(True))
    prim.grasp_z = 0.03
    robot.closed = True
    for _ in range(P.MAX_REGRIPS):
        assert prim._set_down(0.5, 0.0, 0.3, z=0.05, rest_z=0.03, open_steps=1) == (False, "stuck")
        assert prim.holding() and prim.grasp_z == 0.03 and not parked  # in the hand, over the spot
        assert robot.moves[-1][0] == (0.5, 0.0, P.SAFE_Z)
    assert prim._set_down(0.5, 0.0, 0.3, z=0.05, rest_z=0.03, open_steps=1) == (False, "stuck")
    assert not prim.holding() and parked  # given up: parked with it, as before


def _stuck_for_good(monkeypatch, free_aside: bool):
    """Primitives whose held object no release and no regrip frees, and the aside spot frees or not."""
    robot = GrippingRobot()
    prim = P.Primitives(SimpleNamespace(robot=robot))
    monkeypatch.setattr(P, "reachable_from_above", lambda *a: True)
    monkeypatch.setattr(prim, "_caught", lambda: True)
    monkeypatch.setattr(prim, "_lift_free", lambda x, y, *a: free_aside and (x, y) == P.ASIDE)
    parked = []
    monkeypatch.setattr(prim, "park", lambda: parked.append(True))
    prim.grasp_z, prim.regrips = 0.03, P.MAX_REGRIPS
    robot.closed = True
    return prim, robot, parked


def test_an_object_no_regrip_frees_waits_beside_the_workspace_not_over_the_base(monkeypatch):
    prim, robot, parked = _stuck_for_good(monkeypatch, free_aside=False)
    assert prim._set_down(0.5, 0.1, 0.3, z=0.05, rest_z=0.03, open_steps=1) == (False, "stuck")
    assert not prim.holding() and not parked
    assert robot.moves[-1][0] == (*P.ASIDE, P.SAFE_Z)  # the next move drops it there, in reach


def test_an_object_freed_beside_the_workspace_is_left_there_and_the_hand_waits_over_it(monkeypatch):
    prim, robot, parked = _stuck_for_good(monkeypatch, free_aside=True)
    assert prim._set_down(0.5, 0.1, 0.3, z=0.05, rest_z=0.03, open_steps=1) == (False, "stuck")
    assert not prim.holding() and not parked  # read free is not always free: no parking with it
    assert robot.moves[-1][0] == (*P.ASIDE, P.SAFE_Z)


def test_a_release_after_a_regrip_leaves_by_the_aside_spot(monkeypatch):
    robot = GrippingRobot()
    prim = P.Primitives(SimpleNamespace(robot=robot))
    monkeypatch.setattr(P, "reachable_from_above", lambda *a: True)
    monkeypatch.setattr(prim, "_lift_free", lambda *a: True)  # read free at the place
    parked = []
    monkeypatch.setattr(prim, "park", lambda: parked.append(True))
    for caught, outcome in ((False, (True, "ok")), (True, (False, "stuck"))):
        monkeypatch.setattr(prim, "_caught", lambda c=caught: c)
        prim.grasp_z, prim.regrips, robot.closed = 0.03, 1, True
        robot.moves.clear()
        assert prim._set_down(0.5, 0.1, 0.3, z=0.05, rest_z=0.03, open_steps=1) == outcome
        assert robot.moves[-1][0] == (*P.ASIDE, P.SAFE_Z) and not parked
    prim.grasp_z, prim.regrips, robot.closed = 0.03, 0, True  # no regrip: straight to the parking pose
    robot.moves.clear()
    assert prim._set_down(0.5, 0.1, 0.3, z=0.05, rest_z=0.03, open_steps=1) == (True, "ok")
    assert (*P.ASIDE, P.SAFE_Z) not in [m[0] for m in robot.moves] and parked
