"""The learned grasper part: the push/grasp Q-network acting on the chosen object's mask.

It decides PUSH or GRASP itself (the best pixel over both heads), so the agent takes its
first candidate's action as it comes. A grasp that failed is not repeated at the same cells
and rotation until a grasp holds or a push is made (``FailedGraspMemory(by_place=True)``).
"""

from __future__ import annotations

from pathlib import Path

from declutter.agents.base import Action, Grasper, Observation
from declutter.agents.graspers.masks import MaskSource
from declutter.policies.push_grasp.policy import FailedGraspMemory, PushGraspPolicy

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "push_grasp"


class LearnedGrasper(Grasper):
    name = "learned"
    chooses_push = True
    needs_images = True

    def __init__(self, policy: PushGraspPolicy, masks: MaskSource, keep_clear: bool = True, centre: bool = True):
        self.policy, self.masks, self.keep_clear, self.centre = policy, masks, keep_clear, centre
        self.uses_ground_truth = masks.uses_ground_truth
        self.last: dict = {}

    @classmethod
    def from_pretrained(cls, masks: MaskSource, weights: str | Path | None = None) -> LearnedGrasper:
        folder = Path(weights) if weights else DEFAULT_WEIGHTS
        return cls(PushGraspPolicy.from_pretrained(folder), masks)

    def reset(self, ground_truth=None) -> None:
        self.masks.reset(ground_truth)
        self.memory = FailedGraspMemory(self.policy.cfg, by_place=True)

    def plan(self, obs: Observation, obj, allow_push: bool = True) -> Action | None:
        view = self.masks.view(obs, obj, self.policy.workspace)
        if not view.mask.any():
            return None
        self.memory.update(view.height, obs.holding, unreachable=obs.last_outcome == "ik_failed")
        d = self.policy.decide(
            view.color,
            view.height,
            view.mask,
            exclude=self.memory.excluded(obj),
            keep_clear=self.keep_clear,
            centre=self.centre,
            failed=self.memory.failed,
        )
        if d.primitive == "push" and not allow_push:
            return None
        self.memory.grasped(obj, d, view.height)
        self.last = d.to_dict()
        info = {"object": obj, "q": d.q, "rotation": d.rotation}
        return Action(d.primitive, d.x, d.y, d.yaw, d.z, info=info)
