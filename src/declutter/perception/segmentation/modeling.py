"""SegNet: a compact U-Net over RGB + height with three (or four) heads.

* foreground logit: is this pixel an object (not table, bin or robot)?
* centre heatmap: a Gaussian at every instance's mask centroid;
* offset: the vector from the pixel to its instance's centroid;
* boundary (optional): the pixel lies where two objects meet.

Instances are read off by :func:`declutter.perception.segmentation.cluster.cluster_instances`.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from declutter.perception.segmentation.configuration import SegNetConfig
from declutter.policies.pretrained import Pretrained


def _conv(c_in: int, c_out: int, k: int = 3) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, k, padding=k // 2, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]


def _block(c_in: int, c_out: int, convs: int = 2, k: int = 3) -> nn.Sequential:
    layers = _conv(c_in, c_out, k)
    for _ in range(convs - 1):
        layers += _conv(c_out, c_out, k)
    return nn.Sequential(*layers)


class SegNet(Pretrained, nn.Module):
    model_type = "segnet"
    config_class = SegNetConfig

    def __init__(self, config: SegNetConfig | None = None):
        super().__init__()
        self.config = c = config or SegNetConfig()
        w = c.widths
        # Full resolution is costly on a CPU: one convolution on the way down, a 1x1 fusion on
        # the way up; the coarser levels carry the capacity.
        self.enc = nn.ModuleList(
            [_block(c.in_channels, w[0], convs=1)] + [_block(w[i - 1], w[i]) for i in range(1, len(w))]
        )
        self.dec = nn.ModuleList(
            [_block(w[1] + w[0], w[0], convs=1, k=1)]
            + [_block(w[i + 1] + w[i], w[i], convs=1) for i in range(1, len(w) - 1)]
        )
        self.refine = _block(w[0], w[0], convs=1)
        # foreground, centre, offset (dy, dx)[, boundary]
        self.head = nn.Conv2d(w[0], 5 if c.boundary_head else 4, 1)

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        skips = []
        for i, enc in enumerate(self.enc):
            x = enc(x if i == 0 else F.max_pool2d(x, 2, ceil_mode=True))
            skips.append(x)
        for i in range(len(self.dec) - 1, -1, -1):
            skip = skips[i]
            x = F.interpolate(x, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            x = self.dec[i](torch.cat([x, skip], dim=1))
        out = self.head(self.refine(x))
        heads = {"foreground": out[:, 0], "centre": out[:, 1], "offset": out[:, 2:4]}
        if self.config.boundary_head:
            heads["boundary"] = out[:, 4]
        return heads
