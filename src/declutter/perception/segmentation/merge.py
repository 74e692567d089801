"""Merge learned instances that one smooth surface joins (a geometric check after clustering).

Centre voting splits long thin objects it has not seen (a spoon, a screwdriver: their offsets
must reach far) into pieces. Two instances that touch along a boundary where the 3D surface
runs on without a step are one object; where objects touch, the surface almost always steps.
"""

from __future__ import annotations

import numpy as np

from declutter.perception.inputs import world_points


def merge_smooth_neighbours(
    labels: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    step: float = 0.008,
    max_step_fraction: float = 0.3,
    min_contacts: int = 4,
) -> np.ndarray:
    """``labels`` (h, w) with touching instances merged where fewer than ``max_step_fraction``
    of their contacts (neighbouring pixels up to 2 apart) jump by more than ``step`` in 3D."""
    ids = [int(i) for i in np.unique(labels) if i >= 0]
    if len(ids) < 2:
        return labels
    pts, valid = world_points(depth, intrinsics, extrinsics)
    n = int(labels.max()) + 1
    contacts = np.zeros((n, n), dtype=np.int64)
    steps = np.zeros((n, n), dtype=np.int64)
    for axis in (0, 1):
        for gap in (1, 2):
            a = np.take(labels, range(0, labels.shape[axis] - gap), axis=axis)
            b = np.take(labels, range(gap, labels.shape[axis]), axis=axis)
            pa = np.take(pts, range(0, labels.shape[axis] - gap), axis=axis)
            pb = np.take(pts, range(gap, labels.shape[axis]), axis=axis)
            va = np.take(valid, range(0, labels.shape[axis] - gap), axis=axis)
            vb = np.take(valid, range(gap, labels.shape[axis]), axis=axis)
            m = (a >= 0) & (b >= 0) & (a != b)
            if not m.any():
                continue
            # A missing reading on either side counts as a step: stereo drops out on edges.
            jump = ~(va[m] & vb[m]) | (np.linalg.norm(pa[m] - pb[m], axis=-1) > step * gap)
            lo, hi = np.minimum(a[m], b[m]), np.maximum(a[m], b[m])
            np.add.at(contacts, (lo, hi), 1)
            np.add.at(steps, (lo, hi), jump.astype(np.int64))
    parent = list(range(n))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    lo, hi = np.nonzero((contacts >= min_contacts) & (steps < max_step_fraction * contacts))
    for i, j in zip(lo, hi):
        parent[find(int(i))] = find(int(j))
    roots = np.array([find(i) for i in range(n)])
    out = labels.copy()
    fg = labels >= 0
    out[fg] = roots[labels[fg]]
    return out
