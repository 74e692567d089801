"""SegNet hyper-parameters: sized to train from scratch on 2 CPU cores."""

from __future__ import annotations

from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig


@dataclass(frozen=True)
class SegNetConfig(JsonConfig):
    in_channels: int = 5  # RGB, height above the table, valid-depth flag
    widths: tuple[int, ...] = (16, 32, 48, 64, 96)  # encoder levels; the first runs at input resolution
    downsample: int = 2  # the network sees the 640x480 image at 1/downsample
    offset_scale: float = 32.0  # offsets are predicted in units of this many (network) pixels
    centre_sigma: float = 2.0  # of the Gaussian centre targets, network pixels
    boundary_head: bool = False  # a fifth output: is this pixel on a boundary between two objects?
    instances: str = "centres"  # "centres": centre peaks + offset votes; "boundaries": components
    boundary_threshold: float = 0.5
    # Clustering
    foreground_threshold: float = 0.5
    centre_threshold: float = 0.15
    nms_kernel: int = 7
    min_pixels: int = 25  # at network resolution: smaller instances are dropped
    max_instances: int = 40
