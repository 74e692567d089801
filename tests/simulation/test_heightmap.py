"""The top-down projection against a plain point-by-point reference, on depth with holes."""

import numpy as np

from declutter.simulation import heightmap
from declutter.simulation.camera import CameraConfig, depth_to_points, look_at


def _camera():
    cam = CameraConfig()
    return cam.intrinsics, look_at(cam.position, cam.target, cam.up)


def _depth(rng):
    k, ext = _camera()
    depth = rng.uniform(0.75, 1.05, size=(480, 640)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.05] = np.nan
    depth[rng.random(depth.shape) < 0.05] = 0.0
    depth[rng.random(depth.shape) < 0.01] = np.inf
    return depth, k, ext


def _reference_project(depth, k, ext, ws):
    """Every pixel back-projected, the finite in-workspace ones kept, lowest first."""
    points = depth_to_points(depth, k, ext).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(points).all(axis=1) & (depth.reshape(-1) > 0)
        b = ws.bounds
        rows = np.floor((points[:, 0] - b[0, 0]) / ws.pixel_size)
        cols = np.floor((points[:, 1] - b[1, 0]) / ws.pixel_size)
        n = ws.shape[0]
        valid &= (rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)
    index = np.nonzero(valid)[0]
    index = index[np.argsort(points[index, 2], kind="stable")]
    return rows[index].astype(np.int64), cols[index].astype(np.int64), points[index, 2], index


def test_projection_equals_the_point_by_point_reference_on_depth_with_holes():
    depth, k, ext = _depth(np.random.default_rng(0))
    ws = heightmap.WorkspaceConfig()
    ours, ref = heightmap._project(depth, k, ext, ws), _reference_project(depth, k, ext, ws)
    assert len(ref[0]) > 1000
    for a, b in zip(ours, ref):
        assert a.dtype == b.dtype and np.array_equal(a, b)


def test_depth_to_points_of_chosen_pixels_equals_those_of_the_whole_image():
    depth, k, ext = _depth(np.random.default_rng(1))
    pixels = np.array([0, 5, 640 * 240 + 320, 480 * 640 - 1])
    full = depth_to_points(depth, k, ext).reshape(-1, 3)[pixels]
    assert np.array_equal(depth_to_points(depth, k, ext, pixels=pixels), full, equal_nan=True)


def test_unseen_cells_take_the_highest_neighbour_and_its_layers():
    height = np.full((4, 5), np.nan, dtype=np.float32)
    height[1, 1], height[1, 3], height[3, 4] = 0.02, 0.05, 0.01
    labels = np.full((4, 5), -1, dtype=np.int32)
    labels[1, 1], labels[1, 3], labels[3, 4] = 7, 9, 4
    heightmap._fill_from_highest_neighbour(height, [labels], iterations=1)
    assert height[1, 2] == np.float32(0.05) and labels[1, 2] == 9  # between the two: the higher
    assert height[0, 0] == np.float32(0.02) and labels[0, 0] == 7
    assert height[3, 3] == np.float32(0.01) and labels[3, 3] == 4  # nothing higher within reach
    assert np.isnan(height[3, 0]) and labels[3, 0] == -1  # no seen neighbour yet
    assert height[1, 1] == np.float32(0.02) and labels[1, 1] == 7  # seen cells never change
