"""The open Panda gripper's keep-out volume, for checking a top-down grasp or place pose
against points (the simulator's, for oracles; a heightmap's, for learned parts).

Boxes in the gripper frame (u: closing axis, v: across it), heights above the fingertips,
from the Panda links' bounding boxes (``panda.urdf``).
"""

from __future__ import annotations

import math

import numpy as np

FINGER_INNER, FINGER_OUTER, FINGER_CLEAR_DEPTH = 0.040, 0.070, 0.015
HAND_HALF_LENGTH, HAND_HALF_DEPTH, HAND_ABOVE_TIPS = 0.11, 0.038, 0.044
WRIST_RADIUS, WRIST_ABOVE_TIPS = 0.125, 0.108  # link 7's flange and link 6 above it


def gripper_frame(points_xy: np.ndarray, origin: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    d = points_xy - origin
    return np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)  # (u, v)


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
    uv = gripper_frame(points[:, :2], np.asarray(center), yaw)
    du, dv, z = np.abs(uv[:, 0] - u0), np.abs(uv[:, 1] - v0), points[:, 2]
    fingers = (du > FINGER_INNER) & (du < finger_outer) & (dv < FINGER_CLEAR_DEPTH) & (z > tip + 0.002)
    hand = (du < HAND_HALF_LENGTH) & (dv < HAND_HALF_DEPTH) & (z > tip + HAND_ABOVE_TIPS)
    wrist = (du**2 + dv**2 < WRIST_RADIUS**2) & (z > tip + WRIST_ABOVE_TIPS)
    return bool(fingers.any() or hand.any() or wrist.any())
