"""SimGNN hyper-parameters (defaults follow Bai et al. 2019, sized for our scene graphs)."""

from __future__ import annotations

from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig


@dataclass(frozen=True)
class SimGNNConfig(JsonConfig):
    max_identities: int = 24  # distinct goal objects a graph pair may name (one-hot slots)
    gcn_dims: tuple[int, ...] = (64, 64, 32)
    tensor_neurons: int = 16  # neural tensor network slices
    bins: int = 16  # pairwise node-similarity histogram
    hidden: int = 32
    structure_features: bool = True  # per vertex: label also in the other graph, degree, isolated
    graph_features: bool = True  # to the head: vertex and edge counts of both graphs, shared labels

    @property
    def in_features(self) -> int:
        return self.max_identities + 2 + (3 if self.structure_features else 0)  # + robot, + non-target

    @property
    def graph_feature_dim(self) -> int:
        return 5 if self.graph_features else 0
