"""MatchNet hyper-parameters."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class MatchNetConfig:
    crop_cells: int = 128  # heightmap cells (2 mm) around the object centroid: 25.6 cm
    crop_stride: int = 2  # the network sees the crop at 4 mm per pixel (64 x 64)
    widths: tuple[int, ...] = (32, 48, 64, 96)
    embedding: int = 64
    temperature: float = 0.1
    min_similarity: float = 0.2  # a goal instance matched below this is left unmatched

    @property
    def in_channels(self) -> int:
        return 5  # RGB, height, mask

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> MatchNetConfig:
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown MatchNet config keys {sorted(unknown)}")
        d = dict(d)
        if "widths" in d:
            d["widths"] = tuple(d["widths"])
        return cls(**d)
