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
    def match(self, obs: Observation, current: np.ndarray, goal: np.ndarray) -> dict[int, int | None]:
        """For every current instance id, the goal instance id it is, or None (a non-target)."""


def instance_ids(segmentation: np.ndarray) -> list[int]:
    return [int(i) for i in np.unique(segmentation) if i >= 0]
