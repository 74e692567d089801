"""PlaceNet: dense features of the goal and current heightmaps, matched by cross-correlation.

The current-scene features around the grasp point, masked to the grasped object, are the
template; turned by each candidate rotation and cross-correlated (by FFT) with the goal
features, they score every (rotation, cell) where the grasp point could go. A learned scalar
``none_logit`` competes with all of them in one softmax: an object whose best match scores
below it is a non-target (the learned threshold). Trained with cross-entropy against the
goal cell and rotation (Transporter-style).

Rotation convention: turning the template by ``a`` turns the object by ``+a`` about the
world z axis (rows run along +x, columns along +y, as in every heightmap here).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from declutter.policies.place.configuration import PlaceConfig
from declutter.policies.pretrained import Pretrained
from declutter.policies.push_grasp.modeling import rotation_grid


def _encoder(c_in: int, cfg: PlaceConfig) -> nn.Module:
    """A small stride-2 encoder-decoder: (N, c_in, G, G) -> (N, features, G, G)."""
    w0, w1 = cfg.widths
    return nn.ModuleDict(
        {
            "stem": nn.Sequential(nn.Conv2d(c_in, w0, 3, padding=1), nn.GroupNorm(4, w0), nn.ReLU(inplace=True)),
            "down": nn.Sequential(
                nn.Conv2d(w0, w1, 3, stride=2, padding=1),
                nn.GroupNorm(8, w1),
                nn.ReLU(inplace=True),
                nn.Conv2d(w1, w1, 3, padding=2, dilation=2),
                nn.GroupNorm(8, w1),
                nn.ReLU(inplace=True),
            ),
            "out": nn.Conv2d(w0 + w1, cfg.features, 1),
        }
    )


def _encode(enc: nn.ModuleDict, x: torch.Tensor, height_feature: bool) -> torch.Tensor:
    s = enc["stem"](x)
    d = F.interpolate(enc["down"](s), size=s.shape[-2:], mode="bilinear", align_corners=False)
    out = enc["out"](torch.cat([s, d], dim=1))
    return torch.cat([out, x[:, 3:4]], dim=1) if height_feature else out


def turn(maps: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """(C, h, w) maps turned by each angle (turning their content by +angle): (R, C, h, w)."""
    grid = rotation_grid(angles, maps.shape[-1], inverse=True)
    return F.grid_sample(maps.expand(len(angles), -1, -1, -1), grid, mode="bilinear", align_corners=False)


def correlate(goal: torch.Tensor, templates: torch.Tensor) -> torch.Tensor:
    """score[r, i, j] = sum_{c, u, v} goal[c, i + u, j + v] * templates[r, c, u, v], with (u, v)
    relative to the template centre; goal (C, G, G), templates (R, C, h, h) -> (R, G, G)."""
    g, h = goal.shape[-1], templates.shape[-1]
    # Zero padding of h / 2 keeps the circular correlation from wrapping onto valid cells;
    # rounded up to a multiple of 32 for a fast FFT size.
    size = -(-(g + h // 2) // 32) * 32
    fg = torch.fft.rfft2(goal, s=(size, size))
    # Put the template centre at index (0, 0), so the output needs no shift.
    t = F.pad(templates, (0, size - h, 0, size - h))
    t = torch.roll(t, shifts=(-(h // 2), -(h // 2)), dims=(-2, -1))
    ft = torch.fft.rfft2(t)
    out = torch.fft.irfft2((fg[None] * ft.conj()).sum(dim=1), s=(size, size))
    return out[:, :g, :g]


class PlaceNet(Pretrained, nn.Module):
    model_type = "place"
    config_class = PlaceConfig

    def __init__(self, config: PlaceConfig | None = None):
        super().__init__()
        self.config = cfg = config or PlaceConfig()
        self.goal_encoder = _encoder(4, cfg)  # colour, height
        self.current_encoder = _encoder(5, cfg)  # colour, height, the grasped object's mask
        self.none_logit = nn.Parameter(torch.tensor(0.0))
        self.scale = nn.Parameter(torch.tensor(1.0 / cfg.features))

    def goal_features(self, goal: torch.Tensor) -> torch.Tensor:
        """(1, 4, G, G) goal input -> (features, G, G)."""
        return _encode(self.goal_encoder, goal, self.config.height_feature)[0]

    def template(self, current: torch.Tensor, row: int, col: int) -> torch.Tensor:
        """Features of the current scene around network cell (row, col), masked to the object:
        (features, crop, crop)."""
        n, h = self.config.crop, self.config.crop // 2
        feats = _encode(self.current_encoder, current, self.config.height_feature)[0] * current[0, 4:5]
        feats = F.pad(feats, (h, h, h, h))
        return feats[:, row : row + n, col : col + n]

    def scores(self, goal_feats: torch.Tensor, template: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
        """Match logits (R, G, G) of the template turned by each angle."""
        return correlate(goal_feats, turn(template, angles)) * self.scale

    def forward(self, goal: torch.Tensor, current: torch.Tensor, row: int, col: int, angles: torch.Tensor):
        """(R, G, G) logits and the none logit, for one object."""
        return self.scores(self.goal_features(goal), self.template(current, row, col), angles), self.none_logit
