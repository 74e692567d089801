"""What an agent sees and does, and the parts an agent is composed of.

Learned parts see :class:`Observation` only. Oracle parts are handed a
:class:`~declutter.agents.oracle.ground_truth.GroundTruth` at reset; nothing else reaches them.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

PRIMITIVES = ("grasp", "push", "place", "place_in_bin", "done")


@dataclass
class Observation:
    """Current and goal RGB-D from the same static camera, plus proprioception."""

    rgb: np.ndarray | None  # (480, 640, 3) uint8
    depth: np.ndarray | None  # (480, 640) float32 metres
    goal_rgb: np.ndarray
    goal_depth: np.ndarray
    intrinsics: np.ndarray  # (3, 3)
    extrinsics: np.ndarray  # (4, 4) camera-to-world
    holding: bool  # the finger gap shows something between the fingers
    step: int = 0
    # How the last primitive ended, as the robot's own sensing tells (``PrimitiveResult.reason``,
    # say "ik_failed": the arm could not reach it); None before the first.
    last_outcome: str | None = None


@dataclass
class Action:
    """One primitive. ``yaw`` is the gripper closing axis (grasp, place) or push direction."""

    primitive: str
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    z: float | None = None  # grasp: grasp-target height (None: the primitive's); place: let go this much higher (m)
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.primitive not in PRIMITIVES:
            raise ValueError(f"unknown primitive {self.primitive!r}; expected one of {PRIMITIVES}")


class Agent(ABC):
    """Gets an observation, returns one primitive."""

    name = "agent"
    needs_images = True  # False lets the runner skip rendering for agents that never look
    uses_ground_truth = False  # True only for oracle agents: the runner hands them GroundTruth

    def reset(self, ground_truth=None) -> None:
        """Start of an episode; ``ground_truth`` is given to oracle agents only."""

    @abstractmethod
    def act(self, obs: Observation) -> Action: ...


class Sequencer(ABC):
    """Chooses which object to move next; returns candidates, best first."""

    @abstractmethod
    def order(self, obs: Observation) -> list: ...


class Grasper(ABC):
    """Grasp (or, when no grasp fits, push) for the chosen object."""

    @abstractmethod
    def plan(self, obs: Observation, obj, allow_push: bool = False) -> Action | None: ...


class Placer(ABC):
    """Where the held object goes: its goal, a buffer, or the bin."""

    @abstractmethod
    def plan(self, obs: Observation) -> Action: ...


class ModularAgent(Agent):
    """An agent assembled from a sequencer, a grasper and a placer, each swappable."""

    def __init__(self, sequencer: Sequencer, grasper: Grasper, placer: Placer, name: str = "modular"):
        self.sequencer, self.grasper, self.placer, self.name = sequencer, grasper, placer, name
        parts = (sequencer, grasper, placer)
        self.needs_images = any(getattr(p, "needs_images", True) for p in parts)
        self.uses_ground_truth = any(getattr(p, "uses_ground_truth", False) for p in parts)
        self._grasped, self._placing = None, None

    def reset(self, ground_truth=None) -> None:
        for part in (self.sequencer, self.grasper, self.placer):
            if hasattr(part, "reset"):
                part.reset(ground_truth)
        self._grasped, self._placing = None, None  # the object in the hand; the place last planned for it

    def act(self, obs: Observation) -> Action:
        if obs.holding:
            action = self.placer.plan(obs)
            self._placing = action if action.primitive == "place" else None
            return action
        self._report_carried(obs)
        candidates = self.sequencer.order(obs)
        if getattr(self.grasper, "chooses_push", False):  # it weighs push against grasp itself
            for obj in candidates:
                action = self.grasper.plan(obs, obj, allow_push=True)
                if action is not None:
                    return self._grasping(obs, obj, action)
            return Action("done", info={"why": "nothing left to do" if not candidates else "no feasible action"})
        for obj in candidates:
            action = self.grasper.plan(obs, obj)
            if action is not None and action.primitive == "grasp":
                return self._grasping(obs, obj, action)
        for obj in candidates:  # nothing graspable: push the most urgent object loose
            action = self.grasper.plan(obs, obj, allow_push=True)
            if action is not None:
                return action
        return Action("done", info={"why": "nothing left to do" if not candidates else "no feasible action"})

    def _grasping(self, obs: Observation, obj, action: Action) -> Action:
        """A placer that works from pixels remembers what the robot saw as it grasped."""
        if action.primitive == "grasp" and hasattr(self.placer, "observe_grasp"):
            action = self.placer.observe_grasp(obs, obj, action) or action
        self._grasped = obj if action.primitive == "grasp" else None
        return action

    def _report_carried(self, obs: Observation) -> None:
        """After a place the robot itself reports done (``Observation.last_outcome``), tell the
        sequencer where it set the grasped object down, and whether the placer set it there
        because it found its goal taken (``Action.info["goal_taken"]``): its own move, not the
        simulator's state."""
        placing, obj = self._placing, self._grasped
        self._placing, self._grasped = None, None
        if placing is None or obj is None or obs.last_outcome != "ok":
            return
        if hasattr(self.sequencer, "observe_carried"):
            self.sequencer.observe_carried(obj, (placing.x, placing.y), bool(placing.info.get("goal_taken")))
