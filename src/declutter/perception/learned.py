"""The learned segmenter: SegNet heads clustered into instances (weights shipped in assets)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from declutter.perception.base import ImageSegmenter
from declutter.perception.inputs import downsample_rgbd, network_input
from declutter.perception.segmentation import SegNet
from declutter.perception.segmentation.cluster import cluster_instances, upsample_labels

SEGNET_WEIGHTS = Path(__file__).resolve().parents[1] / "assets" / "weights" / "segnet"


class LearnedSegmenter(ImageSegmenter):
    name = "learned"

    def __init__(self, weights: str | Path | SegNet | None = None, workspace_bounds=None):
        super().__init__(workspace_bounds)
        self.model = weights if isinstance(weights, SegNet) else SegNet.from_pretrained(weights or SEGNET_WEIGHTS)
        self.model.eval()

    @torch.no_grad()
    def segment_image(self, rgb, depth, intrinsics, extrinsics) -> np.ndarray:
        cfg = self.model.config
        rgb_s, depth_s, k_s = downsample_rgbd(rgb, depth, intrinsics, cfg.downsample)
        x = torch.from_numpy(network_input(rgb_s, depth_s, k_s, extrinsics))[None]
        out = self.model(x)
        labels = cluster_instances(out, cfg)
        return upsample_labels(labels, out["foreground"], cfg.downsample, cfg.foreground_threshold)
