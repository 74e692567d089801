import numpy as np
import pytest

from declutter.perception.depth_noise import add_depth_noise
from declutter.perception.inputs import ImageError, check_rgbd, downsample_rgbd
from declutter.simulation.camera import CameraConfig, depth_to_points, look_at


def test_bad_images_are_named():
    rgb, depth = np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32)
    with pytest.raises(ImageError, match="rgb must be"):
        check_rgbd(rgb[..., :2], depth)
    with pytest.raises(ImageError, match="uint8"):
        check_rgbd(rgb.astype(np.float32), depth)
    with pytest.raises(ImageError, match="depth must be"):
        check_rgbd(rgb, depth[:10])
    with pytest.raises(ImageError, match="float"):
        check_rgbd(rgb, depth.astype(np.uint16))
    bad = depth.copy()
    bad[0, :3] = [np.nan, 0.0, -1.0]
    _, clean = check_rgbd(rgb, bad)
    assert (clean[0, :3] == 0).all() and (clean[1] == 1).all()  # missing readings become 0


def test_downsampled_intrinsics_back_project_the_same_points():
    cam = CameraConfig()
    ext = look_at(cam.position, cam.target, cam.up)
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.6, 1.2, size=(480, 640)).astype(np.float32)
    rgb = np.zeros((480, 640, 3), np.uint8)
    _, small, k = downsample_rgbd(rgb, depth, cam.intrinsics, 2)
    full = depth_to_points(depth, cam.intrinsics, ext)[::2, ::2]
    assert np.allclose(depth_to_points(small, k, ext), full, atol=1e-5)


def test_depth_noise_is_seeded_and_drops_edges():
    depth = np.full((120, 160), 0.9, np.float32)
    depth[40:80, 40:80] = 0.8
    a = add_depth_noise(depth, np.random.default_rng(3))
    b = add_depth_noise(depth, np.random.default_rng(3))
    assert np.array_equal(a, b)
    assert (a[39:41, 40:80] == 0).mean() > 0.2  # the step edge loses readings
    valid = a[5:30, 5:150] > 0
    assert abs(float(a[5:30, 5:150][valid].mean()) - 0.9) < 0.003  # unbiased on flat ground
    assert len(np.unique(a[valid.nonzero()[0] + 5, valid.nonzero()[1] + 5])) > 1  # quantised jitter
    with pytest.raises(ValueError, match="depth must be"):
        add_depth_noise(depth[None], np.random.default_rng(0))


def test_instances_off_the_workspace_are_dropped_and_the_rest_renumbered():
    from declutter.perception.inputs import split_by_workspace

    cam = CameraConfig()
    ext = look_at(cam.position, cam.target, cam.up)
    depth = np.full((480, 640), 0.9, np.float32)
    depth[:, :40] = 0.0  # no readings: an instance seen only there is dropped too
    labels = np.full((480, 640), -1, np.int32)
    labels[200:230, 300:340] = 4  # image centre: on the workspace
    labels[0:20, 600:640] = 2  # image corner: off it
    labels[300:320, 0:30] = 7  # no valid reading
    labels[260:280, 360:380] = 9
    bounds = np.array([[0.244, 0.756], [-0.256, 0.256]])
    points = depth_to_points(depth, cam.intrinsics, ext)
    inside = {
        i: bool(
            bounds[0, 0] - 0.02 <= np.median(points[..., 0][labels == i]) <= bounds[0, 1] + 0.02
            and bounds[1, 0] - 0.02 <= np.median(points[..., 1][labels == i]) <= bounds[1, 1] + 0.02
        )
        for i in (2, 4, 9)
    }
    assert inside == {2: False, 4: True, 9: True}
    out = split_by_workspace(labels, depth, cam.intrinsics, ext, bounds)[0]
    assert out.dtype == np.int32
    assert (out[labels == 4] == 0).all() and (out[labels == 9] == 1).all()  # in id order
    assert (out[(labels == 2) | (labels == 7) | (labels == -1)] == -1).all()


def test_instances_grow_into_raised_rim_pixels_but_not_across_the_table():
    from declutter.perception.learned import grow_into_raised_pixels
    from declutter.simulation.camera import world_ray_planes

    cam = CameraConfig()
    ext = look_at(cam.position, cam.target, cam.up)
    rays = world_ray_planes((480, 640), cam.intrinsics, ext)
    height = np.zeros((480, 640))
    height[195:246, 295:341] = 0.03  # an object's top and its rim
    height[195:246, 343:346] = 0.03  # a neighbour 2 px away across bare table
    height[100:111, 100:111] = 0.03  # an object nobody labelled, far away
    depth = ((height.reshape(-1) - ext[2, 3]) / rays[2]).reshape(480, 640).astype(np.float32)
    labels = np.full((480, 640), -1, np.int32)
    labels[200:241, 300:336] = 0  # the instance as predicted: its rim missing
    grown = grow_into_raised_pixels(labels, depth, cam.intrinsics, ext, px=3)
    assert (grown[197:244, 297:339] == 0).all()  # 3 px of rim joined
    assert (grown[195, 295:341] == -1).all() and (grown[195:246, 340] == -1).all()  # 4-5 px out: not
    assert (grown[195:246, 343:346] == -1).all()  # across the table: not
    assert (grown[100:111, 100:111] == -1).all()
    assert (labels[197, 300] == -1) and grown.dtype == labels.dtype  # the input is not changed
    assert np.array_equal(grow_into_raised_pixels(labels, depth, cam.intrinsics, ext, px=0), labels)


def test_strays_are_objects_off_the_workspace_within_reach_not_the_bin_its_walls_or_the_robot(world):
    from declutter.perception.inputs import split_by_workspace
    from declutter.simulation.objects import resolve_objects

    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    on = world.add_object(model, 0.5, 0.0, 0.0)
    off = world.add_object(model, 0.5, -0.34, 0.0)  # off the workspace, in reach
    binned = world.add_object(model, *world.cfg.bin.center, 0.0)  # in the bin
    far = world.add_object(model, 0.86, -0.2, 0.0)  # on the table, out of reach
    world.settle()
    image = world.render()
    seg = image.segmentation
    assert all((seg == b).sum() > 1000 for b in (on, off, binned, far, world.robot.body))  # all in view
    # The bin's walls read as objects too (as the learned segmenter may see them): they are no strays.
    walls = list(world.bin_bodies)
    labels = np.where(np.isin(seg, [on, off, binned, far, world.robot.body, *walls]), seg, -1).astype(np.int32)
    kept, strays = split_by_workspace(
        labels, image.depth, image.intrinsics, image.extrinsics, world.cfg.workspace.bounds
    )
    assert set(np.unique(seg[kept == 0])) == {on} and kept.max() == 0
    assert set(np.unique(seg[strays == 0])) == {off} and strays.max() == 0  # not the bin, its walls, robot or far box


def test_top_split_judges_an_object_past_the_edge_by_its_top_surface(world):
    """A box just past the workspace's corner, as the Rubik's cube of rot-clutter-sel episode 65:
    its median camera point lies within the 2 cm margin, its top surface beyond the 5 mm one."""
    from declutter.perception.inputs import split_by_workspace
    from declutter.simulation.objects import resolve_objects

    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    inside = world.add_object(model, 0.5, 0.0, 0.0)
    past = world.add_object(model, 0.225, -0.27, 0.0)  # its centre 1.9 cm / 1.4 cm past the edges
    # On the far edge, its top past the 5 mm margin but beyond the strays' reach (x <= 0.74 m),
    # as the plum of rot episode 86: kept, as the 2 cm rule keeps it.
    far = world.add_object(model, 0.757, 0.0, 0.0)
    world.settle()
    image = world.render()
    seg = image.segmentation
    labels = np.where(np.isin(seg, [inside, past, far]), seg, -1).astype(np.int32)
    bounds = world.cfg.workspace.bounds
    args = (labels, image.depth, image.intrinsics, image.extrinsics, bounds)
    kept, strays = split_by_workspace(*args)
    assert set(np.unique(seg[kept >= 0])) == {inside, past, far} and strays.max() == -1
    kept, strays = split_by_workspace(*args, top_split=True)
    assert set(np.unique(seg[kept >= 0])) == {inside, far} and set(np.unique(seg[strays >= 0])) == {past}


def test_downsampled_colour_is_the_truncated_block_mean():
    rng = np.random.default_rng(1)
    for factor in (2, 3, 4):
        rgb = rng.integers(0, 256, size=(48, 72, 3), dtype=np.uint8)
        small, _, _ = downsample_rgbd(rgb, np.ones((48, 72), np.float32), np.eye(3), factor)
        blocks = rgb.reshape(48 // factor, factor, 72 // factor, factor, 3)
        assert np.array_equal(small, blocks.mean(axis=(1, 3)).astype(np.uint8))
