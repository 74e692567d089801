"""Orthographic top-down colour and height maps projected from one RGB-D frame.

Why: the learned push/grasp/place policies act on pixels of a fixed metric grid, as in VPG
and Ravens. Cells the camera cannot see (shadowed behind tall objects) are filled from the
highest visible neighbour so that hidden space is never mistaken for free table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from declutter.simulation.camera import world_ray_planes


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
    # depth * ray + camera position per axis, as :func:`depth_to_points` computes it, but z only
    # where x and y fall in the workspace. The rays are finite, so a point is finite exactly
    # where its depth is; NaN never passes the comparisons.
    flat = depth.reshape(-1)
    rays = world_ray_planes(depth.shape, intrinsics, extrinsics)
    origin = np.asarray(extrinsics, dtype=float)[:3, 3]
    b, size = workspace.bounds, workspace.pixel_size
    n_rows, n_cols = workspace.shape
    with np.errstate(invalid="ignore"):
        rows = np.floor((flat * rays[0] + origin[0] - b[0, 0]) / size)
        cols = np.floor((flat * rays[1] + origin[1] - b[1, 0]) / size)
        inside = np.isfinite(flat) & (flat > 0) & (rows >= 0) & (rows < n_rows) & (cols >= 0) & (cols < n_cols)
    index = np.nonzero(inside)[0]
    z = flat[index] * rays[2, index] + origin[2]
    order = np.argsort(z, kind="stable")  # later (higher) points overwrite lower ones
    index = index[order]
    return rows[index].astype(np.int64), cols[index].astype(np.int64), z[order], index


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
    Only the unseen cells are visited (about a quarter of the grid: the camera's pixels, on the
    far side of the table, are about as large as the cells)."""
    n, m = height.shape
    # Flat indices: the eight neighbours (and the cell) of padded cell p are p + offsets.
    offsets = np.array([dr * (m + 2) + dc for dr in (0, 1, 2) for dc in (0, 1, 2)])
    for _ in range(iterations):
        hole = np.flatnonzero(np.isnan(height))
        if not len(hole):
            break
        padded = np.pad(np.nan_to_num(height, nan=-np.inf), 1, constant_values=-np.inf).ravel()
        r, c = np.divmod(hole, m)
        cand = padded[(r * (m + 2) + c)[None, :] + offsets[:, None]]
        pick = cand.argmax(axis=0)
        best = cand[pick, np.arange(len(hole))]
        fill = np.isfinite(best)
        r, c, pick = r[fill], c[fill], pick[fill]
        dr, dc = np.divmod(pick, 3)
        height[r, c] = best[fill]
        # A finite pick is a seen cell inside the grid (the border never wins), and this pass
        # writes only unseen ones: the layers can be read in place.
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
