"""Top-down object crops: the instance's cells of the colour/height heightmap, centred on it.

Top-down crops are metric (2 mm cells), so an object looks the same size wherever it lies and
a planar rotation is an image rotation; everything outside the instance is zeroed, so the
neighbours (which differ between current and goal scenes) do not leak into the descriptor.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from declutter.perception.base import pixels_by_instance
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap


@dataclass
class TopDownScene:
    """One view's top-down maps. ``labels`` must not change once ``cells`` has been read."""

    colour: np.ndarray  # (N, N, 3) uint8
    height: np.ndarray  # (N, N) float32 metres
    labels: np.ndarray  # (N, N) int32 instance ids, -1 none

    @cached_property
    def cells(self) -> dict[int, np.ndarray]:
        """(n, 2) int64 cells of every instance, in row-major order as ``np.argwhere`` lists
        them, from one sort: one matching reads each instance's cells several times."""
        shape = self.labels.shape
        return {
            i: np.stack(np.unravel_index(px, shape), axis=1).astype(np.int64)
            for i, px in pixels_by_instance(self.labels).items()
        }

    def instance_cells(self, i: int) -> np.ndarray:
        return self.cells.get(int(i), np.zeros((0, 2), dtype=np.int64))

    @property
    def ids(self) -> list[int]:
        return list(self.cells)

    @cached_property
    def features(self) -> np.ndarray:
        """(N, N, 4) float64 colour in [0, 1] and height in decimetres, as template matching
        compares them."""
        return np.concatenate([self.colour / 255.0, self.height[..., None] * 10.0], axis=-1)

    def centroid(self, i: int) -> np.ndarray:
        return self.instance_cells(i).mean(axis=0)


def top_down(rgb, depth, labels, intrinsics, extrinsics, ws: WorkspaceConfig | None = None) -> TopDownScene:
    ws = ws or WorkspaceConfig()
    return TopDownScene(*project_heightmap(rgb, depth, intrinsics, extrinsics, ws, labels=labels))


def object_crop(scene: TopDownScene, i: int, size: int, stride: int) -> np.ndarray:
    """(5, size/stride, size/stride) float32: masked RGB in [0, 1], height in dm, the mask."""
    centre = np.round(scene.centroid(i)).astype(int)
    half = size // 2
    n = scene.labels.shape[0]
    out = np.zeros((5, size, size), dtype=np.float32)
    r0, c0 = centre - half
    rs, cs = slice(max(0, r0), min(n, r0 + size)), slice(max(0, c0), min(n, c0 + size))
    dst = (slice(rs.start - r0, rs.stop - r0), slice(cs.start - c0, cs.stop - c0))
    mask = scene.labels[rs, cs] == i
    out[0:3][(slice(None),) + dst] = scene.colour[rs, cs].transpose(2, 0, 1) / 255.0 * mask
    out[3][dst] = scene.height[rs, cs] * 10.0 * mask
    out[4][dst] = mask
    if stride > 1:
        out = _mean_pool(out, stride)
    return out


def _mean_pool(x: np.ndarray, stride: int) -> np.ndarray:
    """(C, H/stride, W/stride) block means, summed as ``mean(axis=(2, 4))`` of the blocked array
    sums them (each block row, then the rows): the same floats, a tenth of the time."""
    c, h, w = x.shape
    blocks = x.reshape(c, h // stride, stride, w // stride, stride)
    total = None
    for dr in range(stride):
        row = blocks[:, :, dr, :, 0].copy()
        for dc in range(1, stride):
            row += blocks[:, :, dr, :, dc]
        total = row if total is None else total + row
    total /= stride * stride
    return total


def rotate_crop(crop: np.ndarray, angle: float) -> np.ndarray:
    """The crop turned by ``angle`` radians about its centre (as the object turning by that
    planar yaw: rows are world x, columns world y), nearest neighbour."""
    _, h, w = crop.shape
    c, s = np.cos(angle), np.sin(angle)
    rr, cc = np.mgrid[0:h, 0:w].astype(np.float32)
    r0, c0 = (h - 1) / 2, (w - 1) / 2
    # Inverse map: the output pixel p shows the input at R(-angle) p.
    src_r = c * (rr - r0) + s * (cc - c0) + r0
    src_c = -s * (rr - r0) + c * (cc - c0) + c0
    ri, ci = np.round(src_r).astype(int), np.round(src_c).astype(int)
    ok = (ri >= 0) & (ri < h) & (ci >= 0) & (ci < w)
    out = np.zeros_like(crop)
    out[:, ok] = crop[:, ri[ok], ci[ok]]
    return out
