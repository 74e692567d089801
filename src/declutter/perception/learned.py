"""The learned segmenter: SegNet heads clustered into instances (weights shipped in assets)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from declutter.perception.base import ImageSegmenter
from declutter.perception.inputs import downsample_rgbd, network_input
from declutter.perception.segmentation import SegNet
from declutter.perception.segmentation.cluster import cluster_instances, upsample_labels
from declutter.perception.segmentation.depth_split import split_at_depth_jumps
from declutter.simulation.camera import world_ray_planes

SEGNET_WEIGHTS = Path(__file__).resolve().parents[1] / "assets" / "weights" / "segnet"
SEGNET_V2_WEIGHTS = SEGNET_WEIGHTS.with_name("segnet-v2")  # ``--segmenter learned-v2`` (session 29)


@dataclass(frozen=True)
class LearnedSegmenterConfig:
    """Run-time steps after the network (its own clustering settings travel with the weights)."""

    # Full-resolution pixels: unlabelled pixels standing ``min_height`` above the table within
    # this distance of an instance join it. The foreground, predicted at half resolution and
    # upsampled, loses the objects' rims. Off by default: 3 px raised every image score
    # (README, "Rim growth") but cost the learned agent episodes, whose footprint thresholds
    # were set on the masks without it (rot, first 26 episodes: 21 -> 16 completed).
    grow_px: int = 0
    min_height: float = 0.006  # m
    # Instances are split where the depth jumps by more than this along a closed line, into
    # pieces of at least ``split_min_pixels`` (``segmentation/depth_split.py``; 0: off). It mends
    # the merges the boundary head leaves, most of them a tall object in front of another.
    split_step: float = 0.01  # m
    split_min_pixels: int = 300  # full-resolution pixels


class LearnedSegmenter(ImageSegmenter):
    name = "learned"

    def __init__(
        self,
        weights: str | Path | SegNet | None = None,
        workspace_bounds=None,
        config: LearnedSegmenterConfig | None = None,
        top_split: bool = False,
    ):
        super().__init__(workspace_bounds, top_split)
        self.model = weights if isinstance(weights, SegNet) else SegNet.from_pretrained(weights or SEGNET_WEIGHTS)
        self.model.eval()
        self.cfg = config or LearnedSegmenterConfig()

    @torch.no_grad()
    def segment_image(self, rgb, depth, intrinsics, extrinsics) -> np.ndarray:
        cfg = self.model.config
        rgb_s, depth_s, k_s = downsample_rgbd(rgb, depth, intrinsics, cfg.downsample)
        x = torch.from_numpy(network_input(rgb_s, depth_s, k_s, extrinsics))[None]
        out = self.model(x)
        labels = cluster_instances(out, cfg)
        labels = upsample_labels(labels, out["foreground"], cfg.downsample, cfg.foreground_threshold)
        if self.cfg.grow_px:
            labels = grow_into_raised_pixels(
                labels, depth, intrinsics, extrinsics, self.cfg.grow_px, self.cfg.min_height
            )
        if self.cfg.split_step > 0:
            labels = split_at_depth_jumps(
                labels, depth, intrinsics, extrinsics, self.cfg.split_step, self.cfg.split_min_pixels
            )
        return labels


def grow_into_raised_pixels(
    labels: np.ndarray, depth: np.ndarray, intrinsics, extrinsics, px: int, min_height: float = 0.006
) -> np.ndarray:
    """``labels`` grown ``px`` times by one pixel into unlabelled pixels that stand more than
    ``min_height`` above the table: each such pixel next to an instance (8-neighbourhood, the
    first labelled neighbour in row-major order) joins it. Growth runs through raised pixels
    only, so it never jumps a strip of table. ``depth`` has missing readings as 0."""
    h, w = labels.shape
    free = labels < 0
    if free.all() or not free.any():
        return labels
    rays = world_ray_planes(depth.shape, intrinsics, extrinsics)
    z = depth.reshape(-1) * rays[2] + np.asarray(extrinsics, dtype=float)[2, 3]
    raised = free.reshape(-1) & (depth.reshape(-1) > 0) & (z > min_height)
    # Raised pixels off the image border (their eight neighbours are all inside).
    r, c = np.divmod(np.flatnonzero(raised), w)
    inner = (r > 0) & (r < h - 1) & (c > 0) & (c < w - 1)
    todo = (r * w + c)[inner]
    out = labels.copy()
    flat = out.reshape(-1)
    offsets = np.array([dr * w + dc for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc])
    for _ in range(px):
        if not len(todo):
            break
        near = flat[todo[:, None] + offsets[None, :]]  # (n, 8) neighbours' labels
        has = near >= 0
        grow = has.any(axis=1)
        flat[todo[grow]] = near[grow, has[grow].argmax(axis=1)]
        todo = todo[~grow]
    return out
