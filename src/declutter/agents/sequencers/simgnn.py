"""The learned scorer: SimGNN similarity of each reduced scene graph to the goal graph."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from declutter.agents.sequencers.graph import GraphScorer
from declutter.graphs.scene_graph import SceneGraph


class SimGNNScorer(GraphScorer):
    name = "simgnn"

    def __init__(self, weights: str | Path):
        from declutter.policies.simgnn import SimGNN

        self.model = SimGNN.from_pretrained(weights)

    def score(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        """On one thread (tiny batches: threads cost more than they save), and only here: set
        for the whole process, as it was before session 41, it kept the grasp and segmentation
        networks of a lone evaluation worker off the second core."""
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return self.model.similarity(graphs, goal)
        finally:
            torch.set_num_threads(threads)
