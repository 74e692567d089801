"""MatchNet hyper-parameters."""

from __future__ import annotations

from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig


@dataclass(frozen=True)
class MatchNetConfig(JsonConfig):
    crop_cells: int = 128  # heightmap cells (2 mm) around the object centroid: 25.6 cm
    crop_stride: int = 2  # the network sees the crop at 4 mm per pixel (64 x 64)
    widths: tuple[int, ...] = (32, 48, 64, 96)
    embedding: int = 64
    temperature: float = 0.1
    min_similarity: float = 0.2  # a goal instance matched below this is left unmatched

    @property
    def in_channels(self) -> int:
        return 5  # RGB, height, mask
