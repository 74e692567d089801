import numpy as np
import pytest

from declutter.graphs.scene_graph import NON_TARGET, ROBOT, GraphConfig, Instances, SceneGraphBuilder, scene_graph
from declutter.simulation.heightmap import WorkspaceConfig

WS = WorkspaceConfig()


def _box(label_map, x, y, half, label):
    r0, c0 = WS.to_pixel(x - half, y - half)
    r1, c1 = WS.to_pixel(x + half, y + half)
    label_map[r0:r1, c0:c1] = label


def _scene(*boxes):
    lm = np.full(WS.shape, -1, dtype=np.int32)
    for b in boxes:
        _box(lm, *b)
    return lm


def test_object_between_robot_and_target_blocks_the_direct_path():
    # Robot at (0, 0); object 2 sits on the straight line from the robot to object 1.
    lm = _scene((0.6, 0.0, 0.02, 1), (0.4, 0.0, 0.02, 2))
    g = scene_graph(lm, {1: "A"}, WS)
    assert g.labels[0] == ROBOT and set(g.labels[1:]) == {"A", NON_TARGET}
    v1, v2 = g.ids.index(1), g.ids.index(2)
    assert not g.adjacency[0, v1]  # blocked by 2
    assert g.adjacency[0, v2] and g.adjacency[v1, v2]  # reached through 2
    assert g.accessible() == {1, 2}


def test_removing_the_blocker_opens_the_path():
    lm = _scene((0.6, 0.0, 0.02, 1), (0.4, 0.0, 0.02, 2))
    b = SceneGraphBuilder(Instances.from_label_map(lm, WS), {}, GraphConfig())
    g = b.graph(removed=2)
    assert g.ids == [-1, 1] and g.adjacency[0, 1]
    with pytest.raises(ValueError, match="not in this scene"):
        b.graph(removed=99)


def test_enclosed_object_is_reached_only_through_its_ring():
    # Object 1 ringed by four others: every corridor from it passes a ring member, except the
    # corridors to the ring members themselves.
    offsets = [(0.07, 0), (-0.07, 0), (0, 0.07), (0, -0.07)]
    ring = [(0.5 + dx, dy, 0.025, k) for k, (dx, dy) in enumerate(offsets, 2)]
    lm = _scene((0.5, 0.0, 0.02, 1), *ring)
    g = scene_graph(lm, {}, WS)
    v1 = g.ids.index(1)
    assert not g.adjacency[0, v1]
    assert {g.ids[v] for v in np.nonzero(g.adjacency[v1])[0]} <= {2, 3, 4, 5}


def test_objects_behind_a_tight_wall_are_unreachable():
    # Touching objects across the robot's side: no corridor the open gripper fits through.
    wall = [(0.3, y, 0.026, k) for k, y in enumerate(np.arange(-0.25, 0.26, 0.05), 10)]
    lm = _scene((0.6, 0.0, 0.02, 1), (0.65, 0.1, 0.02, 2), *wall)
    g = scene_graph(lm, {}, WS)
    assert 1 not in g.accessible() and 2 not in g.accessible()
    v1, v2 = g.ids.index(1), g.ids.index(2)
    assert not g.adjacency[v1].any() and not g.adjacency[v2].any()  # free corridors, but never reached
    # Spread the wall out and everything is reachable.
    sparse = [(0.3, y, 0.026, k) for k, y in enumerate(np.arange(-0.24, 0.25, 0.16), 10)]
    g = scene_graph(_scene((0.6, 0.0, 0.02, 1), (0.65, 0.1, 0.02, 2), *sparse), {}, WS)
    assert g.accessible() == set(g.ids[1:])


def test_position_graph_joins_close_objects_and_the_robot_to_all():
    lm = _scene((0.5, 0.0, 0.02, 1), (0.5, 0.05, 0.02, 2), (0.35, -0.2, 0.02, 3))
    g = scene_graph(lm, {}, WS, GraphConfig(kind="position"))
    i1, i2, i3 = (g.ids.index(k) for k in (1, 2, 3))
    assert g.adjacency[i1, i2] and not g.adjacency[i1, i3]
    assert g.adjacency[0, 1:].all()


def test_empty_scene_and_crumbs():
    lm = _scene((0.5, 0.0, 0.002, 7))  # a few pixels: below min_pixels
    g = scene_graph(lm, {}, WS)
    assert g.ids == [-1] and g.adjacency.shape == (1, 1)
    with pytest.raises(ValueError, match="heightmap grid"):
        scene_graph(np.zeros((10, 10), np.int32), {}, WS)
    with pytest.raises(ValueError, match="unknown graph kind"):
        GraphConfig(kind="nearest")
