"""The picking task of the push/grasp benchmark and of its training: a named target in a pile.

Piles come from the benchmark's own scene sampler (its start scenes, one target), so a
sparse pile looks like a ``rot-sel`` start and a dense one like a ``rot-clutter-sel`` start.
The task owns its success check: the object between the fingers is the target.
"""

from __future__ import annotations

import numpy as np

from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.simulation.camera import CameraImage
from declutter.simulation.heightmap import project_label_map
from declutter.simulation.objects import ObjectModel
from declutter.simulation.world import World
from declutter.tasks.scene import Episode, SceneSampler
from declutter.tasks.settings import TaskSetting

PILES: dict[str, TaskSetting] = {
    "sparse": TaskSetting("pick-sparse", (3, 7), (1, 1), max_steps=10),
    "dense": TaskSetting("pick-dense", (16, 20), (1, 1), clutter=True, max_steps=10),
}


def get_pile(name: str) -> TaskSetting:
    if name not in PILES:
        raise ValueError(f"unknown clutter {name!r}; choose from {', '.join(PILES)}")
    return PILES[name]


class PickTask:
    """One pile at a time in ``world``; ``target`` is the body to pick."""

    def __init__(self, world: World, pile: TaskSetting, pool: list[ObjectModel]):
        self.world, self.pile, self.pool = world, pile, pool
        self.episode: Episode | None = None
        self.target: int | None = None

    def reset(self, seed: int, index: int) -> Episode:
        self.episode = SceneSampler(self.world, self.pile, self.pool).sample(seed, index)
        self.target = self.episode.targets[0]
        return self.episode

    def on_table(self) -> list[int]:
        """Objects still in the workspace (not picked, not fallen, not in the bin)."""
        w = self.world
        return [b for b in w.objects if not w.lost(b) and w.in_workspace(b) and not w.in_bin(b)]

    def retarget(self, rng: np.random.Generator) -> int | None:
        """A new random target among the objects left on the table (training only)."""
        left = self.on_table()
        self.target = int(left[int(rng.integers(len(left)))]) if left else None
        return self.target

    def target_mask(self, image: CameraImage) -> np.ndarray:
        """The target's cells on the workspace heightmap, from the simulator's mask (privileged:
        training labels and the oracle mask source only)."""
        ws = self.world.cfg.workspace
        labels = project_label_map(image.segmentation, image.depth, image.intrinsics, image.extrinsics, ws)
        return labels == self.target

    def held_body(self) -> int | None:
        return GroundTruth(self.world, self.episode).held_body()

    def target_available(self) -> bool:
        return self.target is not None and self.target in self.on_table()
