"""Oracle perception: the simulator's segmentation and object identities (privileged)."""

from __future__ import annotations

import numpy as np

from declutter.agents.base import Observation
from declutter.perception.base import Matcher, Segmenter, instance_ids


def _objects_only(seg: np.ndarray, bodies) -> np.ndarray:
    return np.where(np.isin(seg, list(bodies)), seg, -1).astype(np.int32)


class OracleSegmenter(Segmenter):
    """Instance ids are PyBullet body ids of the objects (table, bin and robot removed)."""

    name = "oracle"
    uses_ground_truth = True
    may_merge_objects = False

    def reset(self, ground_truth=None) -> None:
        if ground_truth is None:
            raise ValueError("the oracle segmenter needs ground truth")
        self.gt = ground_truth

    def segment_current(self, obs: Observation) -> np.ndarray:
        return _objects_only(self.gt.segmentation(obs), self.gt.world.objects)

    def segment_goal(self, obs: Observation) -> np.ndarray:
        return _objects_only(self.gt.episode.goal_image.segmentation, self.gt.world.objects)


class OracleMatcher(Matcher):
    """With oracle segmentation, an object keeps its body id in both images."""

    name = "oracle"

    def match(
        self, obs: Observation, current: np.ndarray, goal: np.ndarray, current_view=None
    ) -> dict[int, int | None]:
        goal_ids = set(instance_ids(goal))
        return {i: (i if i in goal_ids else None) for i in instance_ids(current)}
