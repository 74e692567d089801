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


def _centred(templates: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    """Templates (..., h, h) zero-padded to (..., rows, cols) with their centre cell at index
    (0, 0): the four quadrants go to the corners (a circular shift, without the copies that
    padding and then rolling would make)."""
    h = templates.shape[-1]
    a, b = h // 2, h - h // 2
    t = templates.new_zeros(templates.shape[:-2] + (rows, cols))
    t[..., :b, :b] = templates[..., a:, a:]
    t[..., :b, cols - a :] = templates[..., a:, :a]
    t[..., rows - a :, :b] = templates[..., :a, a:]
    t[..., rows - a :, cols - a :] = templates[..., :a, :a]
    return t


def correlate(goal: torch.Tensor, templates: torch.Tensor, window: tuple[int, int, int, int] | None = None):
    """score[r, i, j] = sum_{c, u, v} goal[c, i + u, j + v] * templates[r, c, u, v], with (u, v)
    relative to the template centre; goal (C, G, G), templates (R, C, h, h) -> (R, G, G).

    ``window`` (r0, r1, c0, c1): only the cells i in [r0, r1), j in [c0, c1), (R, r1 - r0,
    c1 - c0), from an FFT of just the goal cells they reach (a place inside a small goal
    footprint needs a quarter of the full grid's transform, or less)."""
    g, h = goal.shape[-1], templates.shape[-1]
    if window is None:
        # Zero padding of h / 2 keeps the circular correlation from wrapping onto valid cells;
        # rounded up to a multiple of 32 for a fast FFT size.
        size = -(-(g + h // 2) // 32) * 32
        return _circular(goal, templates, size, size)[:, :g, :g]
    r0, r1, c0, c1 = window
    if not (0 <= r0 < r1 <= g and 0 <= c0 < c1 <= g):
        raise ValueError(f"window {window} is not inside the {g} x {g} grid")
    a = h // 2
    # The goal cells the window's templates reach, zero outside the grid: the crop starts a
    # template half above the window, so output cell (r0, c0) is index (a, a) of the result.
    n_r, n_c = r1 - r0 + h - 1, c1 - c0 + h - 1
    crop = goal.new_zeros(goal.shape[:-2] + (n_r, n_c))
    lo_r, lo_c = r0 - a, c0 - a
    sr, sc = max(lo_r, 0), max(lo_c, 0)
    er, ec = min(lo_r + n_r, g), min(lo_c + n_c, g)
    crop[..., sr - lo_r : er - lo_r, sc - lo_c : ec - lo_c] = goal[..., sr:er, sc:ec]
    size_r, size_c = -(-n_r // 16) * 16, -(-n_c // 16) * 16  # no wrap onto the window: >= n
    return _circular(crop, templates, size_r, size_c)[:, a : a + r1 - r0, a : a + c1 - c0]


def _circular(goal: torch.Tensor, templates: torch.Tensor, rows: int, cols: int) -> torch.Tensor:
    """The circular cross-correlation on a (rows, cols) plane, summed over channels: (R, rows, cols)."""
    fg = torch.fft.rfft2(goal, s=(rows, cols))
    ft = torch.fft.rfft2(_centred(templates, rows, cols))
    return torch.fft.irfft2((fg[None] * ft.conj()).sum(dim=1), s=(rows, cols))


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

    def scores(
        self,
        goal_feats: torch.Tensor,
        template: torch.Tensor,
        angles: torch.Tensor,
        window: tuple[int, int, int, int] | None = None,
    ) -> torch.Tensor:
        """Match logits (R, G, G) of the template turned by each angle (only the ``window``'s
        cells, see ``correlate``)."""
        return correlate(goal_feats, turn(template, angles), window) * self.scale

    def forward(self, goal: torch.Tensor, current: torch.Tensor, row: int, col: int, angles: torch.Tensor):
        """(R, G, G) logits and the none logit, for one object."""
        return self.scores(self.goal_features(goal), self.template(current, row, col), angles), self.none_logit
