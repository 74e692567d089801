import math

import numpy as np
import pytest

from declutter.tasks.metrics import (
    min_feedback_vertex_set,
    planar_rotation_error_deg,
    quaternion_matrix,
    yaw_error_deg,
)


@pytest.mark.parametrize(
    "yaw, goal, order, expected",
    [
        (0.0, math.radians(170), 1, 170.0),
        (0.0, math.radians(190), 1, 170.0),
        (0.0, math.pi, 2, 0.0),
        (0.0, math.radians(100), 2, 80.0),
        (math.radians(95), 0.0, 4, 5.0),
        (math.radians(-44), 0.0, 4, 44.0),
    ],
)
def test_symmetric_rotation_error(yaw, goal, order, expected):
    assert yaw_error_deg(yaw, goal, order) == pytest.approx(expected, abs=1e-9)


def test_continuous_symmetry_has_no_rotation_error():
    assert math.isnan(yaw_error_deg(1.0, 2.0, 0))


def _quat(axis, angle):
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return (*(axis * math.sin(angle / 2)), math.cos(angle / 2))


def _compose(q1, q2):
    """Quaternion of the rotation q1 after q2."""
    x1, y1, z1, w1 = q1
    x2, y2, z2, w2 = q2
    return (
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
    )


# A spoon-like body: long along x, a bowl at +x makes it asymmetric end to end, thin in z.
ROD = np.array([[x, y, z] for x in np.linspace(-0.08, 0.08, 9) for y in (-0.005, 0.005) for z in (0.0, 0.01)])
ROD = np.vstack([ROD, [[0.09, 0.02, 0.0], [0.09, -0.02, 0.0], [0.1, 0.0, 0.0]]])


def test_quaternion_matrix_matches_an_axis_turn():
    r = quaternion_matrix(_quat([0, 0, 1], math.pi / 2))
    assert r @ np.array([1.0, 0.0, 0.0]) == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


@pytest.mark.parametrize("order", [1, 2, 4])
@pytest.mark.parametrize("turn_deg", [0.0, 7.0, 44.0, 100.0, -170.0])
def test_planar_rotation_of_an_upright_turn_is_the_yaw_error(order, turn_deg):
    goal_yaw, yaw = 0.3, 0.3 + math.radians(turn_deg)
    got = planar_rotation_error_deg(ROD, _quat([0, 0, 1], yaw), _quat([0, 0, 1], goal_yaw), order)
    assert got == pytest.approx(yaw_error_deg(yaw, goal_yaw, order), abs=1e-6)


def test_a_flip_along_the_long_axis_leaves_the_heading():
    """Rolled onto its back about its handle (x) and turned 5 degrees: 5. Flipped end over end
    (about the level axis across it): the bowl points back, 180, or none with 2-fold symmetry."""
    goal = _quat([0, 0, 1], 0.2)
    rolled = _compose(_quat([0, 0, 1], 0.2 + math.radians(5)), _quat([1, 0, 0], math.pi))
    assert planar_rotation_error_deg(ROD, rolled, goal, 1) == pytest.approx(5.0, abs=0.5)
    end_over_end = _compose(goal, _quat([0, 1, 0], math.pi))  # the bowl now points the other way
    assert planar_rotation_error_deg(ROD, end_over_end, goal, 1) == pytest.approx(180.0, abs=1.0)
    assert planar_rotation_error_deg(ROD, end_over_end, goal, 2) < 1.0  # the same, end for end


def test_where_the_handle_is_not_the_x_axis_a_flip_is_scored_by_the_footprint():
    """The rod's handle lies 20 degrees off its body's x axis (a scanned mesh's frame is
    arbitrary). Rolled about the handle, its footprint is where it was: 0, though the x axis's
    yaw is mirrored 40 degrees off (rot episode 0's spoon: 1.2 against 38.1). Rolled about
    the x axis, the handle swings 40 degrees while the x axis's yaw stays put."""
    phi = math.radians(20)
    turn = np.array([[math.cos(phi), -math.sin(phi), 0.0], [math.sin(phi), math.cos(phi), 0.0], [0.0, 0.0, 1.0]])
    rod = ROD @ turn.T
    goal = (0.0, 0.0, 0.0, 1.0)
    about_handle = _quat([math.cos(phi), math.sin(phi), 0.0], math.pi)
    x_axis = quaternion_matrix(about_handle)[:, 0]
    assert math.degrees(math.atan2(x_axis[1], x_axis[0])) == pytest.approx(40.0, abs=1e-6)
    assert planar_rotation_error_deg(rod, about_handle, goal, 1) == pytest.approx(0.0, abs=1e-6)
    about_x = _quat([1.0, 0.0, 0.0], math.pi)
    assert quaternion_matrix(about_x)[:, 0] == pytest.approx([1.0, 0.0, 0.0])
    assert planar_rotation_error_deg(rod, about_x, goal, 1) == pytest.approx(40.0, abs=2.0)


def test_continuous_symmetry_has_no_planar_rotation_error():
    assert math.isnan(planar_rotation_error_deg(ROD, _quat([0, 0, 1], 1.0), _quat([0, 0, 1], 0.0), 0))


def test_feedback_vertex_set():
    assert min_feedback_vertex_set([1, 2, 3], set()) == 0
    assert min_feedback_vertex_set([1, 2], {(1, 2), (2, 1)}) == 1
    two_swaps = {(1, 2), (2, 1), (3, 4), (4, 3)}
    assert min_feedback_vertex_set([1, 2, 3, 4], two_swaps) == 2
    triangle_with_chord = {(1, 2), (2, 3), (3, 1), (1, 3)}
    assert min_feedback_vertex_set([1, 2, 3], triangle_with_chord) == 1
    chain = {(1, 2), (2, 3)}
    assert min_feedback_vertex_set([1, 2, 3], chain) == 0


def _two_copies_episode(world, target_at, other_at):
    """Two copies of one model: the first is the target (goal at (0.5, -0.1)), the second is not;
    each is put where the test says ("goal", "bin" or "away")."""
    import numpy as np

    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import PlanarPose
    from declutter.tasks.scene import Episode

    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    bx, by = world.cfg.bin.center[:2]
    spots = {"goal": (0.5, -0.1, 0.05), "bin": (bx, by, 0.1), "away": (0.5, 0.15, 0.05)}
    a = world.add_object(model, *spots[target_at][:2], 0.0, z=spots[target_at][2])
    b = world.add_object(model, *spots[other_at][:2], 0.0, z=spots[other_at][2])
    world.settle()
    return Episode(
        "test", 0, 0, [a, b], [model, model], [True, False], {a: PlanarPose(0.5, -0.1, 0.0)}, {}, np.zeros(1)
    )


@pytest.mark.parametrize(
    "target_at, other_at, complete",
    [("goal", "bin", True), ("bin", "goal", True), ("away", "goal", False), ("goal", "away", False)],
)
def test_copies_of_a_model_are_interchangeable(world, target_at, other_at, complete):
    # No image tells two copies apart: the non-target copy on the goal and the target copy in
    # the bin complete the episode just as well.
    from declutter.tasks.metrics import episode_metrics, is_complete, unfinished_objects

    ep = _two_copies_episode(world, target_at, other_at)
    assert is_complete(world, ep) is complete
    m = episode_metrics(world, ep)
    assert m.completed is complete and m.non_targets == 1
    left = unfinished_objects(world, ep)
    assert bool(left) is not complete
    at = [list(world.pose(b)[0][:2]) for b in ep.bodies]
    for obj in left:  # where it ended, for the failure census
        assert any(obj["xy_m"] == pytest.approx(xy, abs=1e-3) for xy in at)
    if other_at == "goal":
        assert m.position_error_cm < 2.0  # the copy on the goal is the one judged


def test_episode_scores_use_the_goal_orientation_and_keep_the_x_axis_yaw(world):
    """Without a stored orientation the goal is upright at its yaw; a box turned 10 degrees on
    its goal reads 10 by both measures, and its placement record holds both."""
    from declutter.tasks.metrics import filled_errors, placements

    ep = _two_copies_episode(world, "goal", "bin")
    body = ep.targets[0]
    assert ep.goal_orientation(body) == pytest.approx((0.0, 0.0, 0.0, 1.0))
    x, y = ep.goal_poses[body].x, ep.goal_poses[body].y
    pos, _ = world.pose(body)
    world.p.resetBasePositionAndOrientation(body, [x, y, pos[2]], _quat([0, 0, 1], math.radians(10)))
    assert filled_errors(world, ep)[body][1] == pytest.approx(10.0, abs=1e-6)
    record = placements(world, ep)[0]
    assert record["rotation_error_deg"] == pytest.approx(10.0) and record["x_axis_yaw_error_deg"] == pytest.approx(10.0)
    assert not record["tipped"]
