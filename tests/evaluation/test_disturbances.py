import math

import numpy as np
import pytest

from declutter.evaluation.disturbances import Disturbances, disturbance_markdown, scene_state
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import PlanarPose
from declutter.tasks.scene import Episode


def _episode(world):
    """A sugar box on its goal at (0.5, -0.1) and a non-target copy at (0.5, 0.15)."""
    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    a = world.add_object(model, 0.5, -0.1, 0.0)
    b = world.add_object(model, 0.5, 0.15, 0.0)
    world.settle()
    return Episode(
        "test", 0, 0, [a, b], [model, model], [True, False], {a: PlanarPose(0.5, -0.1, 0.0)}, {}, np.zeros(1)
    )


def _put(world, body, x, y, z, tipped=False):
    quat = world.p.getQuaternionFromEuler([math.pi / 2 if tipped else 0.0, 0.0, 0.0])
    world.p.resetBasePositionAndOrientation(body, [x, y, z], quat)
    world.p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0])


def test_each_primitive_is_charged_with_what_it_undid(world):
    ep = _episode(world)
    box, copy = ep.bodies
    log = Disturbances()
    z = world.pose(box)[0][2]

    log.before(world, ep)
    _put(world, box, 0.5, -0.1, 0.3)  # lifted by a grasp: off its goal on purpose
    log.after(world, ep, "grasp", "ok")
    log.before(world, ep)
    _put(world, box, 0.5, -0.1, z)  # set back down
    log.after(world, ep, "place", "ok")
    assert scene_state(world, ep).filled == {box: box}

    log.before(world, ep, (0.51, -0.1))  # a push at the box itself
    _put(world, box, 0.62, -0.1, 0.05, tipped=True)  # knocked off and over by a push
    log.after(world, ep, "push", "ok")
    log.before(world, ep)
    _put(world, copy, 0.5, -0.5, 0.05)  # flung beyond the arm's reach, on the table
    log.after(world, ep, "place_in_bin", "dropped")

    out = log.to_dict()
    assert out["disturbances"]["unfilled"] == {"grasp": 0, "place": 0, "push": 1, "place_in_bin": 0}
    assert out["disturbances"]["tipped"]["push"] == 1 and sum(out["disturbances"]["tipped"].values()) == 1
    assert out["disturbances"]["out_of_reach"] == {"grasp": 0, "place": 0, "push": 0, "place_in_bin": 1}
    assert sum(out["disturbances"]["binned"].values()) == 0  # "dropped" on the way, not in the bin
    push = {"action": 2, "primitive": "push", "reason": "ok", "object": "004_sugar_box", "own": True}
    bin_drop = {"action": 3, "primitive": "place_in_bin", "reason": "dropped", "object": "004_sugar_box", "own": False}
    assert out["disturbance_log"] == [
        {**push, "event": "unfilled"},
        {**push, "event": "tipped"},
        {**bin_drop, "event": "out_of_reach"},
    ]
    assert out["outcomes"] == {
        "grasp": {"ok": 1},
        "place": {"ok": 1},
        "place_in_bin": {"dropped": 1},
        "push": {"ok": 1},
    }


def test_a_target_sent_to_the_bin_is_logged_with_the_agents_reason(world):
    ep = _episode(world)
    box, copy = ep.bodies
    log = Disturbances()
    cx, cy = world.cfg.bin.center
    _put(world, box, 0.5, -0.1, 0.3)  # the target, in the hand
    log.before(world, ep)
    _put(world, box, cx, cy, 0.05)  # binned, but its copy can still fill its goal: no entry
    log.after(world, ep, "place_in_bin", "ok", "matched to no goal object")
    _put(world, copy, 0.5, 0.15, 0.3)
    log.before(world, ep)
    _put(world, copy, cx + 0.1, cy, 0.05)  # now nothing is left for the goal
    log.after(world, ep, "place_in_bin", "ok", "matched to no goal object")
    out = log.to_dict()
    assert sum(out["disturbances"]["binned"].values()) == 2
    binned = [e for e in out["disturbance_log"] if e["event"] == "target_binned"]
    assert binned == [
        {
            "action": 1,
            "primitive": "place_in_bin",
            "reason": "ok",
            "event": "target_binned",
            "object": "004_sugar_box",
            "own": True,
            "why": "matched to no goal object",
        }
    ]
    assert "target_binned" in out["logged_events"]


def test_after_needs_a_before(world):
    with pytest.raises(RuntimeError, match="before"):
        Disturbances().after(world, _episode(world), "push", "ok")


def test_an_object_picked_up_lying_and_set_down_lying_is_not_counted(world):
    ep = _episode(world)
    box, _ = ep.bodies
    log = Disturbances()
    _put(world, box, 0.45, -0.1, 0.05, tipped=True)  # lying before the episode's first primitive
    log.before(world, ep)
    _put(world, box, 0.45, -0.1, 0.3, tipped=True)  # picked up
    log.after(world, ep, "grasp", "ok")
    log.before(world, ep)
    _put(world, box, 0.6, -0.1, 0.05, tipped=True)  # set down as it was held
    log.after(world, ep, "place", "ok")
    log.before(world, ep)
    _put(world, box, 0.6, -0.1, 0.08)  # stood up by a push, then knocked over again
    log.after(world, ep, "push", "ok")
    log.before(world, ep)
    _put(world, box, 0.6, -0.1, 0.05, tipped=True)
    log.after(world, ep, "grasp", "nothing_grasped")
    assert log.to_dict()["disturbances"]["tipped"] == {"grasp": 1, "place": 0, "push": 0}


def test_a_point_inside_a_footprint_is_on_it():
    from declutter.evaluation.disturbances import _plane_distance

    square = np.array([[0.0, 0.0], [0.1, 0.0], [0.1, 0.1], [0.0, 0.1]])
    assert _plane_distance(square, (0.05, 0.05)) == 0.0  # 7 cm from every corner
    assert _plane_distance(square, (0.13, 0.0)) == pytest.approx(0.03)


def test_a_push_at_a_screwdrivers_tip_is_a_push_of_the_screwdriver(world):
    model = next(m for m in resolve_objects("test") if m.name == "043_phillips_screwdriver")
    body = world.add_object(model, 0.5, 0.0, 0.0)
    world.settle()
    ep = Episode("test", 0, 0, [body], [model], [True], {body: PlanarPose(0.5, 0.0, 0.0)}, {}, np.zeros(1))
    points = world.surface_points(body)[:, :2]
    tip = points[np.argmax(np.linalg.norm(points - world.pose(body)[0][:2], axis=1))]
    assert np.linalg.norm(tip - world.pose(body)[0][:2]) > 0.5 * math.hypot(*model.size)  # past the box's half diagonal
    log = Disturbances()
    log.before(world, ep, tuple(tip))
    _put(world, body, 0.6, 0.1, 0.05)
    log.after(world, ep, "push", "ok")
    assert log.to_dict()["disturbance_log"] == [
        {"action": 0, "primitive": "push", "reason": "ok", "event": "unfilled", "object": model.name, "own": True}
    ]


def test_the_disturbance_table_sums_what_each_primitive_undid():
    def rec(done, unfilled_by_grasp, tipped_by_push):
        d = {"unfilled": {"grasp": unfilled_by_grasp}, "tipped": {"push": tipped_by_push}}
        return {"completed": done, "disturbances": d}

    records = [rec(True, 1, 0), rec(False, 2, 3), {"completed": False}]  # the last from before session 46
    table = disturbance_markdown([("rot-clutter-sel", records), ("rot", [{"completed": True}])])
    assert "| rot-clutter-sel | 2 (1) | 3 (2) / 0 (0) / 0 (0) / 0 (0) | 0 (0) / 3 (3) / 0 (0) / 0 (0) |" in table
    assert "| rot |" not in table
    assert disturbance_markdown([("rot", [{"completed": True}])]) == ""


def test_the_target_bin_table_counts_the_records_whose_log_lists_them():
    events = {"logged_events": ["unfilled", "target_binned"]}
    binned = {"event": "target_binned", "primitive": "place_in_bin", "own": True, "why": "matched to no goal object"}
    knocked = {"event": "target_binned", "primitive": "place_in_bin", "own": False, "why": None}
    records = [
        {"completed": False, "disturbances": {}, "disturbance_log": [binned, binned, knocked], **events},
        {"completed": True, "disturbances": {}, "disturbance_log": [], **events},
        {"completed": False, "disturbances": {}, "disturbance_log": []},  # before session 48: not counted
    ]
    table = disturbance_markdown([("rot-clutter-sel", records)])
    assert "| rot-clutter-sel | 2 (1) | place_in_bin | held | matched to no goal object | 2 |" in table
    assert "| rot-clutter-sel | 2 (1) | place_in_bin | another's | - | 1 |" in table
    assert "Targets sent to the bin" not in disturbance_markdown([("rot", records[2:])])
