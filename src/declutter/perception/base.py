"""Segmenter and matcher interfaces shared by the oracle and learned perception.

A segmentation is an (H, W) int32 image of instance ids, -1 where no object is. Ids are
arbitrary and local to one image; the matcher says which current instance is which goal one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from declutter.agents.base import Observation


class Segmenter(ABC):
    name = "segmenter"
    uses_ground_truth = False
    # Whether one instance may hold two touching objects (the sequencer then splits a placed
    # instance's spill off); the simulator's masks never do.
    may_merge_objects = True
    # Instances of the last current image that lie off the workspace but within the arm's reach
    # (ids 0..m-1, -1 elsewhere; see ``inputs.split_by_workspace``), for a segmenter that keeps them.
    last_strays: np.ndarray | None = None
    top_split = False  # see ``ImageSegmenter``

    def reset(self, ground_truth=None) -> None:
        """Start of an episode; oracle segmenters get ground truth here."""

    @abstractmethod
    def segment_current(self, obs: Observation) -> np.ndarray: ...

    @abstractmethod
    def segment_goal(self, obs: Observation) -> np.ndarray: ...


class Matcher(ABC):
    name = "matcher"
    uses_ground_truth = False

    def reset(self, ground_truth=None) -> None:
        """Start of an episode."""

    @abstractmethod
    def match(
        self, obs: Observation, current: np.ndarray, goal: np.ndarray, current_view=None
    ) -> dict[int, int | None]:
        """For every current instance id, the goal instance id it is, or None (a non-target).
        ``current_view``: the current image and ``current`` already projected top-down
        (a ``TopDownScene``), if the caller has it."""

    def pair_leftovers(self, leftovers: list[int], goals: list[int]) -> dict[int, int]:
        """A looser second pairing, from the last :meth:`match`, of current instances it left
        unpaired with goal instances nothing fills (see ``graphs.perceived.perceive``: asked only
        once every paired object is placed). None by default: a matcher that is sure pairs all."""
        return {}

    def score_new_instances(self, labels: np.ndarray, ids: list[int]) -> None:
        """Score instances the caller cut out of the last :meth:`match`'s top-down labels
        (``labels``, with the new ``ids``) against the goal, so that :meth:`pair_leftovers`
        can pair them too. Nothing to do by default."""

    def observe_pairing(self, labels: np.ndarray, match: dict[int, int | None]) -> None:
        """The caller's final pairing of the last :meth:`match`'s frame (``labels``: its
        top-down instance map), for a matcher that keeps unmoved objects' pairings."""

    def observe_carried(self, instance: int, cell: tuple[int, int]) -> None:
        """The robot carried ``instance`` of the last observed pairing and set it down over the
        top-down grid ``cell`` (row, col): what the robot knows of its own move, for a matcher that
        tracks objects whose look changed. Nothing to do by default."""

    def pair_new_instances(self, match: dict[int, int | None], new: list[int], keep: set[int]) -> dict[int, int | None]:
        """``match`` with each of the ``new`` instances (scored by :meth:`score_new_instances`)
        paired with the goal it resembles most, if it resembles it more than what is paired with
        it now; goals of ``keep`` (placed objects) stay theirs. Unchanged by default."""
        return match

    def outclaimed_goal(self, instance: int, match: dict[int, int | None], keep: set[int]) -> int | None:
        """The goal that unpaired ``instance`` of the last pairing (``match``) looks more like
        than anything paired with it does, if any; goals of ``keep`` (placed objects) stay
        theirs. None by default: the pairing stands."""
        return None

    def observe_claim(self, instance: int, goal: int) -> None:
        """The caller gave ``goal`` to ``instance`` of the last observed pairing, and took it
        from what was paired with it: the next :meth:`match` starts from that pairing."""


def instance_ids(segmentation: np.ndarray) -> list[int]:
    return [int(i) for i in np.unique(segmentation) if i >= 0]


def pixels_by_instance(labels: np.ndarray) -> dict[int, np.ndarray]:
    """Ascending flat indices of each instance's pixels (ids >= 0, in id order), from one stable
    sort instead of a comparison of the whole image per instance."""
    flat = labels.ravel()
    seen = np.flatnonzero(flat >= 0)
    order = seen[np.argsort(flat[seen], kind="stable")]
    ids, start = np.unique(flat[order], return_index=True)
    return {int(i): group for i, group in zip(ids, np.split(order, start[1:]))}


class ImageSegmenter(Segmenter):
    """A segmenter that sees pixels only: one ``segment`` for both images, the goal's result
    kept for the episode (the goal image never changes), objects off the workspace dropped."""

    def __init__(self, workspace_bounds: np.ndarray | None = None, top_split: bool = False):
        """``top_split``: which instances lie on the workspace is told by their top surface
        (``inputs.split_by_workspace``); with it, graspers move their grid over objects near its
        edge (``MaskSource.edge_band``) and a graph sequencer brings strays back before it moves
        unpaired objects while a goal is unfilled. ``--segmenter learned-edge``, the learned agent's."""
        from declutter.simulation.heightmap import WorkspaceConfig

        self.bounds = WorkspaceConfig().bounds if workspace_bounds is None else workspace_bounds
        self.top_split = top_split
        self._goal: tuple = (None, None)

    def reset(self, ground_truth=None) -> None:
        self._goal = (None, None)
        self.last_strays = None

    @abstractmethod
    def segment_image(self, rgb: np.ndarray, depth: np.ndarray, intrinsics: np.ndarray, extrinsics) -> np.ndarray:
        """(H, W) int32 instance ids, -1 for background."""

    def segment(self, rgb, depth, intrinsics, extrinsics) -> np.ndarray:
        return self._split(rgb, depth, intrinsics, extrinsics)[0]

    def _split(
        self, rgb, depth, intrinsics, extrinsics, top_split: bool | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        from declutter.perception.inputs import check_rgbd, split_by_workspace

        rgb, depth = check_rgbd(rgb, depth)
        labels = self.segment_image(rgb, depth, intrinsics, extrinsics)
        top = self.top_split if top_split is None else top_split
        return split_by_workspace(labels, depth, intrinsics, extrinsics, self.bounds, top_split=top)

    def segment_current(self, obs: Observation) -> np.ndarray:
        if obs.rgb is None or obs.depth is None:
            raise ValueError("this observation carries no current image to segment")
        labels, self.last_strays = self._split(obs.rgb, obs.depth, obs.intrinsics, obs.extrinsics)
        return labels

    def segment_goal(self, obs: Observation) -> np.ndarray:
        key = hash(obs.goal_depth.tobytes())
        if self._goal[0] != key:
            # Goal objects stand on the workspace, so the goal image keeps the 2 cm rule: judged
            # by its top surface, a spoon whose goal lay 3.6 cm inside the edge was cut from the
            # goal, and the spoon went to the bin (rot episode 49, learned-edge, session 39).
            labels, _ = self._split(obs.goal_rgb, obs.goal_depth, obs.intrinsics, obs.extrinsics, top_split=False)
            self._goal = (key, labels)
        return self._goal[1]
