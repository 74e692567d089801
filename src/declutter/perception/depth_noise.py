"""A RealSense D415-like depth noise model, applied to rendered (perfect) depth.

Why: a learned segmenter trained on perfect depth keys on exact depth steps that a real
stereo camera never delivers. The model follows what the D415 is known to do:

* **Quantisation in disparity**: depth comes from disparity d = f·B / z with a subpixel
  resolution of about 1/16 px (f = 615 px, baseline B = 55 mm), so depth steps grow as z².
* **Axial jitter** that also grows as z² (RMS ≈ 2 % of the subpixel error at 1 m), spatially
  correlated over a few pixels (the stereo matcher's window), drawn as a smoothed field.
* **Edge dropout**: pixels on depth discontinuities (invalid stereo matches, the shadowed
  side) read zero, with a random probability per edge pixel, plus sparse speckle dropout.

Zero depth means "no reading", as a RealSense reports it. Every draw comes from the given
``numpy.random.Generator``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class DepthNoiseConfig:
    focal_px: float = 615.0
    baseline_m: float = 0.055
    subpixel: float = 1.0 / 16.0  # disparity resolution, pixels
    jitter_px: float = 0.08  # RMS disparity jitter, pixels
    jitter_smooth_px: float = 2.0  # correlation length of the jitter field
    edge_step_m: float = 0.01  # a depth step this large between neighbours is an edge
    edge_dropout: float = 0.5  # chance that an edge pixel reads zero
    edge_width_px: int = 2
    speckle_dropout: float = 0.002


def add_depth_noise(depth: np.ndarray, rng: np.random.Generator, cfg: DepthNoiseConfig | None = None) -> np.ndarray:
    """A noisy copy of metric ``depth`` (H, W); invalid readings are 0."""
    cfg = cfg or DepthNoiseConfig()
    depth = np.asarray(depth, dtype=np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got shape {depth.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    fb = cfg.focal_px * cfg.baseline_m
    disparity = np.where(valid, fb / np.where(valid, depth, 1.0), 0.0)
    jitter = rng.standard_normal(depth.shape).astype(np.float32)
    if cfg.jitter_smooth_px > 0:
        jitter = ndimage.gaussian_filter(jitter, cfg.jitter_smooth_px)
        jitter /= max(float(jitter.std()), 1e-6)
    disparity = disparity + cfg.jitter_px * jitter
    disparity = np.round(disparity / cfg.subpixel) * cfg.subpixel
    out = np.where(valid & (disparity > 0), fb / np.maximum(disparity, 1e-6), 0.0).astype(np.float32)

    # Depth discontinuities: neighbours differing by more than edge_step.
    d = np.where(valid, depth, 0.0)
    step = np.zeros_like(d, dtype=bool)
    step[:, 1:] |= np.abs(np.diff(d, axis=1)) > cfg.edge_step_m
    step[1:, :] |= np.abs(np.diff(d, axis=0)) > cfg.edge_step_m
    if cfg.edge_width_px > 1:
        step = ndimage.binary_dilation(step, iterations=cfg.edge_width_px - 1)
    drop = step & (rng.random(depth.shape) < cfg.edge_dropout)
    drop |= rng.random(depth.shape) < cfg.speckle_dropout
    out[drop | ~valid] = 0.0
    return out
