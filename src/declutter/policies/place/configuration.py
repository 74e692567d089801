"""PlaceNet hyper-parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig


@dataclass(frozen=True)
class PlaceConfig(JsonConfig):
    input_stride: int = 2  # 2 mm heightmap cells pooled to 4 mm network cells
    grid: int = 128
    crop: int = 49  # template side in network cells (19.6 cm), odd so the grasp cell is its centre
    features: int = 8
    # The height map itself joins the learned features (one channel more): the geometric match
    # of shapes, which alone turns templates to within a few degrees, is there from the start.
    height_feature: bool = True
    widths: tuple[int, ...] = (16, 32)
    rotations: int = 16  # training rotations over a full turn
    inference_rotations: int = 36  # finer at inference: a 10 degree step
    height_scale: float = 10.0
    occupancy_weight: float = 2.0  # score units per occupied template cell (see policy.py)

    def __post_init__(self):
        if self.crop % 2 == 0:
            raise ValueError("crop must be odd: the grasp cell is the template's centre, and turns pivot on it")

    def angles(self, n: int | None = None) -> list[float]:
        n = n or self.rotations
        return [2 * math.pi * k / n for k in range(n)]
