"""Top-down object crops: the instance's cells of the colour/height heightmap, centred on it.

Top-down crops are metric (2 mm cells), so an object looks the same size wherever it lies and
a planar rotation is an image rotation; everything outside the instance is zeroed, so the
neighbours (which differ between current and goal scenes) do not leak into the descriptor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap


@dataclass
class TopDownScene:
    colour: np.ndarray  # (N, N, 3) uint8
    height: np.ndarray  # (N, N) float32 metres
    labels: np.ndarray  # (N, N) int32 instance ids, -1 none

    @property
    def ids(self) -> list[int]:
        return [int(i) for i in np.unique(self.labels) if i >= 0]

    def centroid(self, i: int) -> np.ndarray:
        return np.argwhere(self.labels == i).mean(axis=0)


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
        out = out.reshape(5, size // stride, stride, size // stride, stride).mean(axis=(2, 4))
    return out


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
