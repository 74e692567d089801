"""From SegNet's heads to an instance label map: centre peaks and offset votes, or the pieces
between predicted object boundaries."""

from __future__ import annotations

import numpy as np
import torch
from torch.nn import functional as F

from declutter.perception.segmentation.configuration import SegNetConfig


def cluster_instances(out: dict[str, torch.Tensor], cfg: SegNetConfig) -> np.ndarray:
    """(h, w) int32 instance ids at network resolution, -1 for background; one image."""
    if cfg.instances == "boundaries":
        return boundary_components(out, cfg)
    fg = torch.sigmoid(out["foreground"][0]) > cfg.foreground_threshold
    centre = torch.sigmoid(out["centre"][0])
    h, w = centre.shape
    labels = np.full((h, w), -1, dtype=np.int32)
    if not bool(fg.any()):
        return labels
    pooled = F.max_pool2d(centre[None, None], cfg.nms_kernel, stride=1, padding=cfg.nms_kernel // 2)[0, 0]
    peaks = torch.nonzero((centre == pooled) & (centre > cfg.centre_threshold))
    if len(peaks) == 0:
        return labels
    if len(peaks) > cfg.max_instances:
        keep = torch.argsort(centre[peaks[:, 0], peaks[:, 1]], descending=True)[: cfg.max_instances]
        peaks = peaks[keep]
    rows, cols = torch.nonzero(fg, as_tuple=True)
    off = out["offset"][0][:, rows, cols] * cfg.offset_scale
    votes = torch.stack([rows + off[0], cols + off[1]], dim=1)
    nearest = torch.cdist(votes, peaks.float()).argmin(dim=1).numpy()
    labels[rows.numpy(), cols.numpy()] = nearest
    sizes = np.bincount(nearest, minlength=len(peaks))
    small = np.nonzero(sizes < cfg.min_pixels)[0]
    if len(small):
        labels[np.isin(labels, small)] = -1
    return labels


def upsample_labels(labels: np.ndarray, foreground_logit: torch.Tensor, factor: int, threshold: float) -> np.ndarray:
    """Labels at full resolution: nearest instance id, cut to the bilinearly upsampled foreground."""
    if factor == 1:
        return labels
    full = np.repeat(np.repeat(labels, factor, axis=0), factor, axis=1)
    fg = F.interpolate(foreground_logit[None], scale_factor=factor, mode="bilinear", align_corners=False)[0, 0]
    full[(torch.sigmoid(fg) <= threshold).numpy()] = -1
    return full


def boundary_components(out: dict[str, torch.Tensor], cfg: SegNetConfig) -> np.ndarray:
    """Instances as connected pieces of foreground once the predicted object-object boundaries
    are cut out; the cut pixels join the nearest piece. No long-range votes, so long thin
    objects stay whole."""
    from scipy import ndimage

    fg = (torch.sigmoid(out["foreground"][0]) > cfg.foreground_threshold).numpy()
    cut = (torch.sigmoid(out["boundary"][0]) > cfg.boundary_threshold).numpy()
    labels = np.full(fg.shape, -1, dtype=np.int32)
    pieces, n = ndimage.label(fg & ~cut)
    if n == 0:
        return labels
    sizes = ndimage.sum_labels(np.ones_like(pieces), pieces, index=np.arange(1, n + 1))
    keep = np.zeros(n + 1, dtype=bool)
    keep[1:] = sizes >= cfg.min_pixels
    pieces = np.where(keep[pieces], pieces, 0)
    if not pieces.any():
        return labels
    _, (ri, ci) = ndimage.distance_transform_edt(pieces == 0, return_indices=True)
    grown = pieces[ri, ci]
    kept = np.unique(grown[fg])
    remap = np.full(n + 1, -1, dtype=np.int32)
    remap[kept] = np.arange(len(kept))
    labels[fg] = remap[grown[fg]]
    return labels
