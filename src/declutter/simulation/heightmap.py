"""Orthographic top-down colour and height maps projected from one RGB-D frame.

Why: the learned push/grasp/place policies act on pixels of a fixed metric grid, as in VPG
and Ravens. Cells the camera cannot see (shadowed behind tall objects) are filled from the
highest visible neighbour so that hidden space is never mistaken for free table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from declutter.simulation.camera import depth_to_points


@dataclass(frozen=True)
class WorkspaceConfig:
    """The square the objects live in, in world metres; the table surface is z = 0."""

    center: tuple[float, float] = (0.5, 0.0)
    size: float = 0.512
    pixel_size: float = 0.002  # 256 x 256 cells

    @property
    def bounds(self) -> np.ndarray:
        h = self.size / 2
        return np.array([[self.center[0] - h, self.center[0] + h], [self.center[1] - h, self.center[1] + h]])

    @property
    def shape(self) -> tuple[int, int]:
        n = int(round(self.size / self.pixel_size))
        return n, n

    def to_pixel(self, x: float, y: float) -> tuple[int, int]:
        """World (x, y) to heightmap (row, col): rows run along +x, columns along +y."""
        b = self.bounds
        return int((x - b[0, 0]) / self.pixel_size), int((y - b[1, 0]) / self.pixel_size)

    def to_world(self, row: float, col: float) -> tuple[float, float]:
        b = self.bounds
        return b[0, 0] + (row + 0.5) * self.pixel_size, b[1, 0] + (col + 0.5) * self.pixel_size

    def mask_xy(self, mask: np.ndarray) -> np.ndarray:
        """(N, 2) world (x, y) of the centres of a heightmap mask's cells."""
        return np.stack(self.to_world(*np.nonzero(mask)), axis=1).reshape(-1, 2)


def _project(depth, intrinsics, extrinsics, workspace: WorkspaceConfig):
    """Cells (rows, cols), heights and source-pixel indices of the visible points, lowest first."""
    points = depth_to_points(depth, intrinsics, extrinsics).reshape(-1, 3)
    valid = np.isfinite(points).all(axis=1) & (depth.reshape(-1) > 0)
    b = workspace.bounds
    rows = np.floor((points[:, 0] - b[0, 0]) / workspace.pixel_size).astype(np.int64)
    cols = np.floor((points[:, 1] - b[1, 0]) / workspace.pixel_size).astype(np.int64)
    n_rows, n_cols = workspace.shape
    valid &= (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
    index = np.nonzero(valid)[0]
    order = np.argsort(points[index, 2], kind="stable")  # later (higher) points overwrite lower ones
    index = index[order]
    return rows[index], cols[index], points[index, 2], index


def project_label_map(
    labels: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    workspace: WorkspaceConfig,
    fill_holes: int = 3,
) -> np.ndarray:
    """Per-pixel instance labels (H, W) int32 moved onto the heightmap grid, the highest point of
    each cell winning and unseen cells filled from their highest neighbour, as in
    :func:`project_heightmap`; -1 where nothing was seen."""
    if labels.shape != depth.shape:
        raise ValueError(f"labels {labels.shape} and depth {depth.shape} differ in shape")
    rows, cols, z, index = _project(depth, intrinsics, extrinsics, workspace)
    height = np.full(workspace.shape, np.nan, dtype=np.float32)
    out = np.full(workspace.shape, -1, dtype=np.int32)
    height[rows, cols] = z
    out[rows, cols] = labels.reshape(-1)[index]
    _fill_from_highest_neighbour(height, [out], fill_holes)
    return out


def _fill_from_highest_neighbour(height: np.ndarray, layers: list[np.ndarray], iterations: int) -> None:
    """Fill NaN cells of ``height`` (and the same cells of each layer) from the highest of their
    eight neighbours (the first in row-major order on a tie), ``iterations`` times, in place.
    Only the unseen cells are visited: they are a few percent of the grid."""
    offsets = [(dr, dc) for dr in (0, 1, 2) for dc in (0, 1, 2)]
    for _ in range(iterations):
        r, c = np.nonzero(np.isnan(height))
        if not len(r):
            break
        padded = np.pad(height, 1, constant_values=np.nan)
        cand = np.nan_to_num(np.stack([padded[r + dr, c + dc] for dr, dc in offsets]), nan=-np.inf)
        pick = cand.argmax(axis=0)
        best = cand[pick, np.arange(len(r))]
        fill = np.isfinite(best)
        r, c, pick = r[fill], c[fill], pick[fill]
        dr, dc = pick // 3, pick % 3
        height[r, c] = best[fill]
        # A finite pick is a seen cell inside the grid (the NaN border never wins), and this
        # pass writes only unseen ones: the layers can be read in place.
        for x in layers:
            x[r, c] = x[r + dr - 1, c + dc - 1]


def project_heightmap(
    rgb: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    workspace: WorkspaceConfig,
    fill_holes: int = 3,
    labels: np.ndarray | None = None,
    unseen_height: float = 0.0,
):
    """Colour (H, W, 3) uint8 and height above the table (H, W) float32 maps; with ``labels``
    (per-pixel instance ids) also their label map, from the same single projection. Cells no
    camera point falls in (hidden, say by the arm) get ``unseen_height``: bare table by
    default, NaN for a caller that must tell hidden from empty."""
    if depth.ndim != 2 or rgb.shape[:2] != depth.shape:
        raise ValueError(f"rgb {rgb.shape} and depth {depth.shape} do not form one RGB-D image")
    if labels is not None and labels.shape != depth.shape:
        raise ValueError(f"labels {labels.shape} and depth {depth.shape} differ in shape")
    rows, cols, z, index = _project(depth, intrinsics, extrinsics, workspace)
    colors = rgb.reshape(-1, 3)[index]
    n_rows, n_cols = workspace.shape
    height = np.full((n_rows, n_cols), np.nan, dtype=np.float32)
    color = np.zeros((n_rows, n_cols, 3), dtype=np.uint8)
    height[rows, cols] = z
    color[rows, cols] = colors
    layers = [color]
    if labels is not None:
        label_map = np.full((n_rows, n_cols), -1, dtype=np.int32)
        label_map[rows, cols] = labels.reshape(-1)[index]
        layers.append(label_map)
    _fill_from_highest_neighbour(height, layers, fill_holes)
    height = np.clip(np.nan_to_num(height, nan=unseen_height), 0.0, None).astype(np.float32)
    if labels is not None:
        return color, height, label_map
    return color, height
