"""SimGNN hyper-parameters (defaults follow Bai et al. 2019, sized for our scene graphs)."""

from __future__ import annotations

from dataclasses import dataclass

from declutter.policies.pretrained import JsonConfig
from declutter.policies.simgnn.alignment import NODE_FEATURES, PAIR_FEATURES, STAR_FEATURES


@dataclass(frozen=True)
class SimGNNConfig(JsonConfig):
    max_identities: int = 24  # distinct goal objects a graph pair may name (one-hot slots)
    gcn_dims: tuple[int, ...] = (128, 128, 64)
    tensor_neurons: int = 32  # neural tensor network slices
    bins: int = 16  # pairwise node-similarity histogram
    hidden: int = 64
    structure_features: bool = True  # per vertex: label also in the other graph, degree, isolated
    graph_features: bool = True  # to the head: vertex and edge counts of both graphs, shared labels
    # Per vertex: what a quick mapping (the exact solver's first upper bound) does to it; to
    # the head: that mapping's cost and a lower bound (policies/simgnn/alignment.py).
    alignment_features: bool = True
    # The output is a correction to that mapping's similarity (its logit is added), so the
    # network starts from the bound and learns how far below it the exact distance lies.
    bound_skip: bool = True
    # Messages across the pair along the alignment's mapping at every GCN layer (in the spirit
    # of graph matching networks): a vertex sees what its image's neighbourhood looks like, so
    # the network can count the edges the mapping keeps and loses further than one hop.
    cross_messages: bool = False
    # To the head: the star lower bound (``graphs.ged.star_lower_bound``) beside the other two.
    star_bound: bool = False

    @classmethod
    def from_dict(cls, d: dict):
        # Configs saved before the alignment features existed (session 9's weights) lack the
        # keys; their models were built without them.
        return super().from_dict(
            {"alignment_features": False, "bound_skip": False, "cross_messages": False, "star_bound": False, **d}
        )

    def __post_init__(self):
        if self.bound_skip and not self.alignment_features:
            raise ValueError("bound_skip adds the alignment's bound: it needs alignment_features")
        if self.star_bound and not self.alignment_features:
            raise ValueError("star_bound comes with the alignment: it needs alignment_features")
        if self.cross_messages and not self.alignment_features:
            raise ValueError("cross_messages follow the alignment's mapping: they need alignment_features")

    @property
    def in_features(self) -> int:
        extra = (3 if self.structure_features else 0) + (NODE_FEATURES if self.alignment_features else 0)
        return self.max_identities + 2 + extra  # + robot, + non-target

    @property
    def structure_dim(self) -> int:
        return 3 if self.structure_features else 0

    @property
    def graph_feature_dim(self) -> int:
        return (
            self._size_features
            + (PAIR_FEATURES if self.alignment_features else 0)
            + (STAR_FEATURES if self.star_bound else 0)
        )

    @property
    def _size_features(self) -> int:
        return 5 if self.graph_features else 0

    @property
    def bound_similarity_column(self) -> int:
        """Where the upper bound's similarity lies among the graph features (``graph_features``
        puts the sizes first, then ``Alignment.pair_features``)."""
        return self._size_features + 2
