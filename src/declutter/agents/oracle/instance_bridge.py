"""Oracle adapter between perceived instances and the oracle grasper, which acts on bodies.

A graph sequencer fed by a learned (or geometric) segmenter ranks instance ids of its own
segmentation; the oracle grasper needs simulator bodies. This part reads the simulator's mask
of the same frame (privileged, hence an oracle part) and hands on, for every instance in rank
order, the object body covering most of it; instances over no object are dropped. A learned
grasper takes the instance mask itself instead.
"""

from __future__ import annotations

import numpy as np

from declutter.agents.base import Observation, Sequencer


class OracleBodyOfInstance(Sequencer):
    uses_ground_truth = True

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def reset(self, ground_truth=None) -> None:
        if ground_truth is None:
            raise ValueError("OracleBodyOfInstance is an oracle part and needs ground truth")
        self.gt = ground_truth
        self.inner.reset(ground_truth)

    @property
    def last(self) -> dict:
        return self.inner.last

    def order(self, obs: Observation) -> list[int]:
        ranked = self.inner.order(obs)
        truth = self.gt.segmentation(obs)
        objects = set(self.gt.world.objects)
        out: list[int] = []
        for i in ranked:
            bodies, counts = np.unique(truth[self.inner.image_mask(i)], return_counts=True)
            keep = [(c, int(b)) for b, c in zip(bodies, counts) if int(b) in objects]
            if keep:
                body = max(keep)[1]
                if body not in out:
                    out.append(body)
        return out
