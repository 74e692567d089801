"""From a workspace heightmap and a target mask to the network's input, and back to the world.

The heightmap is the 2 mm grid of :func:`declutter.simulation.heightmap.project_heightmap`;
the network works on cells ``input_stride`` times coarser (colour averaged, height and mask
max-pooled so no obstacle or target cell is lost).
"""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from declutter.policies.push_grasp.configuration import PushGraspConfig
from declutter.simulation.heightmap import WorkspaceConfig


class HeightmapError(ValueError):
    """A heightmap or target mask the Q-network cannot act on."""


def check_heightmap(color: np.ndarray, height: np.ndarray, mask: np.ndarray, cfg: PushGraspConfig) -> None:
    side = cfg.grid * cfg.input_stride
    if height.shape != (side, side):
        raise HeightmapError(f"height map must be ({side}, {side}), got {height.shape}")
    if color.shape != (side, side, 3):
        raise HeightmapError(f"colour map must be ({side}, {side}, 3), got {color.shape}")
    if mask.shape != (side, side):
        raise HeightmapError(f"target mask must be ({side}, {side}), got {mask.shape}")
    if not np.isfinite(height).all():
        raise HeightmapError(f"height map has {int((~np.isfinite(height)).sum())} NaN or infinite cells")
    if not mask.any():
        raise HeightmapError("target mask is empty: the chosen object covers no heightmap cell")


def network_input(color: np.ndarray, height: np.ndarray, mask: np.ndarray, cfg: PushGraspConfig) -> torch.Tensor:
    """(1, 5, grid, grid): colour in [-0.5, 0.5], scaled height, target mask."""
    check_heightmap(color, height, mask, cfg)
    s = cfg.input_stride
    c = torch.from_numpy(np.ascontiguousarray(color)).permute(2, 0, 1)[None].float() / 255.0 - 0.5
    h = torch.from_numpy(np.clip(height, 0.0, 0.5).astype(np.float32))[None, None] * cfg.height_scale
    m = torch.from_numpy(mask.astype(np.float32))[None, None]
    return torch.cat([F.avg_pool2d(c, s), F.max_pool2d(h, s), F.max_pool2d(m, s)], dim=1)


def pooled(mask: np.ndarray, stride: int) -> np.ndarray:
    """A boolean map on the network grid: a cell is set if any of its fine cells is."""
    n = mask.shape[0] // stride
    return mask[: n * stride, : n * stride].reshape(n, stride, n, stride).any(axis=(1, 3))


def cell_to_world(row: int, col: int, workspace: WorkspaceConfig, stride: int) -> tuple[float, float]:
    """World (x, y) of the centre of network cell (row, col)."""
    b = workspace.bounds
    step = workspace.pixel_size * stride
    return float(b[0, 0] + (row + 0.5) * step), float(b[1, 0] + (col + 0.5) * step)


def standing_points(
    height: np.ndarray,
    workspace: WorkspaceConfig,
    x: float,
    y: float,
    radius: float = 0.25,
    stride: int = 2,
    exclude: np.ndarray | None = None,
    min_height: float = 0.01,
) -> np.ndarray:
    """(N, 3) world points of the heightmap cells standing above the table within ``radius`` of
    (x, y), every ``stride`` cells, outside ``exclude``: obstacles for a gripper check."""
    h = height[::stride, ::stride]
    on = h > min_height
    if exclude is not None:
        on &= ~exclude[::stride, ::stride]
    rows, cols = np.nonzero(on)
    b, step = workspace.bounds, workspace.pixel_size * stride
    px, py = b[0, 0] + (rows + 0.5) * step, b[1, 0] + (cols + 0.5) * step
    near = (px - x) ** 2 + (py - y) ** 2 < radius**2
    return np.stack([px[near], py[near], h[rows[near], cols[near]]], axis=1)
