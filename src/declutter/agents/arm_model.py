"""The agent's own model of its arm: a Panda alone in a kinematics-only BulletClient that the
agent owns, for checking a pose's reach before acting on it, as a real robot checks its plan
against its own URDF. Nothing of the scene is in it, so it tells the agent about its arm,
never about the simulator's state; its answers equal the executor's (``reachable_from_above``
starts every IK solve from the home pose).

A place whose pose the arm could not reach cost a buffer and a grasp again: a plum whose goal
lay 35 cm from the base was turned to yaws the arm could not reach three grasps in a row (rot
episode 44, session 34: 6 steps against a lower bound of 3). A grasp out of reach costs a
planning step for nothing: 28 of one rot-clutter-sel episode's 90 were one foam brick's
(episode 18, session 34).
"""

from __future__ import annotations

import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from declutter.simulation.primitives import (
    grasp_target_z,
    normalize_grasp_yaw,
    place_height,
    push_reachable,
    reachable_from_above,
)
from declutter.simulation.robot import Panda, RobotConfig


class ArmModel:
    def __init__(self, config: RobotConfig | None = None):
        self._client = BulletClient(connection_mode=pb.DIRECT)
        self._robot = Panda(self._client, config)

    def reaches(self, x: float, y: float, yaw: float, z: float) -> bool:
        """Whether the hand reaches grasp-target height ``z`` at (x, y) with the closing axis at
        ``yaw``, and the safe height straight above it (what every primitive moves through)."""
        return reachable_from_above(self._robot, x, y, yaw, z)

    def reaches_grasp(self, x: float, y: float, yaw: float, z: float | None) -> bool:
        """Whether :meth:`Primitives.grasp` can execute a grasp action (x, y, yaw, z)."""
        return self.reaches(x, y, normalize_grasp_yaw(yaw), grasp_target_z(z))

    def reaches_push(self, x: float, y: float, yaw: float) -> bool:
        """Whether :meth:`Primitives.push` can execute a push action (x, y, yaw)."""
        return push_reachable(self._robot, x, y, yaw)

    def reaches_place(self, x: float, y: float, yaw: float, grasp_z: float | None, lift: float = 0.0) -> bool:
        """Whether :meth:`Primitives.place` can set down at (x, y, ``yaw``) an object grasped
        by a grasp action of height ``grasp_z`` (its ``Action.z``), released ``lift`` higher."""
        return self.reaches(x, y, yaw, place_height(grasp_target_z(grasp_z), lift))

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None
