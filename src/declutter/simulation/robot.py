"""Franka Panda with its parallel-jaw gripper, position-controlled, top-down only.

Conventions: a gripper pose is (x, y, z, yaw) of the ``panda_grasptarget`` link, pointing
straight down; ``yaw`` is the direction of the *closing axis* (the line from one fingertip to
the other) in the world xy-plane, in radians. All motion is physical: joint motors track IK
targets along straight Cartesian lines while the simulation steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet_data

ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
GRASP_LINK = 11
HOME_JOINTS = (0.0, -0.7, 0.0, -2.4, 0.0, 1.7, 0.785)
FINGER_OPEN = 0.04  # per finger, metres: 8 cm opening
# Enough to stop a held object drifting (a few N of inertia); 50 N added to a finger blocked on one
# side pushed it into the hull of a mustard bottle.
GEAR_MAX_FORCE = 10.0
FINGERTIP_BELOW_TARGET = 0.011  # fingertips reach this far below the grasp-target link
NEUTRAL_YAW = math.pi / 2  # closing-axis yaw at the home pose
# Closing-axis yaws the last joint (+-2.97 rad, 0.79 at home) turns to without wrapping, with a
# margin; measured with ``reachable`` over the workspace. The window is wider than pi, so any
# grasp has an equivalent yaw inside it.
WRIST_YAW_WINDOW = (-0.45, 4.6)


@dataclass
class RobotConfig:
    base_position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    finger_force: float = 40.0
    finger_friction: float = 1.5
    # Bullet multiplies the bodies' spinning frictions (YCB: 0.001). 1.0 keeps a tall held object
    # from pivoting; 10 made fingers stick inside a padlock's hull on release.
    finger_spinning_friction: float = 1.0
    arm_force: float = 240.0
    step_per_waypoint: int = 3
    waypoint_spacing: float = 0.012  # metres between IK targets on a straight move
    slow_spacing: float = 0.006  # near objects


class Panda:
    """Owns the Panda body in one BulletClient; every method steps that client only."""

    def __init__(self, client, config: RobotConfig | None = None, step_fn=None):
        self.p = client
        self.cfg = config or RobotConfig()
        self.p.setAdditionalSearchPath(pybullet_data.getDataPath())
        self.body = self.p.loadURDF(
            "franka_panda/panda.urdf",
            basePosition=self.cfg.base_position,
            useFixedBase=True,
            flags=self.p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
        )
        self._step = step_fn or self.p.stepSimulation
        self.lower = np.array([self.p.getJointInfo(self.body, j)[8] for j in ARM_JOINTS])
        self.upper = np.array([self.p.getJointInfo(self.body, j)[9] for j in ARM_JOINTS])
        for j in FINGER_JOINTS:
            self.p.changeDynamics(
                self.body,
                j,
                lateralFriction=self.cfg.finger_friction,
                spinningFriction=self.cfg.finger_spinning_friction,
            )
        self._gear: int | None = None
        # The yaw offset between hand frame and closing axis, measured once from the fingers.
        self.reset_home()
        self._yaw_offset = 0.0
        self._yaw_offset = self._measure_closing_axis_offset()

    # ----------------------------------------------------------------- state
    def reset_home(self) -> None:
        for j, q in zip(ARM_JOINTS, HOME_JOINTS):
            self.p.resetJointState(self.body, j, q)
        for j in FINGER_JOINTS:
            self.p.resetJointState(self.body, j, FINGER_OPEN)
        self._hold_arm(np.array(HOME_JOINTS))
        self._set_fingers(FINGER_OPEN)
        self.yaw_cmd = NEUTRAL_YAW

    def arm_joints(self) -> np.ndarray:
        return np.array([s[0] for s in self.p.getJointStates(self.body, ARM_JOINTS)])

    def finger_gap(self) -> float:
        return float(sum(s[0] for s in self.p.getJointStates(self.body, FINGER_JOINTS)))

    def grasp_target_pose(self) -> tuple[np.ndarray, float]:
        """Position of the grasp target and yaw of the closing axis (hand y axis + offset)."""
        state = self.p.getLinkState(self.body, GRASP_LINK, computeForwardKinematics=True)
        rot = np.array(self.p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        yaw = math.atan2(rot[1, 1], rot[0, 1]) + self._yaw_offset
        ref = getattr(self, "yaw_cmd", yaw)  # unwrap next to the commanded yaw
        return np.array(state[4]), ref + math.remainder(yaw - ref, 2 * math.pi)

    def _measure_closing_axis_offset(self) -> float:
        """0 or pi: whether finger 9 -> finger 10 runs along the hand's +y or -y axis."""
        link = [self.p.getLinkState(self.body, j, computeForwardKinematics=True)[4] for j in FINGER_JOINTS]
        axis_yaw = math.atan2(link[1][1] - link[0][1], link[1][0] - link[0][0])
        _, hand_y_yaw = self.grasp_target_pose()
        return math.remainder(axis_yaw - hand_y_yaw, 2 * math.pi)

    # ----------------------------------------------------------------- control
    def _orientation(self, yaw: float):
        # Rz(psi) Rx(pi) maps the hand y axis to yaw psi - pi/2 (plus the finger offset).
        return self.p.getQuaternionFromEuler([math.pi, 0.0, yaw - self._yaw_offset + math.pi / 2])

    def ik(self, pos, yaw: float) -> np.ndarray | None:
        """Joint angles for a top-down pose, or None when IK cannot reach it (2 mm, 3°)."""
        orn = self._orientation(yaw)
        q = self.p.calculateInverseKinematics(
            self.body,
            GRASP_LINK,
            pos,
            orn,
            lowerLimits=self.lower.tolist(),
            upperLimits=self.upper.tolist(),
            jointRanges=(self.upper - self.lower).tolist(),
            restPoses=list(HOME_JOINTS),
            maxNumIterations=100,
            residualThreshold=1e-5,
        )
        return np.clip(np.array(q[:7]), self.lower, self.upper)

    def _hold_arm(self, q: np.ndarray) -> None:
        self.p.setJointMotorControlArray(
            self.body,
            ARM_JOINTS,
            self.p.POSITION_CONTROL,
            targetPositions=q.tolist(),
            forces=[self.cfg.arm_force] * 7,
            positionGains=[0.3] * 7,
        )

    def _set_fingers(self, target: float) -> None:
        self.p.setJointMotorControlArray(
            self.body,
            FINGER_JOINTS,
            self.p.POSITION_CONTROL,
            targetPositions=[target, target],
            forces=[self.cfg.finger_force] * 2,
        )

    def move_to(self, pos, yaw: float, slow: bool = False, settle_steps: int = 120, yaw_step: float = 0.08) -> bool:
        """Straight Cartesian move of the grasp target; False if the pose is not reached.

        ``yaw`` is absolute (not wrapped): the wrist turns from the commanded yaw to it
        literally, so callers keep it within ``WRIST_YAW_WINDOW``.
        """
        start, _ = self.grasp_target_pose()
        start_yaw = self.yaw_cmd
        pos = np.asarray(pos, dtype=float)
        spacing = self.cfg.slow_spacing if slow else self.cfg.waypoint_spacing
        dyaw = yaw - start_yaw
        n = max(1, int(np.ceil(max(np.linalg.norm(pos - start) / spacing, abs(dyaw) / yaw_step))))
        for i in range(1, n + 1):
            t = i / n
            q = self.ik(start + t * (pos - start), start_yaw + t * dyaw)
            self._hold_arm(q)
            for _ in range(self.cfg.step_per_waypoint):
                self._step()
        self.yaw_cmd = yaw
        q = self.ik(pos, yaw)
        self._hold_arm(q)
        for i in range(settle_steps):
            self._step()
            if i % 4 == 3:
                dist, dyaw = self._pose_error(pos, yaw)
                if dist < 0.0015 and dyaw < 0.01:
                    break
        dist, dyaw = self._pose_error(pos, yaw)
        return dist < 0.01 and dyaw < 0.05

    def _pose_error(self, pos, yaw: float) -> tuple[float, float]:
        reached, reached_yaw = self.grasp_target_pose()
        return float(np.linalg.norm(reached - pos)), abs(math.remainder(reached_yaw - yaw, 2 * math.pi))

    @staticmethod
    def wrist_can_turn_to(yaw: float) -> bool:
        return WRIST_YAW_WINDOW[0] <= yaw <= WRIST_YAW_WINDOW[1]

    def reachable(self, pos, yaw: float) -> bool:
        """Whether IK reaches the pose (1 cm, 3 degrees); kinematics only, state restored."""
        saved = [s[:2] for s in self.p.getJointStates(self.body, ARM_JOINTS)]
        for j, v in zip(ARM_JOINTS, HOME_JOINTS):
            self.p.resetJointState(self.body, j, v)
        for _ in range(4):
            q = self.ik(pos, yaw)
            for j, v in zip(ARM_JOINTS, q):
                self.p.resetJointState(self.body, j, v)
        dist, dyaw = self._pose_error(np.asarray(pos, dtype=float), yaw)
        for j, (q, dq) in zip(ARM_JOINTS, saved):
            self.p.resetJointState(self.body, j, q, dq)
        return dist < 0.01 and dyaw < 0.05

    def _couple_fingers(self, on: bool) -> None:
        """The real Franka hand couples its fingers; without it two force-saturated fingers let a
        held object drift freely along the closing axis. Released on opening, so a finger caught
        on one side (a padlock's shackle) does not stop the other from letting go."""
        if on and self._gear is None:
            j0, j1 = FINGER_JOINTS
            self._gear = self.p.createConstraint(
                self.body, j0, self.body, j1, self.p.JOINT_GEAR, [1, 0, 0], [0, 0, 0], [0, 0, 0]
            )
            self.p.changeConstraint(self._gear, gearRatio=-1, erp=0.1, maxForce=GEAR_MAX_FORCE)
        elif not on and self._gear is not None:
            self.p.removeConstraint(self._gear)
            self._gear = None

    def wait(self, steps: int) -> None:
        """Step the simulation with every joint target kept where it is."""
        for _ in range(steps):
            self._step()

    def finger_load(self) -> float:
        """Total contact force (N) on the fingers from other bodies: what finger torque sensing reads."""
        return float(
            sum(c[9] for c in self.p.getContactPoints(bodyA=self.body) if c[3] in FINGER_JOINTS and c[2] != self.body)
        )

    def open_gripper(self, steps: int = 40) -> None:
        self._couple_fingers(False)
        self._set_fingers(FINGER_OPEN)
        for _ in range(steps):
            self._step()

    def close_gripper(self, steps: int = 60) -> float:
        """Close with the configured force until the fingers stop; returns the finger gap."""
        self._couple_fingers(True)
        self._set_fingers(0.0)
        last = self.finger_gap()
        for i in range(steps):
            self._step()
            if i % 10 == 9:
                gap = self.finger_gap()
                if abs(gap - last) < 2e-4:
                    break
                last = gap
        return self.finger_gap()
