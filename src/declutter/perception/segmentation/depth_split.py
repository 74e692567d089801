"""Split learned instances along closed lines where the depth jumps.

SegNet's boundary head misses some object-object boundaries, most often where a tall object
stands in front of another: a soup can occluding a brick in a goal image, the two read as one
instance, and the goal of one of them is lost. The depth at such a boundary jumps by
centimetres. Inside one instance, the pixels between such jumps are connected pieces; an
instance with two or more large pieces is two or more objects. The threshold and the size
guard keep stereo noise, edge dropout and an object's own self-occlusions (a padlock's
shackle) from splitting a single object (README, "Depth split").
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from declutter.perception.inputs import depth_jumps
from declutter.simulation.camera import world_ray_planes


def split_at_depth_jumps(
    labels: np.ndarray,
    depth: np.ndarray,
    intrinsics: np.ndarray,
    extrinsics: np.ndarray,
    step: float = 0.01,
    min_pixels: int = 300,
) -> np.ndarray:
    """``labels`` (-1 background) with every instance cut where neighbouring pixels' 3D points
    (both readings valid) lie more than ``step`` metres apart. An instance whose remainder has
    two or more connected pieces of ``min_pixels`` or more is split into them (the largest keeps
    its id, the others get new ones); every other pixel of it joins the nearest such piece.
    Missing readings (0) never cut. The depth is not median-filtered: with D415 noise a 3 or 5 px
    median changed no result on 38 test scenes and cost 12-40 ms per image."""
    boxes = ndimage.find_objects(labels + 1)  # boxes[i]: id i's box, None where no such id
    ids = [i for i, box in enumerate(boxes) if box is not None]
    if not ids:
        return labels
    pose = np.asarray(extrinsics, dtype=float)
    h, w = labels.shape
    rays = world_ray_planes((h, w), intrinsics, pose).reshape(3, h, w)
    out = labels.copy()
    next_id = ids[-1] + 1
    for i in ids:
        rows, cols = boxes[i]
        # One pixel of margin, so that the jumps at the instance's own edge cut it too.
        r0, r1 = max(rows.start - 1, 0), min(rows.stop + 1, h)
        c0, c1 = max(cols.start - 1, 0), min(cols.stop + 1, w)
        mask = labels[r0:r1, c0:c1] == i
        if mask.sum() < 2 * min_pixels:
            continue
        d = depth[r0:r1, c0:c1]
        pts = (d[None] * rays[:, r0:r1, c0:c1] + pose[:3, 3, None, None]).transpose(1, 2, 0)
        core = mask & ~depth_jumps(pts, step, d > 0)
        pieces, n = ndimage.label(core)
        if n < 2:
            continue
        sizes = ndimage.sum(core, pieces, index=np.arange(1, n + 1))
        big = np.flatnonzero(sizes >= min_pixels) + 1
        if len(big) < 2:
            continue
        big = big[np.argsort(-sizes[big - 1], kind="stable")]
        kept = np.where(np.isin(pieces, big), pieces, 0)
        _, (ri, ci) = ndimage.distance_transform_edt(kept == 0, return_indices=True)
        nearest = kept[ri, ci]
        crop = out[r0:r1, c0:c1]
        for piece in big[1:]:
            crop[mask & (nearest == piece)] = next_id
            next_id += 1
    return out
