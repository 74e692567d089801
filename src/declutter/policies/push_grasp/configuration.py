"""PushGraspNet hyper-parameters: input grid, rotations and a swappable trunk."""

from __future__ import annotations

import math
from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig

TRUNKS = ("compact", "tiny")


@dataclass(frozen=True)
class PushGraspConfig(JsonConfig):
    # The 2 mm workspace heightmap (256 x 256) is pooled by ``input_stride`` to the network grid:
    # 4 mm cells keep 16 rotations of both heads inside the 300 ms budget on two CPU cores.
    input_stride: int = 2
    grid: int = 128  # network cells per side after pooling
    pad: int = 24  # cells of table added around the grid so rotated corners stay in view
    rotations: int = 16  # over a full turn: push directions; grasps repeat after half a turn
    trunk: str = "compact"  # see ``TRUNKS``; "tiny" is for tests
    width: int = 48
    head_width: int = 32
    height_scale: float = 10.0  # metres to network units: a 10 cm object reads as 1.0

    def __post_init__(self):
        if self.trunk not in TRUNKS:
            raise ValueError(f"unknown trunk {self.trunk!r}; choose from {', '.join(TRUNKS)}")
        if self.rotations % 2:
            raise ValueError("rotations must be even: a grasp at yaw and yaw + pi is the same grasp")

    @property
    def in_channels(self) -> int:
        return 5  # colour (3), height, target mask

    def angle(self, k: int) -> float:
        """World yaw (radians) of rotation ``k``: push direction, or grasp closing axis."""
        return 2 * math.pi * k / self.rotations
