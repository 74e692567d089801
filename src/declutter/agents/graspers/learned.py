"""The learned grasper part: the push/grasp Q-network acting on the chosen object's mask.

It decides PUSH or GRASP itself (the best pixel over both heads), so the agent takes its
first candidate's action as it comes. A grasp that failed is not repeated at the same cells
and rotation until a grasp holds or a push is made (``FailedGraspMemory(by_place=True)``).
An object off the workspace is acted on through the same grid moved over it
(``MaskSource.view_reaching``); each grid has its own memory, since memories are in cells.
"""

from __future__ import annotations

from pathlib import Path

from declutter.agents.arm_model import ArmModel
from declutter.agents.base import Action, Grasper, Observation
from declutter.agents.graspers.masks import MaskSource
from declutter.policies.push_grasp.policy import FailedGraspMemory, PushGraspPolicy
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap

DEFAULT_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "push_grasp"


class LearnedGrasper(Grasper):
    name = "learned"
    chooses_push = True
    needs_images = True

    def __init__(
        self,
        policy: PushGraspPolicy,
        masks: MaskSource,
        keep_clear: bool = True,
        centre: bool = True,
        reach_off_workspace: bool = True,
        arm: ArmModel | None = None,
    ):
        self.policy, self.masks, self.keep_clear, self.centre = policy, masks, keep_clear, centre
        self.arm = arm  # the agent's model of its arm: candidates out of its reach are passed over
        self.reach_off_workspace = reach_off_workspace
        self.uses_ground_truth = masks.uses_ground_truth
        self.last: dict = {}

    @classmethod
    def from_pretrained(
        cls, masks: MaskSource, weights: str | Path | None = None, arm: ArmModel | None = None
    ) -> LearnedGrasper:
        """``arm``: the agent's arm model, shared with its other parts (default: its own)."""
        folder = Path(weights) if weights else DEFAULT_WEIGHTS
        return cls(PushGraspPolicy.from_pretrained(folder), masks, arm=arm or ArmModel())

    def reset(self, ground_truth=None) -> None:
        self.masks.reset(ground_truth)
        self.memories: dict[WorkspaceConfig, FailedGraspMemory] = {}
        self._last_grid: WorkspaceConfig | None = None  # the grid of the last decision

    def _memory(self, grid: WorkspaceConfig) -> FailedGraspMemory:
        if grid not in self.memories:
            self.memories[grid] = FailedGraspMemory(self.policy.cfg, by_place=True)
        return self.memories[grid]

    def plan(self, obs: Observation, obj, allow_push: bool = True) -> Action | None:
        home = self.policy.workspace
        if self.reach_off_workspace:
            view, grid = self.masks.view_reaching(obs, obj, home)
        else:
            view, grid = self.masks.view(obs, obj, home), home
        self._remember_last(obs, view.height, grid)
        if not view.mask.any():
            return None
        memory = self._memory(grid)
        d = self.policy.decide(
            view.color,
            view.height,
            view.mask,
            exclude=memory.excluded(obj),
            keep_clear=self.keep_clear,
            centre=self.centre,
            failed=memory.failed,
            workspace=None if grid == home else grid,
            reaches=None if self.arm is None else self._reaches,
        )
        if d.primitive == "push" and not allow_push:
            return None
        memory.grasped(obj, d, view.height)
        self._last_grid = grid
        self.last = d.to_dict()
        info = {"object": obj, "q": d.q, "rotation": d.rotation, "thin": d.thin}
        if d.crowded:
            info["crowded"] = True
        if grid != home:
            info["grid_centre"] = grid.center
        return Action(d.primitive, d.x, d.y, d.yaw, d.z, info=info)

    def _reaches(self, d) -> bool:
        if d.primitive == "push":
            return self.arm.reaches_push(d.x, d.y, d.yaw)
        return self.arm.reaches_grasp(d.x, d.y, d.yaw, d.z)

    def _remember_last(self, obs: Observation, height, grid: WorkspaceConfig) -> None:
        """Tell the last decision's memory how it went, from a heightmap on its own grid. When
        one memory forgets (a grasp held, a push changed the scene), all do."""
        last = self._last_grid
        if last is None or self._memory(last).pending is None:
            return
        if last != grid:
            height = project_heightmap(obs.rgb, obs.depth, obs.intrinsics, obs.extrinsics, last)[1]
        if self._memory(last).update(height, obs.holding, unreachable=obs.last_outcome == "ik_failed"):
            for other in self.memories.values():
                other.forget()
