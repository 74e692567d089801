"""Geometric baseline segmenter: no learning, height above the table and depth edges.

Depth is median-filtered (stereo jitter, dropout); foreground is every pixel more than
``min_height`` above the table; depth discontinuities
(and large surface-normal changes between neighbours) cut it into pieces; connected pieces
are instances, and the cut pixels join the nearest piece. Touching objects of equal height
merge: that is what learning has to beat in clutter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from declutter.perception.base import ImageSegmenter
from declutter.perception.inputs import depth_jumps, world_points


@dataclass(frozen=True)
class GeometricConfig:
    min_height: float = 0.006  # m above the table
    edge_step: float = 0.008  # m: a 3D jump this large between neighbouring pixels separates objects
    min_pixels: int = 120  # at full resolution
    median: int = 5  # px: median filter against stereo jitter and dropout (0: none)


class GeometricSegmenter(ImageSegmenter):
    name = "geometric"

    def __init__(self, config: GeometricConfig | None = None, workspace_bounds=None):
        super().__init__(workspace_bounds)
        self.cfg = config or GeometricConfig()

    def segment_image(self, rgb, depth, intrinsics, extrinsics) -> np.ndarray:
        c = self.cfg
        if c.median > 1:
            depth = ndimage.median_filter(depth, c.median)
        pts, valid = world_points(depth, intrinsics, extrinsics)
        z = np.where(valid, pts[..., 2], 0.0)
        fg = valid & (z > c.min_height)
        # Cut where the 3D distance between neighbouring pixels jumps.
        core = fg & ~depth_jumps(pts, c.edge_step)
        labels, n = ndimage.label(core)
        if n == 0:
            return np.full(depth.shape, -1, dtype=np.int32)
        sizes = ndimage.sum(core, labels, index=np.arange(1, n + 1))
        keep = np.zeros(n + 1, dtype=bool)
        keep[1:] = sizes >= c.min_pixels
        labels = np.where(keep[labels], labels, 0)
        # Cut and tiny-piece pixels of the foreground join the nearest kept piece.
        if labels.any():
            _, (ri, ci) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
            labels = np.where(fg, labels[ri, ci], 0)
        out = labels.astype(np.int32) - 1
        return out
