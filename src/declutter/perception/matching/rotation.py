"""Planar rotation of a matched object between two top-down views, by template matching.

The object's cells in the current view are turned about their centroid, moved onto the goal
centroid and compared with the goal view (mask overlap weighted by colour and height
agreement); a coarse 5-degree sweep is refined to 1 degree. No learning, so it works the same
on objects never seen.
"""

from __future__ import annotations

import numpy as np

from declutter.perception.matching.crops import TopDownScene


def _score(angles, pts, feats, goal: TopDownScene, g: int, centre) -> np.ndarray:
    n = goal.labels.shape[0]
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    rr = np.round(c * pts[:, 0] - s * pts[:, 1] + centre[0]).astype(int)
    cc = np.round(s * pts[:, 0] + c * pts[:, 1] + centre[1]).astype(int)
    ok = (rr >= 0) & (rr < n) & (cc >= 0) & (cc < n)
    rr, cc = np.where(ok, rr, 0), np.where(ok, cc, 0)
    inside = ok & (goal.labels[rr, cc] == g)
    # Colour and height agreement, computed only where the turned object lands on the goal
    # instance (elsewhere it counts 0): most turns of a wrong candidate miss it.
    a, k = np.nonzero(inside)
    weighted = np.zeros(inside.shape)
    weighted[a, k] = np.exp(-((goal.features[rr[a, k], cc[a, k]] - feats[k]) ** 2).sum(axis=-1) / 0.05)
    return weighted.mean(axis=1)


def _settle_flip(
    yaw, pts, feats, goal: TopDownScene, g: int, centre, shift_cells: int, step: int = 3, max_points: int = 150
) -> float:
    """Of ``yaw`` and ``yaw + pi``, the one that scores best once the turned object may also
    shift up to ``shift_cells`` off the goal centroid: where one view's mask holds more of a
    long object than the other's (a screwdriver's thin shaft), the centroids lie at different
    points along it and the half-turned overlay can win at the centroids (session 29). Scored
    on an even subsample of ``max_points`` cells: 242 overlays of every cell cost 3.6x the
    whole turn estimate."""
    if len(pts) > max_points:
        keep = np.linspace(0, len(pts) - 1, max_points).astype(int)
        pts, feats = pts[keep], feats[keep]
    offsets = np.arange(-shift_cells, shift_cells + 1, step)
    dr, dc = (x.ravel() for x in np.meshgrid(offsets, offsets, indexing="ij"))
    cands = np.array([yaw, yaw + np.pi])
    angles = np.repeat(cands, len(dr))  # every shift of the first turn, then of the second
    rows = (centre[0] + np.tile(dr, 2))[:, None]
    cols = (centre[1] + np.tile(dc, 2))[:, None]
    best = _score(angles, pts, feats, goal, g, (rows, cols)).reshape(2, -1).max(axis=1)
    # The estimate stands unless the half turn scores strictly better.
    return float(np.angle(np.exp(1j * cands[int(best[1] > best[0] + 1e-9)])))


def estimate_rotation(
    current: TopDownScene,
    i: int,
    goal: TopDownScene,
    g: int,
    max_points: int = 600,
    coarse_deg: int = 5,
    shift_cells: int = 0,
) -> tuple[float, float]:
    """(yaw change in radians, in (-pi, pi]; score in [0, 1]) of current instance ``i`` to goal ``g``.

    The score (overlap of the turned object with the goal instance, weighted by colour and
    height agreement) also tells whether the two are the same object at all."""
    cells = current.instance_cells(i)
    goal_cells = goal.instance_cells(g)
    if len(cells) == 0 or len(goal_cells) == 0:
        return 0.0, 0.0
    pivot = cells.mean(axis=0)  # the whole object's centroid, before subsampling
    if len(cells) > max_points:  # an even subsample, the same for every call
        cells = cells[np.linspace(0, len(cells) - 1, max_points).astype(int)]
    feats = current.features[cells[:, 0], cells[:, 1]]
    pts = cells - pivot
    centre = goal_cells.mean(axis=0)
    coarse = np.radians(np.arange(0, 360, coarse_deg))
    score = _score(coarse, pts, feats, goal, g, centre)
    best = coarse[int(np.argmax(score))]
    fine = best + np.radians(np.arange(-coarse_deg, coarse_deg + 1, 1))
    fscore = _score(fine, pts, feats, goal, g, centre)
    k = int(np.argmax(fscore))
    yaw = float(np.angle(np.exp(1j * fine[k])))
    if shift_cells:
        yaw = _settle_flip(yaw, pts, feats, goal, g, centre, shift_cells)
    return yaw, float(fscore[k])
