import math

import pytest

from declutter.tasks.metrics import min_feedback_vertex_set, yaw_error_deg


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
    assert bool(unfinished_objects(world, ep)) is not complete
    if other_at == "goal":
        assert m.position_error_cm < 2.0  # the copy on the goal is the one judged
