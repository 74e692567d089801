import math

import numpy as np
import pytest

from declutter.agents.oracle.grasp_planner import plan_grasps
from declutter.simulation.objects import ObjectSetError, resolve_objects
from declutter.simulation.primitives import Primitives


def test_object_sets_are_disjoint_and_symmetries_known():
    train, test = resolve_objects("train"), resolve_objects("test")
    assert train and test
    assert not {m.name for m in train} & {m.name for m in test}
    assert {m.symmetry for m in train + test} <= {"none", "2-fold", "4-fold", "continuous"}


def test_bad_object_folders(tmp_path):
    with pytest.raises(ObjectSetError, match="does not exist"):
        resolve_objects(tmp_path / "missing")
    with pytest.raises(ObjectSetError, match="no valid object URDF"):
        resolve_objects(tmp_path)


def test_heightmap_of_a_known_box(world):
    """A 6 cm cube at a known spot reads 6 cm high there and 0 on empty table."""
    half = 0.03
    world._box([half] * 3, [0.5, 0.0, half], [1, 0, 0, 1])
    _, height = world.heightmap(world.render())
    r, c = world.cfg.workspace.to_pixel(0.5, 0.0)
    assert height[r - 5 : r + 5, c - 5 : c + 5].mean() == pytest.approx(0.06, abs=0.003)
    r2, c2 = world.cfg.workspace.to_pixel(0.35, -0.15)
    assert height[r2, c2] == pytest.approx(0.0, abs=0.003)


def test_cells_hidden_from_the_camera_read_as_table_or_as_unseen(world):
    from declutter.simulation.heightmap import project_heightmap

    world._box([0.03, 0.03, 0.15], [0.5, 0.0, 0.15], [1, 0, 0, 1])  # a 30 cm pillar casts a shadow
    img = world.render()
    args = (img.rgb, img.depth, img.intrinsics, img.extrinsics, world.cfg.workspace)
    _, table = project_heightmap(*args)
    _, unseen = project_heightmap(*args, unseen_height=np.nan)
    hidden = np.isnan(unseen)
    assert hidden.sum() > 500 and np.all(table[hidden] == 0.0)
    assert np.array_equal(table[~hidden], unseen[~hidden])


def test_label_map_puts_each_object_where_it_is(world):
    from declutter.simulation.heightmap import project_label_map

    model = next(m for m in resolve_objects("test") if m.name == "061_foam_brick")
    a = world.add_object(model, 0.45, -0.1, 0.0)
    b = world.add_object(model, 0.6, 0.12, 0.5)
    world.settle()
    img = world.render()
    labels = project_label_map(img.segmentation, img.depth, img.intrinsics, img.extrinsics, world.cfg.workspace)
    for body, (x, y) in ((a, (0.45, -0.1)), (b, (0.6, 0.12))):
        r, c = world.cfg.workspace.to_pixel(x, y)
        assert (labels[r - 3 : r + 4, c - 3 : c + 4] == body).all()
    r, c = world.cfg.workspace.to_pixel(0.3, 0.2)
    assert labels[r, c] == world.table  # bare table shows the table's id, not an object's
    with pytest.raises(ValueError, match="differ in shape"):
        project_label_map(img.segmentation[:10], img.depth, img.intrinsics, img.extrinsics, world.cfg.workspace)


def test_one_physical_grasp_and_place(world):
    model = next(m for m in resolve_objects("test") if m.name == "061_foam_brick")
    body = world.add_object(model, 0.5, -0.05, 0.3)
    world.settle()
    prim = Primitives(world)
    pos, _ = world.pose(body)
    g = plan_grasps(world.surface_points(body), np.zeros((0, 3)), pos[:2])[0]
    result = prim.grasp(g.x, g.y, g.yaw, g.z)
    assert result.success and prim.holding()
    assert world.pose(body)[0][2] > model.origin_height + 0.1  # lifted by the fingers
    gpos, gyaw = world.robot.grasp_target_pose()
    place = prim.place(gpos[0] + 0.1, gpos[1] + 0.1, gyaw)
    world.settle()
    assert place.success and not prim.holding()
    after = world.planar_pose(body)
    # The coupled fingers hold it rigidly: it lands where the gripper took it, to millimetres.
    assert math.hypot(after.x - (pos[0] + 0.1), after.y - (pos[1] + 0.1)) < 0.005


def test_place_in_bin_lands_in_the_tray(world):
    model = next(m for m in resolve_objects("test") if m.name == "056_tennis_ball")
    body = world.add_object(model, 0.45, 0.05, 0.0)
    world.settle()
    prim = Primitives(world)
    pos, _ = world.pose(body)
    g = plan_grasps(world.surface_points(body), np.zeros((0, 3)), pos[:2])[0]
    assert prim.grasp(g.x, g.y, g.yaw, g.z).success
    result = prim.place_in_bin()
    world.settle()
    assert result.success and world.in_bin(body) and not prim.holding()


def test_an_object_through_the_table_ends_the_episode_but_one_off_its_edge_does_not(world):
    from declutter.simulation.world import PhysicsBlowUp

    world.reset_scene()
    model = resolve_objects("test")[0]
    (hx, _, _), (cx, cy) = world.cfg.table_half_extents, world.cfg.table_center
    off_edge = world.add_object(model, cx + hx + 0.05, cy, 0.0)
    world.p.resetBasePositionAndOrientation(off_edge, [cx + hx + 0.05, cy, -0.3], [0, 0, 0, 1])
    for _ in range(96):
        world.step()  # falling beside the table: no blow-up
    through = world.add_object(model, 0.5, 0.0, 0.0)
    world.p.resetBasePositionAndOrientation(through, [0.5, 0.0, -0.2], [0, 0, 0, 1])
    with pytest.raises(PhysicsBlowUp, match="through the table"):
        for _ in range(96):
            world.step()
