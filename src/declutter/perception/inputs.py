"""Checks and network inputs for RGB-D images, shared by every segmenter.

Bad images are refused here with an error that names the problem, before any library sees them.
"""

from __future__ import annotations

import numpy as np

from declutter.perception.base import pixels_by_instance
from declutter.simulation.camera import depth_to_points
from declutter.simulation.world import BinConfig

MAX_DEPTH = 3.0  # m: readings beyond this (or non-finite, or <= 0) count as missing


class ImageError(ValueError):
    """An RGB-D image a segmenter cannot use (shape, dtype, values)."""


def check_rgbd(rgb: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validated (uint8 rgb, float32 depth with missing readings as 0)."""
    if not isinstance(rgb, np.ndarray) or not isinstance(depth, np.ndarray):
        raise ImageError("rgb and depth must be numpy arrays")
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ImageError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ImageError(f"rgb must be uint8, got {rgb.dtype}")
    if depth.ndim != 2 or depth.shape != rgb.shape[:2]:
        raise ImageError(f"depth must be (H, W) = {rgb.shape[:2]}, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.floating):
        raise ImageError(f"depth must be float metres, got {depth.dtype}")
    if rgb.shape[0] % 2 or rgb.shape[1] % 2:
        raise ImageError(f"image sides must be even, got {rgb.shape[:2]}")
    depth = np.where(np.isfinite(depth) & (depth > 0) & (depth < MAX_DEPTH), depth, 0.0).astype(np.float32)
    return rgb, depth


def world_points(depth: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (H, W, 3) of every pixel and the valid-reading mask."""
    valid = depth > 0
    pts = depth_to_points(np.where(valid, depth, 1.0), intrinsics, extrinsics)
    return pts, valid


def depth_jumps(pts: np.ndarray, step: float, valid: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: pixels whose 3D point (``pts``, (H, W, 3)) lies more than ``step`` metres from
    a 4-neighbour's, where objects part. With ``valid``, only pairs of two valid readings count."""
    cut = np.zeros(pts.shape[:2], dtype=bool)
    for axis in (0, 1):
        jump = np.linalg.norm(np.diff(pts, axis=axis), axis=-1) > step
        if valid is not None:
            jump &= valid[1:, :] & valid[:-1, :] if axis == 0 else valid[:, 1:] & valid[:, :-1]
        if axis == 0:
            cut[1:, :] |= jump
            cut[:-1, :] |= jump
        else:
            cut[:, 1:] |= jump
            cut[:, :-1] |= jump
    return cut


def downsample_rgbd(
    rgb: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, factor: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour averaged over factor x factor blocks, depth subsampled (no mixing across edges),
    and the intrinsics of the subsampled grid (pixel (i, j) is full-resolution pixel
    (factor*i, factor*j))."""
    if factor == 1:
        return rgb, depth, intrinsics
    h, w = depth.shape
    # The block mean, truncated, from an integer sum of the factor x factor shifted views: the
    # same bytes as ``mean(axis=(1, 3)).astype(np.uint8)``, ten times faster (6 ms, not 60).
    blocks = rgb.reshape(h // factor, factor, w // factor, factor, 3)
    total = sum(blocks[:, i, :, j].astype(np.uint32) for i in range(factor) for j in range(factor))
    small = (total // (factor * factor)).astype(np.uint8)
    k = np.array(intrinsics, dtype=float, copy=True)
    k[0, 0] /= factor
    k[1, 1] /= factor
    k[0, 2] = 0.5 + (k[0, 2] - 0.5) / factor
    k[1, 2] = 0.5 + (k[1, 2] - 0.5) / factor
    return small, depth[::factor, ::factor], k


def network_input(rgb: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, extrinsics: np.ndarray) -> np.ndarray:
    """(5, H, W) float32 from an RGB-D image at network resolution: RGB in [-0.5, 0.5], height
    above the table in decimetres (0 where unknown), and the valid-reading flag. Height makes
    the input independent of where the camera stands."""
    pts, valid = world_points(depth, intrinsics, extrinsics)
    height = np.where(valid, np.clip(pts[..., 2], -0.05, 0.5), 0.0) * 10.0
    colour = rgb.astype(np.float32).transpose(2, 0, 1) / 255.0 - 0.5
    return np.concatenate([colour, height[None], valid[None].astype(np.float32)], axis=0).astype(np.float32)


# Where an object knocked off the workspace can still be picked up from (x, y ranges, m): the
# Panda's top-down reach on the table, measured with ``Panda.reachable`` on a 5 cm grid, less
# the bin (its box and 1 cm around it: its walls are no stray). A median point higher than
# STRAY_MAX_Z is no object on the table (the arm reaching over it).
STRAY_REACH = np.array(((0.16, 0.74), (-0.42, 0.42)))
STRAY_BIN = BinConfig().outer_bounds + np.array([-0.01, 0.01])
STRAY_MAX_Z = 0.20
STRAY_MIN_PIXELS = 150
# ``top_split``: an instance lies where its top surface does, the median of its points at least
# TOP_SHARE of its 95th-percentile height up, with a margin of TOP_MARGIN (depth noise); side faces
# the camera sees do not pull it there. Goal objects stand at least 2.5 cm inside the workspace.
TOP_SHARE = 0.8
TOP_MARGIN = 0.005


def _within(bounds: np.ndarray, x: float, y: float, margin: float) -> bool:
    return bounds[0, 0] - margin <= x <= bounds[0, 1] + margin and bounds[1, 0] - margin <= y <= bounds[1, 1] + margin


def within_stray_reach(x: float, y: float) -> bool:
    """Whether (x, y) on the table lies within ``STRAY_REACH``, the arm's top-down reach."""
    return bool(_within(STRAY_REACH, x, y, 0.0))


def _stray_within_reach(x: float, y: float, pts: np.ndarray, n_pixels: int) -> bool:
    """Whether an instance off the workspace, its median at (x, y), is a stray to bring back:
    on the table within ``STRAY_REACH``, not in the bin, not the arm reaching over it."""
    return bool(
        within_stray_reach(x, y)
        and not _within(STRAY_BIN, x, y, 0.0)
        and 0.0 < np.median(pts[:, 2]) < STRAY_MAX_Z
        and n_pixels >= STRAY_MIN_PIXELS
    )


def split_by_workspace(
    labels: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    bounds: np.ndarray,
    margin: float = 0.02,
    top_split: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """(on the workspace, strays): instances whose median point lies on the workspace (widened by
    ``margin``: the camera sees an object's near side, so a goal object at the edge may have
    its median just beyond it), renumbered 0..n-1 in order of appearance; and, numbered the
    same way, those off it that lie on the table within the arm's reach (``STRAY_REACH``), not
    in the bin and not on the robot.

    ``top_split``: judged by the median of the top surface's points instead, widened by
    ``TOP_MARGIN`` only, where that makes it a stray within reach (otherwise the 2 cm rule
    stands). The 2 cm margin kept a Rubik's cube knocked 3.5 cm past the workspace's corner
    on it; its heightmap showed 6 of its cells, no part could act on it, and as no stray it
    was never binned (rot-clutter-sel episode 65, session 38)."""
    remap = np.full(int(labels.max(initial=-1)) + 2, -1, dtype=np.int32)  # label + 1 -> new id
    stray = remap.copy()
    k = m = 0
    for i, pixels in pixels_by_instance(np.where(depth > 0, labels, -1)).items():
        pts = depth_to_points(depth, intrinsics, extrinsics, pixels=pixels)  # its readings only
        x, y = np.median(pts[:, 0]), np.median(pts[:, 1])
        on = _within(bounds, x, y, margin)
        is_stray = None  # decided once, where needed
        if top_split:
            top = pts[pts[:, 2] >= TOP_SHARE * np.percentile(pts[:, 2], 95)]
            if len(top):
                x, y = np.median(top[:, 0]), np.median(top[:, 1])
            # What the 2 cm rule keeps stays on the workspace unless it is a stray within reach:
            # a plum that rolled off its goal to x = 0.76 m, past the strays' reach, was
            # neither, and the episode ended with it left there (rot episode 86, session 39).
            if not _within(bounds, x, y, TOP_MARGIN):
                is_stray = _stray_within_reach(x, y, pts, len(pixels))
                on = on and not is_stray
            else:
                on = True
        if on:
            remap[i + 1] = k
            k += 1
        elif is_stray if is_stray is not None else _stray_within_reach(x, y, pts, len(pixels)):
            stray[i + 1] = m
            m += 1
    index = np.maximum(labels, -1) + 1  # any negative label is background
    return remap[index], stray[index]
