"""Scripted top-down grasp from ground-truth geometry (oracle): the finger-axis search.

Why: the oracle is the upper bound of what the robot layer allows, so it searches grasp
yaws and offsets over the object's true surface points and rejects grasps whose fingers or
hand would hit a neighbour. Learned parts never call this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from declutter.simulation.gripper import (
    HAND_HALF_LENGTH,
    WRIST_RADIUS,
    gripper_frame,
    gripper_hits,
)
from declutter.simulation.robot import FINGERTIP_BELOW_TARGET

__all__ = ["GraspCandidate", "gripper_hits", "plan_grasps"]

MAX_WIDTH = 0.072  # widest span the 8 cm opening closes on reliably
FINGER_HALF_DEPTH = 0.012  # half the finger pad: the slab of the object the fingers close on


@dataclass(frozen=True)
class GraspCandidate:
    x: float
    y: float
    yaw: float  # closing-axis direction
    z: float  # grasp-target height
    width: float
    score: float


def plan_grasps(
    target: np.ndarray, obstacles: np.ndarray, center: np.ndarray, n_yaws: int = 24
) -> list[GraspCandidate]:
    """Collision-free grasps on ``target`` points (N, 3, world), best first.

    ``obstacles`` are the surface points of every other object; ``center`` is the target's
    centre of mass (x, y): slabs near it are preferred so the object hangs level.
    """
    out: list[GraspCandidate] = []
    if len(target) == 0:
        return out
    top = float(target[:, 2].max())
    # Only points the gripper could touch matter: within its reach of any grasp on the target.
    reach = float(np.linalg.norm(target[:, :2] - center, axis=1).max()) + max(HAND_HALF_LENGTH, WRIST_RADIUS) + 0.03
    if len(obstacles):
        obstacles = obstacles[np.linalg.norm(obstacles[:, :2] - center, axis=1) < reach]
    for yaw in np.arange(n_yaws) * math.pi / n_yaws:
        tu = gripper_frame(target[:, :2], center, yaw)
        for v0 in (0.0, -0.012, 0.012, -0.025, 0.025):
            slab = np.abs(tu[:, 1] - v0) < FINGER_HALF_DEPTH
            if slab.sum() < 3:
                continue
            su, sz = tu[slab, 0], target[slab, 2]
            width = float(su.max() - su.min())
            if width > MAX_WIDTH:
                continue
            u0 = 0.5 * (su.max() + su.min())
            slab_top = float(sz.max())
            tip = max(0.003, slab_top - 0.035, 0.5 * slab_top - 0.004)
            if gripper_hits(obstacles, center, yaw, u0, v0, tip) or gripper_hits(
                target, center, yaw, u0, v0, tip, math.inf
            ):
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            gx, gy = center[0] + u0 * c - v0 * s, center[1] + u0 * s + v0 * c
            score = -width - 2.0 * abs(v0) - 0.5 * abs(u0) - 0.1 * max(0.0, top - slab_top)
            out.append(GraspCandidate(gx, gy, float(yaw), tip + FINGERTIP_BELOW_TARGET, width, score))
    out.sort(key=lambda g: -g.score)
    return out
