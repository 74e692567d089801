"""The learned scorer: SimGNN similarity of each reduced scene graph to the goal graph."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from declutter.agents.sequencers.graph import GraphScorer
from declutter.graphs.scene_graph import SceneGraph


class SimGNNScorer(GraphScorer):
    name = "simgnn"

    def __init__(self, weights: str | Path):
        import torch

        from declutter.policies.simgnn import SimGNN

        torch.set_num_threads(1)  # tiny batches: threads cost more than they save
        self.model = SimGNN.from_pretrained(weights)

    def similarity(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        # Taking out one of several interchangeable objects (isolated non-targets) leaves the
        # same labelled graph: score it once (its alignment is most of the cost).
        keys = [(tuple(map(str, g.labels)), g.adjacency.tobytes()) for g in graphs]
        first = {k: n for n, k in reversed(list(enumerate(keys)))}
        unique = sorted(set(first.values()))
        scores = dict(zip(unique, self.model.similarity([graphs[n] for n in unique], goal)))
        return np.array([scores[first[k]] for k in keys], dtype=float)
