"""Privileged access for oracle parts: the world's true state and the episode's goals."""

from __future__ import annotations

import numpy as np

from declutter.simulation.robot import FINGER_JOINTS
from declutter.simulation.world import World
from declutter.tasks import footprint as fp
from declutter.tasks.metrics import target_done
from declutter.tasks.scene import Episode, blocks


class GroundTruth:
    def __init__(self, world: World, episode: Episode):
        self.world, self.episode = world, episode
        self.image = None  # the frame the current observation was rendered from, set by the runner

    def segmentation(self, obs=None) -> np.ndarray:
        """The simulator's body-id mask of the current frame (rendered afresh if none was kept)."""
        if self.image is None:
            self.image = self.world.render()
        return self.image.segmentation

    def active(self) -> list[int]:
        """Objects that may still need a move: not fallen off the table, and not a non-target
        already in the bin. A target that strayed (into the bin, off the workspace) stays, so
        the oracle goes back for it; the grasper's reachability check decides what it can do."""
        w, ep = self.world, self.episode
        return [b for b in ep.bodies if not w.lost(b) and (self.is_target(b) or not w.in_bin(b))]

    def is_target(self, body: int) -> bool:
        return body in self.episode.goal_poses

    def done(self, body: int) -> bool:
        return target_done(self.world, self.episode, body)

    def goal_blockers(self, target: int) -> list[int]:
        """Objects on ``target``'s goal that will move. A target already done stays where it is,
        so its slight overlap with a neighbouring goal (goals never overlap) blocks nothing."""
        return [
            b
            for b in self.active()
            if b != target and not (self.is_target(b) and self.done(b)) and blocks(self.world, self.episode, b, target)
        ]

    def points(self, body: int) -> np.ndarray:
        return self.world.surface_points(body)

    def cells(self, body: int, dilate: int = 0) -> np.ndarray:
        return fp.cells_of_points(self.points(body), dilate)

    def held_body(self) -> int | None:
        """The object touching both fingers (or one finger, failing that)."""
        robot = self.world.robot
        touching = {j: set() for j in FINGER_JOINTS}
        for c in self.world.p.getContactPoints(bodyA=robot.body):
            if c[3] in touching and c[2] in self.world.objects:
                touching[c[3]].add(c[2])
        both = touching[FINGER_JOINTS[0]] & touching[FINGER_JOINTS[1]]
        either = touching[FINGER_JOINTS[0]] | touching[FINGER_JOINTS[1]]
        pick = both or either
        return min(pick) if pick else None
