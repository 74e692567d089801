"""Occupancy footprints on a coarse table grid, from ground-truth surface points.

Why: goal overlap (is a goal free? is this a swap?) must respect real object shapes; a
spoon's bounding disc would block half the table. Privileged: tasks and oracles only.
"""

from __future__ import annotations

import math

import numpy as np

CELL = 0.004  # metres
ORIGIN = (-0.2, -0.8)  # world (x, y) of cell (0, 0); covers the whole table
GRID = (400, 450)


def cells_of_points(points_xy: np.ndarray, dilate: int = 0) -> np.ndarray:
    """Sorted unique flat cell indices under the points, optionally dilated by whole cells."""
    ij = np.floor((np.asarray(points_xy)[:, :2] - ORIGIN) / CELL).astype(np.int64)
    if dilate:
        offsets = np.array([(a, b) for a in range(-dilate, dilate + 1) for b in range(-dilate, dilate + 1)])
        ij = (ij[:, None, :] + offsets[None]).reshape(-1, 2)
    ij[:, 0] = np.clip(ij[:, 0], 0, GRID[0] - 1)
    ij[:, 1] = np.clip(ij[:, 1], 0, GRID[1] - 1)
    return np.unique(ij[:, 0] * GRID[1] + ij[:, 1])


def model_cells(local_points: np.ndarray, x: float, y: float, yaw: float, dilate: int = 0) -> np.ndarray:
    """Footprint of an object with surface points ``local_points`` (link frame) at a planar pose."""
    c, s = math.cos(yaw), math.sin(yaw)
    xy = local_points[:, :2] @ np.array([[c, s], [-s, c]]) + (x, y)
    return cells_of_points(xy, dilate)


def overlap(a: np.ndarray, b: np.ndarray) -> int:
    """Number of cells two footprints share."""
    return int(np.intersect1d(a, b, assume_unique=True).size)


def area_cm2(cells: np.ndarray) -> float:
    return cells.size * (CELL * 100) ** 2
