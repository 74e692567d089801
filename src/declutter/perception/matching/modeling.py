"""MatchNet: a small CNN that maps an object crop to a unit descriptor.

Trained contrastively (InfoNCE): the same object in the start and the goal scene of an
episode, at another yaw and with other neighbours, must be closer than every other object
of that scene. Rotation invariance comes from the data (every pair differs in yaw) and
random extra turns.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from declutter.perception.matching.configuration import MatchNetConfig
from declutter.policies.pretrained import Pretrained


class MatchNet(Pretrained, nn.Module):
    model_type = "matchnet"
    config_class = MatchNetConfig

    def __init__(self, config: MatchNetConfig | None = None):
        super().__init__()
        self.config = c = config or MatchNetConfig()
        layers, c_in = [], c.in_channels
        for w in c.widths:
            layers += [nn.Conv2d(c_in, w, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True)]
            layers += [nn.Conv2d(w, w, 3, padding=1, bias=False), nn.BatchNorm2d(w), nn.ReLU(inplace=True)]
            c_in = w
        self.trunk = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.Linear(2 * c_in + 2, 128), nn.ReLU(inplace=True), nn.Linear(128, c.embedding))

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        f = self.trunk(crops)
        # Mean and max pooling, plus the object's area and mean height: size cues no rotation changes.
        mask = crops[:, 4]
        area = mask.mean(dim=(1, 2))[:, None] * 10.0
        height = (crops[:, 3].sum(dim=(1, 2)) / mask.sum(dim=(1, 2)).clamp(min=1.0))[:, None]
        z = torch.cat([f.mean(dim=(2, 3)), f.amax(dim=(2, 3)), area, height], dim=1)
        return F.normalize(self.head(z), dim=1)
