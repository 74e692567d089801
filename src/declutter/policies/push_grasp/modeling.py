"""PushGraspNet: one fully convolutional trunk, a PUSH head and a GRASP head, over rotations.

As in VPG, the heightmap is turned so that rotation ``k``'s push direction (or grasp closing
axis) lies along the grid's row axis, the trunk and heads see that turned map, and the two
Q-maps are turned back, so the network only ever learns one orientation of each primitive.
Grid convention: rows run along world +x, columns along +y, so yaw ``a`` points along
(row, col) = (cos a, sin a).

The paper's DenseNet-121 trunk takes ~10 s per decision on two CPU cores; the compact trunk
(stride 4, dilated residual blocks) takes a fraction of that and is chosen by config.
GroupNorm instead of BatchNorm: Q-learning trains on batches of one or two experiences.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from declutter.policies.pretrained import Pretrained
from declutter.policies.push_grasp.configuration import PushGraspConfig


def rotation_grid(angles: torch.Tensor, size: int, inverse: bool = False) -> torch.Tensor:
    """Sampling grids (N, size, size, 2) that turn a square map so that yaw ``angle`` lies
    along the row axis (``inverse``: turn it back)."""
    c, s = torch.cos(angles), torch.sin(angles)
    if inverse:
        s = -s
    zero = torch.zeros_like(c)
    # affine_grid maps output (x = col, y = row) to input coordinates: see the module docstring.
    theta = torch.stack([torch.stack([c, s, zero], -1), torch.stack([-s, c, zero], -1)], 1)
    return F.affine_grid(theta, [len(angles), 1, size, size], align_corners=False)


def _norm_relu(c: int) -> list[nn.Module]:
    return [nn.GroupNorm(min(8, c), c), nn.ReLU(inplace=True)]


class _Residual(nn.Module):
    def __init__(self, c: int, dilation: int):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(c, c, 3, padding=dilation, dilation=dilation, bias=False),
            *_norm_relu(c),
            nn.Conv2d(c, c, 3, padding=dilation, dilation=dilation, bias=False),
            nn.GroupNorm(min(8, c), c),
        )

    def forward(self, x):
        return F.relu(x + self.body(x))


def make_trunk(cfg: PushGraspConfig) -> nn.Module:
    """Stride-4 feature maps of ``cfg.width`` channels from the 5-channel input."""
    w = cfg.width
    if cfg.trunk == "tiny":
        return nn.Sequential(nn.Conv2d(cfg.in_channels, w, 3, stride=4, padding=1), *_norm_relu(w))
    return nn.Sequential(
        nn.Conv2d(cfg.in_channels, w // 2, 3, stride=2, padding=1, bias=False),
        *_norm_relu(w // 2),
        nn.Conv2d(w // 2, w // 2, 3, padding=1, bias=False),
        *_norm_relu(w // 2),
        nn.Conv2d(w // 2, w, 3, stride=2, padding=1, bias=False),
        *_norm_relu(w),
        _Residual(w, 1),
        _Residual(w, 2),
        _Residual(w, 4),
    )


def _head(cfg: PushGraspConfig) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cfg.width, cfg.head_width, 1), *_norm_relu(cfg.head_width), nn.Conv2d(cfg.head_width, 1, 1)
    )


class PushGraspNet(Pretrained, nn.Module):
    model_type = "push-grasp"
    config_class = PushGraspConfig

    def __init__(self, config: PushGraspConfig | None = None):
        super().__init__()
        self.config = cfg = config or PushGraspConfig()
        self.trunk = make_trunk(cfg)
        self.push_head = _head(cfg)
        self.grasp_head = _head(cfg)

    def forward(self, x: torch.Tensor, rotations: torch.Tensor) -> torch.Tensor:
        """Q-maps (N, 2, grid, grid) (channel 0 PUSH, 1 GRASP) for input maps ``x`` (N, 5, grid,
        grid) each turned by its rotation index in ``rotations`` (N,)."""
        cfg = self.config
        if x.ndim != 4 or x.shape[1:] != (cfg.in_channels, cfg.grid, cfg.grid):
            raise ValueError(f"expected input (N, {cfg.in_channels}, {cfg.grid}, {cfg.grid}), got {tuple(x.shape)}")
        size = cfg.grid + 2 * cfg.pad
        x = F.pad(x, (cfg.pad,) * 4)  # zeros: bare table, no target
        angles = rotations.to(x.dtype) * (2 * math.pi / cfg.rotations)
        x = F.grid_sample(x, rotation_grid(angles, size), mode="bilinear", align_corners=False)
        f = self.trunk(x)
        q = torch.cat([self.push_head(f), self.grasp_head(f)], dim=1)
        q = F.grid_sample(q, rotation_grid(angles, q.shape[-1], inverse=True), mode="bilinear", align_corners=False)
        q = F.interpolate(q, size=(size, size), mode="bilinear", align_corners=False)
        return q[:, :, cfg.pad : cfg.pad + cfg.grid, cfg.pad : cfg.pad + cfg.grid]

    @torch.no_grad()
    def q_maps(self, x: torch.Tensor) -> torch.Tensor:
        """All rotations of one input (1, 5, grid, grid): (2, rotations, grid, grid)."""
        k = self.config.rotations
        q = self(x.expand(k, -1, -1, -1), torch.arange(k))
        return q.transpose(0, 1)
