"""Scripted top-down grasp from ground-truth geometry (oracle): the finger-axis search.

Why: the oracle is the upper bound of what the robot layer allows, so it searches grasp
yaws and offsets over the object's true surface points and rejects grasps whose fingers or
hand would hit a neighbour. Learned parts never call this.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from declutter.simulation.robot import FINGERTIP_BELOW_TARGET

MAX_WIDTH = 0.072  # widest span the 8 cm opening closes on reliably
FINGER_HALF_DEPTH = 0.012  # half the finger pad: the slab of the object the fingers close on
# Keep-out boxes around the open gripper, in the grasp frame (u: closing axis, v: across it),
# heights above the fingertips; from the Panda links' bounding boxes (``panda.urdf``).
FINGER_INNER, FINGER_OUTER, FINGER_CLEAR_DEPTH = 0.040, 0.070, 0.015
HAND_HALF_LENGTH, HAND_HALF_DEPTH, HAND_ABOVE_TIPS = 0.11, 0.038, 0.044
WRIST_RADIUS, WRIST_ABOVE_TIPS = 0.125, 0.108  # link 7's flange and link 6 above it


@dataclass(frozen=True)
class GraspCandidate:
    x: float
    y: float
    yaw: float  # closing-axis direction
    z: float  # grasp-target height
    width: float
    score: float


def _frame(points_xy: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    d = points_xy - origin
    return np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)  # (u, v)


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
        tu = _frame(target[:, :2], center, yaw)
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


def gripper_hits(
    points: np.ndarray, center, yaw: float, u0: float, v0: float, tip: float, finger_outer: float = FINGER_OUTER
) -> bool:
    """Whether any point lies inside the open fingers, the hand or the wrist of a top-down gripper.

    The gripper sits at ``center`` + (u0, v0) in the frame turned by ``yaw``, fingertips at ``tip``.
    For the grasped object itself ``finger_outer`` is infinite: an object reaching past a finger
    within its slab encloses it (a padlock's shackle), and the finger stays hooked on release.
    """
    if len(points) == 0:
        return False
    uv = _frame(points[:, :2], np.asarray(center), yaw)
    du, dv, z = np.abs(uv[:, 0] - u0), np.abs(uv[:, 1] - v0), points[:, 2]
    fingers = (du > FINGER_INNER) & (du < finger_outer) & (dv < FINGER_CLEAR_DEPTH) & (z > tip + 0.002)
    hand = (du < HAND_HALF_LENGTH) & (dv < HAND_HALF_DEPTH) & (z > tip + HAND_ABOVE_TIPS)
    wrist = (du**2 + dv**2 < WRIST_RADIUS**2) & (z > tip + WRIST_ABOVE_TIPS)
    return bool(fingers.any() or hand.any() or wrist.any())
