"""SimGNN hyper-parameters (defaults follow Bai et al. 2019, sized for our scene graphs)."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class SimGNNConfig:
    max_identities: int = 24  # distinct goal objects a graph pair may name (one-hot slots)
    gcn_dims: tuple[int, ...] = (64, 32, 16)
    tensor_neurons: int = 16  # neural tensor network slices
    bins: int = 16  # pairwise node-similarity histogram
    hidden: int = 16

    @property
    def in_features(self) -> int:
        return self.max_identities + 2  # + robot, + non-target

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SimGNNConfig:
        known = set(cls.__dataclass_fields__)
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown SimGNN config keys {sorted(unknown)}")
        d = dict(d)
        if "gcn_dims" in d:
            d["gcn_dims"] = tuple(d["gcn_dims"])
        return cls(**d)
