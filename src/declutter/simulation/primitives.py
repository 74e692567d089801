"""Physically executed motion primitives: grasp, push, place, place in bin.

Each returns a :class:`PrimitiveResult` and never raises for an ordinary failure. Objects are
moved only by finger and hand contact; nothing is attached or teleported.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from declutter.simulation.robot import FINGERTIP_BELOW_TARGET, Panda
from declutter.simulation.world import World

SAFE_Z = 0.32  # grasp-target height for moves above the clutter
PARK = (0.18, 0.0, 0.45)  # out of the camera's view of the workspace
ASIDE = (0.50, -0.35)  # table beside the workspace, across from the bin, in reach: where a wedged object is left
HELD_GAP = 0.004  # finger gap (m) above which something is between the fingers
PUSH_LENGTH = 0.10
RELEASE_LOAD_N = 0.5  # finger contact force above which a released object still hangs on
RELEASE_TWIST = 0.35  # rad of wrist turn, either way, that frees an object caught in the open fingers
REST_PRESS = 0.004  # m below resting height the hand lowers a wedged object, to hold it on the surface
CARRY_YAW_STEP = 0.03  # rad of wrist turn per waypoint while carrying (~2.4 rad/s)
DEFAULT_GRASP_Z = 0.02  # grasp-target height when the caller names none
MAX_REGRIPS = 2  # releases that stuck after which the hand grips the object again, per grasp
PLACE_ABOVE_GRASP = 0.008  # an object is set down this much higher than it was grasped


@dataclass
class PrimitiveResult:
    primitive: str
    success: bool
    reason: str = "ok"  # ok | ik_failed | nothing_grasped | dropped | stuck | collision | not_holding
    params: dict = field(default_factory=dict)
    finger_gap: float = 0.0
    sim_steps: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


def normalize_grasp_yaw(yaw: float) -> float:
    """A parallel-jaw grasp at yaw and yaw + pi is the same for the fingers, not for the wrist.

    A yaw the wrist can turn to is kept (it decides how the object sits in the hand, and so
    which place yaws are reachable later), and so is the same hand pose a full turn round
    (337.5 degrees is -22.5); any other is folded into [0, pi).
    """
    for y in (yaw, yaw - 2 * math.pi, yaw + 2 * math.pi):
        if Panda.wrist_can_turn_to(y):
            return y
    return yaw % math.pi


def grasp_target_z(z: float | None) -> float:
    """The grasp-target height a grasp at ``z`` really uses: the fingertips stay off the table."""
    return max(float(DEFAULT_GRASP_Z if z is None else z), FINGERTIP_BELOW_TARGET + 0.002)


def release_fingertip_z(grasp_z: float | None) -> float:
    """Fingertip height at which :meth:`Primitives.place` lets go of an object grasped at ``grasp_z``."""
    return grasp_target_z(grasp_z) + PLACE_ABOVE_GRASP - FINGERTIP_BELOW_TARGET


def place_height(grasp_target: float, lift: float = 0.0) -> float:
    """Grasp-target height at which :meth:`Primitives.place` lets go of an object grasped at
    grasp-target height ``grasp_target``, released ``lift`` higher."""
    return grasp_target + PLACE_ABOVE_GRASP + max(0.0, float(lift))


def push_path(x: float, y: float, yaw: float, length: float = PUSH_LENGTH) -> tuple[tuple, tuple, float, float]:
    """(start, end, finger yaw, fingertip-target height) of a straight push along ``yaw``."""
    end = (x + length * math.cos(yaw), y + length * math.sin(yaw))
    finger_yaw = (yaw + math.pi / 2) % math.pi  # fingers across the push: a wide paddle
    return (x, y), end, finger_yaw, FINGERTIP_BELOW_TARGET + 0.012


def reachable_from_above(robot: Panda, x: float, y: float, yaw: float, z: float) -> bool:
    """The arm reaches the pose and the safe height straight above it."""
    return robot.reachable([x, y, z], yaw) and robot.reachable([x, y, SAFE_Z], yaw)


def push_reachable(robot: Panda, x: float, y: float, yaw: float, length: float = PUSH_LENGTH) -> bool:
    """The check :meth:`Primitives.push` makes before it moves, for planners to call first."""
    start, end, finger_yaw, z = push_path(x, y, yaw, length)
    return reachable_from_above(robot, *start, finger_yaw, z) and reachable_from_above(robot, *end, finger_yaw, z)


class Primitives:
    """Executes primitives in one world and remembers what a real robot would (grasp height)."""

    def __init__(self, world: World):
        self.world = world
        self.robot = world.robot
        self.grasp_z: float | None = None  # grasp-target height above the table when grasped
        self.bin_drops = 0  # objects put in the bin so far: spreads them over the tray
        self.regrips = 0  # stuck releases gripped again since the last grasp (see _grip_again)
        self.last_reason: str | None = None  # how the last primitive ended

    # ----------------------------------------------------------------- helpers
    def holding(self) -> bool:
        return self.grasp_z is not None and self.robot.finger_gap() > HELD_GAP

    def _result(self, name, success, reason, params, start_steps) -> PrimitiveResult:
        self.last_reason = reason
        return PrimitiveResult(
            name, success, reason, params, self.robot.finger_gap(), self.world.sim_steps - start_steps
        )

    def park(self) -> None:
        """Lift straight up, then go to the parking pose out of the camera's view."""
        pos, yaw = self.robot.grasp_target_pose()
        if pos[2] < SAFE_Z - 0.01:
            self.robot.move_to([pos[0], pos[1], SAFE_Z], yaw, slow=True)
        self.robot.move_to(PARK, math.pi / 2)

    # ----------------------------------------------------------------- primitives
    def grasp(self, x: float, y: float, yaw: float, z: float = DEFAULT_GRASP_Z) -> PrimitiveResult:
        """Top-down grasp with the fingertips at height ``z - 0.011`` above the table."""
        start = self.world.sim_steps
        yaw = normalize_grasp_yaw(yaw)
        z = grasp_target_z(z)
        params = {"x": x, "y": y, "yaw": yaw, "z": z}
        if self.holding():
            return self._result("grasp", False, "already_holding", params, start)
        if not reachable_from_above(self.robot, x, y, yaw, z):
            return self._result("grasp", False, "ik_failed", params, start)
        self.robot.open_gripper(steps=10)
        self.robot.move_to([x, y, SAFE_Z], yaw)
        self.robot.move_to([x, y, z], yaw, slow=True)
        self.robot.close_gripper()
        # Check low, 3 cm up: a miss opened high up dropped (or carried off) what it squeezed out.
        self.robot.move_to([x, y, z + 0.03], yaw, slow=True)
        if self.robot.finger_gap() <= HELD_GAP:
            self.robot.open_gripper(steps=10)
            self._lift_free(x, y, yaw, z + 0.01, z)
            self.park()
            return self._result("grasp", False, "nothing_grasped", params, start)
        self.grasp_z, self.regrips = z, 0
        self.robot.move_to([x, y, SAFE_Z], yaw, slow=True)
        if self.robot.finger_gap() <= HELD_GAP:
            self.grasp_z = None
            self.robot.open_gripper(steps=10)
            self.park()
            return self._result("grasp", False, "nothing_grasped", params, start)
        return self._result("grasp", True, "ok", params, start)

    def push(self, x: float, y: float, yaw: float, length: float = PUSH_LENGTH) -> PrimitiveResult:
        """Straight push of ``length`` along ``yaw`` with closed fingers at table height."""
        start = self.world.sim_steps
        params = {"x": x, "y": y, "yaw": yaw}
        if self.holding():
            return self._result("push", False, "already_holding", params, start)
        _, end, finger_yaw, z = push_path(x, y, yaw, length)
        if not push_reachable(self.robot, x, y, yaw, length):
            return self._result("push", False, "ik_failed", params, start)
        self.robot.close_gripper(steps=20)
        self.robot.move_to([x, y, SAFE_Z], finger_yaw)
        self.robot.move_to([x, y, z], finger_yaw, slow=True)
        self.robot.move_to([end[0], end[1], z], finger_yaw, slow=True)
        self.robot.move_to([end[0], end[1], SAFE_Z], finger_yaw, slow=True)
        self.robot.open_gripper(steps=10)
        self.park()
        return self._result("push", True, "ok", params, start)

    def place(self, x: float, y: float, yaw: float, lift: float = 0.0) -> PrimitiveResult:
        """Lower the held object at (x, y) with the closing axis at ``yaw`` (not mod pi) and let
        go ``lift`` higher than it was grasped (a short drop keeps the hand off a tall neighbour)."""
        start = self.world.sim_steps
        params = {"x": x, "y": y, "yaw": yaw, "lift": lift}
        if not self.holding():
            self.grasp_z = None
            self.park()
            return self._result("place", False, "not_holding", params, start)
        z = place_height(self.grasp_z, lift)
        if not reachable_from_above(self.robot, x, y, yaw, z):
            return self._result("place", False, "ik_failed", params, start)
        ok, reason = self._set_down(x, y, yaw, z, self.grasp_z, open_steps=30)
        return self._result("place", ok, reason, params, start)

    def _set_down(self, x: float, y: float, yaw: float, z: float, rest_z: float, open_steps: int) -> tuple[bool, str]:
        """Carry the held object over (x, y), lower it to ``z``, let go, lift free and park.

        ``rest_z`` is the grasp-target height at which the object would sit on the surface below.
        """
        # Carry gently: a tall object held near its top swings out under fast wrist turns.
        self.robot.move_to([x, y, SAFE_Z], yaw, slow=True, yaw_step=CARRY_YAW_STEP)
        self.robot.move_to([x, y, z], yaw, slow=True)
        dropped = not self.holding()
        self.robot.open_gripper(steps=open_steps)
        held_at, self.grasp_z = self.grasp_z, None
        freed = self._lift_free(x, y, yaw, z, rest_z)
        if not dropped and not freed:
            if self.regrips < MAX_REGRIPS and self._grip_again(x, y, yaw, rest_z, held_at):
                self.regrips += 1
                return False, "stuck"  # in the hand again, over the spot: the agent plans another place
            if self._caught():
                self._set_aside(yaw, held_at)
                return False, "stuck"
        elif not dropped and self.regrips:  # gripped again askew, it may have come along with the hand
            return (False, "stuck") if self._set_aside(yaw, held_at) else (True, "ok")
        self.park()
        return not dropped and freed, "dropped" if dropped else "ok" if freed else "stuck"

    def _set_aside(self, yaw: float, grasp_z: float) -> bool:
        """Carry an object that no release and no regrip freed to the table beside the
        workspace (``ASIDE``: in reach, out of the camera's view of the workspace) and try the
        freeing moves there; True if it was still on the fingers when the hand got there.
        The hand then waits over that spot instead of parking, so that an object still on the
        fingers drops there at the next move. Parked with it, the hand dropped it at the next move in
        front of the robot's base, out of reach, and the agent spent the rest of the episode
        on it (rot-clutter-sel episodes 4 and 38 with the learned grasper: a foam brick). A
        release after a regrip comes this way too: the brick gripped again sat tilted in the
        hand, read free at its third release and was carried off to the parking pose
        (episode 16)."""
        x, y = ASIDE
        turns = [t for t in (yaw, yaw - math.pi, yaw + math.pi) if Panda.wrist_can_turn_to(t)]
        yaw = next((t for t in turns if reachable_from_above(self.robot, x, y, t, grasp_z)), None)
        if yaw is None:
            self.park()
            return False
        self.robot.move_to([x, y, SAFE_Z], yaw, slow=True, yaw_step=CARRY_YAW_STEP)
        caught = self._caught()
        if caught:
            self._lift_free(x, y, yaw, grasp_z + PLACE_ABOVE_GRASP, grasp_z)
        # The hand waits here, read free or not, instead of parking: a brick read free here
        # still hung on and fell in front of the base on the way to the parking pose (rot 98).
        self.robot.move_to([x, y, SAFE_Z], yaw, slow=True)
        return caught

    def _grip_again(self, x: float, y: float, yaw: float, rest_z: float, grasp_z: float) -> bool:
        """An object still wedged across the open fingers is gripped again where it rests and
        lifted, so the agent can set it down elsewhere or turned otherwise. Parked with it
        hanging there, the hand dropped it at the next move, behind the robot's base and out
        of reach: a foam brick, a soup can lying down and a Rubik's cube over the bin, in
        rot-clutter-sel episodes 4, 5 and 28 with the learned grasper. The next place may
        stick again (the object sits in the hand as before): ``MAX_REGRIPS`` per grasp, then
        it is carried aside (``_set_aside``). Of 9 foam bricks stuck at their first place, 2 came
        free at the second and 1 at the third; 6 stayed stuck through four."""
        low = max(rest_z - REST_PRESS, FINGERTIP_BELOW_TARGET + 0.001)
        self.robot.move_to([x, y, low], yaw, slow=True)
        self.robot.close_gripper()
        if self.robot.finger_gap() > HELD_GAP:
            self.grasp_z = grasp_z
            self.robot.move_to([x, y, SAFE_Z], yaw, slow=True)
            if self.holding():
                return True
            self.grasp_z = None
        self.robot.open_gripper(steps=10)
        return False

    def _lift_free(self, x: float, y: float, yaw: float, z: float, rest_z: float) -> bool:
        """Lift off the released object; if it comes up with a finger, free it as a person would.

        First in the air at ``z``: slide the open fingers a little each way (an object hooked
        in a loop or a hollow), then turn the wrist a little each way (a can caught across the
        fingers). An object wedged across the open fingers (the foam brick and the Rubik's cube
        are 7.6-7.8 cm wide, the opening 8 cm; a soup can lying down) moves with the hand in
        the air, so the same moves follow with it resting on the surface at ``rest_z``, which
        holds it while the fingers turn or slide, twice over (a soup can lying down, wedged at
        370 N, came free at the second round's slide across the closing axis, not the first's).
        Before the on-surface moves the hand carried such objects off to the parking pose and
        dropped them at the next grasp, off the workspace.
        """
        c, s = math.cos(yaw), math.sin(yaw)
        slide = [(0.012 * c, 0.012 * s, 0.0), (-0.012 * c, -0.012 * s, 0.0)]  # along the closing axis
        across = [(-0.015 * s, 0.015 * c, 0.0), (0.015 * s, -0.015 * c, 0.0)]
        twist = [(0.0, 0.0, RELEASE_TWIST), (0.0, 0.0, -RELEASE_TWIST)]
        in_air = [(0.0, 0.0, 0.0), *slide, (-0.012 * s, 0.012 * c, 0.0), *twist]
        wide_twist = [(0.0, 0.0, 2 * RELEASE_TWIST), (0.0, 0.0, -2 * RELEASE_TWIST)]
        on_surface = [(0.0, 0.0, 0.0), *twist, *slide, *across, *wide_twist]
        low = max(rest_z - REST_PRESS, FINGERTIP_BELOW_TARGET + 0.001)
        for height, moves in ((z, in_air), (low, on_surface), (low, on_surface)):
            for dx, dy, turn in moves:
                if not Panda.wrist_can_turn_to(yaw + turn):
                    continue
                self.robot.move_to([x, y, height], yaw, slow=True)
                self.robot.move_to([x + dx, y + dy, height], yaw + turn, slow=True)
                self.robot.move_to([x + dx, y + dy, max(z, height) + 0.04], yaw + turn, slow=True)
                if not self._caught():
                    return True
        return False

    def _caught(self, steps: int = 12) -> bool:
        """Something still loads the open fingers, read over a few steps: a wedged object can
        swing out of contact for a single step and be read as free."""
        load = self.robot.finger_load()
        for _ in range(steps):
            self.robot.wait(1)
            load = max(load, self.robot.finger_load())
        return load >= RELEASE_LOAD_N

    def place_in_bin(self) -> PrimitiveResult:
        """Lower the held object into the tray, 4 cm over its floor, and let go at one of nine
        spots in turn (the open fingers clear the walls at each).

        Dropped from the safe height, or even from just over the wall, balls bounced out.
        """
        start = self.world.sim_steps
        b = self.world.cfg.bin
        if not self.holding():
            self.grasp_z = None
            self.park()
            return self._result("place_in_bin", False, "not_holding", {}, start)
        i, j = divmod(self.bin_drops % 9, 3)
        x = b.center[0] + (i - 1) * b.inner_size[0] / 5
        y = b.center[1] + (j - 1) * b.inner_size[1] / 5
        z = min(SAFE_Z, b.wall_thickness + 0.04 + self.grasp_z)
        self.bin_drops += 1
        rest = b.wall_thickness + self.grasp_z
        ok, reason = self._set_down(x, y, self.robot.yaw_cmd, z, rest, open_steps=40)
        return self._result("place_in_bin", ok, reason, {"x": x, "y": y}, start)


def grasp_height_for_top(top_z: float) -> float:
    """Grasp-target height that puts the fingertips 3.5 cm below a surface at ``top_z``."""
    return float(np.clip(top_z - 0.035 + FINGERTIP_BELOW_TARGET, FINGERTIP_BELOW_TARGET + 0.004, 0.2))
