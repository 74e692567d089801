"""Segmentation metrics as UOIS-Net reports them, plus object-level F at IoU >= 0.5.

Overlap P/R/F: predicted and true instances are paired by the Hungarian method on their
F-measure; P = sum of paired intersections / predicted foreground, R = ... / true
foreground. Boundary P/R/F: the same pairing, on boundary pixels, where a boundary pixel
counts as matched within ``tolerance`` pixels (UOIS: 0.3 % of the image diagonal, 2.4 px
at 640x480).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.optimize import linear_sum_assignment


def _ids(labels: np.ndarray) -> list[int]:
    return [int(i) for i in np.unique(labels) if i >= 0]


def _f(p: float, r: float) -> float:
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


def _boundary(mask: np.ndarray) -> np.ndarray:
    return mask & ~ndimage.binary_erosion(mask)


def segmentation_scores(pred: np.ndarray, true: np.ndarray, iou_threshold: float = 0.5) -> dict:
    """Overlap, boundary and object-level scores of one image (counts kept for pooling)."""
    if pred.shape != true.shape:
        raise ValueError(f"prediction {pred.shape} and truth {true.shape} differ in shape")
    p_ids, t_ids = _ids(pred), _ids(true)
    diag = float(np.hypot(*pred.shape))
    tol = max(1, int(round(0.003 * diag)))
    out = {"n_pred": len(p_ids), "n_true": len(t_ids)}
    if not p_ids or not t_ids:
        empty = not p_ids and not t_ids
        for k in ("overlap", "boundary"):
            out.update({f"{k}_p": float(empty), f"{k}_r": float(empty), f"{k}_f": float(empty)})
        out.update(tp=0, objects_075=0)
        return out
    p_masks = [pred == i for i in p_ids]
    t_masks = [true == j for j in t_ids]
    inter = np.array([[np.count_nonzero(a & b) for b in t_masks] for a in p_masks], dtype=float)
    p_area = np.array([m.sum() for m in p_masks], dtype=float)
    t_area = np.array([m.sum() for m in t_masks], dtype=float)
    prec, rec = inter / p_area[:, None], inter / t_area[None, :]
    fmat = np.where(prec + rec > 0, 2 * prec * rec / np.maximum(prec + rec, 1e-12), 0.0)
    rows, cols = linear_sum_assignment(-fmat)
    op = inter[rows, cols].sum() / p_area.sum()
    orr = inter[rows, cols].sum() / t_area.sum()
    out.update(overlap_p=op, overlap_r=orr, overlap_f=_f(op, orr))
    out["objects_075"] = int(sum(fmat[r, c] >= 0.75 for r, c in zip(rows, cols)))
    # Boundaries, on the same pairing.
    struct = ndimage.generate_binary_structure(2, 1)
    bp_hit = bt_hit = 0.0
    p_bounds = [_boundary(m) for m in p_masks]
    t_bounds = [_boundary(m) for m in t_masks]
    for r, c in zip(rows, cols):
        near_t = ndimage.binary_dilation(t_bounds[c], struct, iterations=tol)
        near_p = ndimage.binary_dilation(p_bounds[r], struct, iterations=tol)
        bp_hit += np.count_nonzero(p_bounds[r] & near_t)
        bt_hit += np.count_nonzero(t_bounds[c] & near_p)
    bp = bp_hit / max(1, sum(b.sum() for b in p_bounds))
    br = bt_hit / max(1, sum(b.sum() for b in t_bounds))
    out.update(boundary_p=bp, boundary_r=br, boundary_f=_f(bp, br))
    iou = inter / (p_area[:, None] + t_area[None, :] - inter)
    out["tp"] = int((iou >= iou_threshold).sum())  # IoU > 0.5 pairs are one-to-one
    return out


def pool_scores(scores: list[dict]) -> dict:
    """Per-image means of overlap/boundary P/R/F and object-level P/R/F pooled over all objects."""
    if not scores:
        return {}
    out = {k: float(np.mean([s[k] for s in scores])) for k in scores[0] if k.startswith(("overlap", "boundary"))}
    tp = sum(s["tp"] for s in scores)
    n_pred = sum(s["n_pred"] for s in scores)
    n_true = sum(s["n_true"] for s in scores)
    p = tp / n_pred if n_pred else 0.0
    r = tp / n_true if n_true else 0.0
    out.update(
        object_p=p, object_r=r, object_f=_f(p, r), objects_075=sum(s["objects_075"] for s in scores) / max(1, n_true)
    )
    out.update(images=len(scores), true_objects=n_true, predicted_objects=n_pred)
    return out
