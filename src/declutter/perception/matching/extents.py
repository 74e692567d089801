"""Sorted 3D extents of an instance from a top-down view: a size cue that no resting pose changes.

MatchNet and the template score compare how an object looks from above, so an object knocked
onto its side no longer looks like its goal: a soup can lying down scored 0.02 against its
standing goal while a plum scored 0.88, and the plum took the can's goal (README, "Learned
agent figures", session 20). A box, a can or a brick has the same three extents standing or
lying; only their order in the view changes. The footprint's two principal extents and the
height, sorted, are compared as the largest log ratio (:func:`extent_mismatch`).

Only the instance's upper cells (``top_share`` of its height or more) make the footprint: the
learned mask reaches a little past a tall object's silhouette, and those table cells, projected
down the camera ray, stretched a standing can's footprint from 6.6 to 12 cm.
"""

from __future__ import annotations

import numpy as np

from declutter.perception.matching.crops import TopDownScene
from declutter.simulation.heightmap import WorkspaceConfig

MIN_CELLS = 5


def sorted_extents(scene: TopDownScene, i: int, top_share: float = 0.5, cell: float | None = None) -> np.ndarray | None:
    """(3,) metres, ascending: the footprint's extents along its principal axes (2nd to 98th
    percentile) and the height (95th percentile); None for an instance under ``MIN_CELLS``."""
    cell = WorkspaceConfig().pixel_size if cell is None else cell
    cells = scene.instance_cells(i)
    if len(cells) < MIN_CELLS:
        return None
    h = scene.height[cells[:, 0], cells[:, 1]]
    top = float(np.percentile(h, 95))
    upper = cells[h > top_share * top].astype(np.float64)
    if len(upper) < MIN_CELLS:
        upper = cells.astype(np.float64)
    centred = upper - upper.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    along = centred @ axes
    spans = (np.percentile(along, 98, axis=0) - np.percentile(along, 2, axis=0) + 1.0) * cell
    return np.sort(np.array([spans[0], spans[1], max(top, cell)]))


def extent_mismatch(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Largest |log ratio| of two sorted extents; 0 where either is unknown."""
    if a is None or b is None:
        return 0.0
    return float(np.abs(np.log(a / b)).max())


def elongated(e: np.ndarray | None, ratio: float) -> bool:
    """Whether sorted extents ``e`` are longer than ``ratio`` times their middle one: a spoon or a
    screwdriver, which the segmenter often cuts in pieces whose extents are not the whole's."""
    return e is not None and float(e[2]) > ratio * float(e[1])


def extent_penalties(
    goal: TopDownScene,
    g_ids: list[int],
    current: TopDownScene,
    c_ids: list[int],
    weight: float,
    tolerance: float,
    top_share: float,
    cap: float = np.inf,
    max_elongation: float = np.inf,
) -> np.ndarray:
    """(goals, instances) ``min(cap, weight * max(0, mismatch - tolerance))``; for a pair with an
    instance longer than ``max_elongation`` times its middle extent (see :func:`elongated`),
    the mismatch of the two smaller extents only."""
    out = np.zeros((len(g_ids), len(c_ids)), dtype=np.float32)
    if not weight or not len(g_ids) or not len(c_ids):
        return out
    eg = [sorted_extents(goal, g, top_share) for g in g_ids]
    ec = [sorted_extents(current, i, top_share) for i in c_ids]
    for r, a in enumerate(eg):
        for k, b in enumerate(ec):
            # A long object may be a piece of itself: only its width and height tell.
            piece = elongated(a, max_elongation) or elongated(b, max_elongation)
            m = extent_mismatch(a[:2], b[:2]) if piece and a is not None and b is not None else extent_mismatch(a, b)
            out[r, k] = min(cap, weight * max(0.0, m - tolerance))
    return out


def volume_under(height: np.ndarray, cells) -> float:
    """Volume under the top surface of ``cells`` (a mask or an index), in metres x cells: one
    grid's volumes compare, and tipping hardly changes an object's."""
    return float(np.clip(height[cells], 0.0, None).sum())


def heightmap_volume(scene: TopDownScene, i: int) -> float:
    cells = scene.instance_cells(i)
    return volume_under(scene.height, (cells[:, 0], cells[:, 1]))


def volume_mismatch(now: float, was: float, piece_may_hold_less: bool) -> float | None:
    """|log(now / was)| of two volumes, 0 where ``now`` is the smaller and a piece may hold
    less (a long object's: the segmenter cuts spoons and screwdrivers); None without both."""
    if now <= 0 or was <= 0:
        return None
    m = float(np.log(now / was))
    return 0.0 if m < 0 and piece_may_hold_less else abs(m)


def volume_penalties(
    goal: TopDownScene,
    g_ids: list[int],
    current: TopDownScene,
    c_ids: list[int],
    weight: float,
    tolerance: float,
    cap: float,
    max_elongation: float,
    top_share: float = 0.5,
) -> np.ndarray:
    """(goals, instances) ``min(cap, weight * max(0, |log volume ratio| - log tolerance))``.

    Tipping changes a footprint, hardly the volume under the top surface (a soup can: within
    5 % standing or lying), and no look makes a plum (a fifth of a can's volume) a soup can.
    A pair with a long object in it (:func:`elongated`) is not penalised for a smaller
    current volume: the segmenter cuts spoons and screwdrivers in pieces."""
    out = np.zeros((len(g_ids), len(c_ids)), dtype=np.float32)
    if not weight or not len(g_ids) or not len(c_ids):
        return out
    vg = [heightmap_volume(goal, g) for g in g_ids]
    vc = [heightmap_volume(current, i) for i in c_ids]
    long_g = [elongated(sorted_extents(goal, g, top_share), max_elongation) for g in g_ids]
    long_c = [elongated(sorted_extents(current, i, top_share), max_elongation) for i in c_ids]
    slack = float(np.log(tolerance))
    for r in range(len(g_ids)):
        for k in range(len(c_ids)):
            m = volume_mismatch(vc[k], vg[r], long_g[r] or long_c[k])
            if m is not None:
                out[r, k] = min(cap, weight * max(0.0, m - slack))
    return out
