"""The learned grasper part: the push/grasp Q-network acting on the chosen object's mask.

It decides PUSH or GRASP itself (the best pixel over both heads), so the agent takes its
first candidate's action as it comes. A grasp that failed on a scene that then barely
changed is not repeated at the same cells and rotation (a real robot sees the same failure).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from declutter.agents.base import Action, Grasper, Observation
from declutter.agents.graspers.masks import MaskSource, target_view
from declutter.policies.push_grasp.policy import PushGraspPolicy

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "push_grasp"
CHANGED_HEIGHT, CHANGED_CELLS = 0.01, 300  # the training's test for a changed scene
EXCLUDE_RADIUS = 3  # network cells around a failed grasp not to try again


class LearnedGrasper(Grasper):
    name = "learned"
    chooses_push = True
    needs_images = True

    def __init__(self, policy: PushGraspPolicy, masks: MaskSource):
        self.policy, self.masks = policy, masks
        self.uses_ground_truth = masks.uses_ground_truth
        self.last: dict = {}

    @classmethod
    def from_pretrained(cls, masks: MaskSource, weights: str | Path | None = None) -> LearnedGrasper:
        folder = Path(weights) if weights else DEFAULT_WEIGHTS
        return cls(PushGraspPolicy.from_pretrained(folder), masks)

    def reset(self, ground_truth=None) -> None:
        self.masks.reset(ground_truth)
        self._pending = None  # (object, decision, heightmap) of the last grasp
        self._exclude: dict = {}

    def plan(self, obs: Observation, obj, allow_push: bool = True) -> Action | None:
        view = target_view(obs, self.masks.image_mask(obs, obj), self.policy.workspace)
        if not view.mask.any():
            return None
        self._remember_failure(obs, obj, view.height)
        d = self.policy.decide(view.color, view.height, view.mask, exclude=self._exclude.get(obj))
        if d.primitive == "push" and not allow_push:
            return None
        self._pending = (obj, d, view.height) if d.primitive == "grasp" else None
        self.last = d.to_dict()
        info = {"object": obj, "q": d.q, "rotation": d.rotation}
        return Action(d.primitive, d.x, d.y, d.yaw, d.z, info=info)

    def _remember_failure(self, obs: Observation, obj, height: np.ndarray) -> None:
        if self._pending is None or obs.holding:
            self._pending = None
            return
        prev_obj, d, prev_height = self._pending
        self._pending = None
        if int((np.abs(height - prev_height) > CHANGED_HEIGHT).sum()) > CHANGED_CELLS:
            self._exclude.pop(prev_obj, None)  # the scene moved: every grasp is worth a new look
            return
        cfg = self.policy.cfg
        ex = self._exclude.setdefault(prev_obj, np.zeros((2, cfg.rotations, cfg.grid, cfg.grid), dtype=bool))
        r = EXCLUDE_RADIUS
        rows, cols = slice(max(d.row - r, 0), d.row + r + 1), slice(max(d.col - r, 0), d.col + r + 1)
        for rot in (d.rotation, (d.rotation + cfg.rotations // 2) % cfg.rotations):
            ex[1, rot, rows, cols] = True
