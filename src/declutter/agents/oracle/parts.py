"""Oracle sequencer and grasper (the placer is in placer.py): ground truth in, primitives out.

They are the upper bound of what the robot layer allows and the reference the learned parts
are measured against.
"""

from __future__ import annotations

import math

import numpy as np

from declutter.agents.base import Action, Grasper, ModularAgent, Observation, Sequencer
from declutter.agents.oracle.grasp_planner import gripper_hits, plan_grasps
from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.simulation.primitives import PUSH_LENGTH, push_reachable, reachable_from_above
from declutter.simulation.robot import NEUTRAL_YAW, Panda
from declutter.tasks.metrics import blocking_edges

PLACE_CHECK_Z = 0.05  # grasp-target height at which planners check that a place is reachable
TALL = 0.12  # m: objects this tall reach the wrist flange of a gripper working beside them
WRIST_REACH = 0.15  # m: how far from the grasp axis the flange sweeps
TOPPLES = 0.08  # m: objects this tall topple when a lowered gripper touches them


class _OraclePart:
    needs_images = False
    uses_ground_truth = True

    def reset(self, ground_truth: GroundTruth | None) -> None:
        if ground_truth is None:
            raise ValueError(f"{type(self).__name__} is an oracle part and needs ground truth")
        self.gt = ground_truth


class OracleSequencer(_OraclePart, Sequencer):
    """Free goals first, low objects before tall ones, except that a goal beside a standing tall
    object that still has to move waits until it has gone; then blockers of goals, the other
    non-targets, and last buffer moves for targets that block each other."""

    def order(self, obs: Observation) -> list[int]:
        gt = self.gt
        active = gt.active()
        movers = [b for b in active if gt.is_target(b) and not gt.done(b)]
        non_targets = [b for b in active if not gt.is_target(b)]
        height = {b: float(gt.points(b)[:, 2].max()) for b in active}
        tall_movers = [b for b in movers + non_targets if height[b] > TALL]
        blockers = {t: gt.goal_blockers(t) for t in movers}
        free = sorted((t for t in movers if not blockers[t]), key=lambda t: height[t])
        deferred = [
            t for t in free if self._beside_tall(t, tall_movers) or self._hand_would_hit(t, movers + non_targets)
        ]
        free = [t for t in free if t not in deferred]
        blocking = {b for t in movers for b in blockers[t]}
        nt_blocking = [b for b in non_targets if b in blocking]
        nt_rest = sorted((b for b in non_targets if b not in blocking), key=lambda b: -height[b])
        # A target whose goal is taken moves (to a buffer) only if it blocks a goal itself;
        # one that blocks nothing waits, so nothing is shuffled from buffer to buffer.
        cyclic = [t for t in movers if t not in free and t not in deferred and t in blocking]
        # Among targets waiting on each other, move first the one blocking the most goals.
        edges = blocking_edges(gt.world, gt.episode, movers)
        cyclic.sort(key=lambda t: -sum(1 for a, b in edges if b == t))
        return free + nt_blocking + nt_rest + deferred + cyclic

    def _hand_would_hit(self, target: int, others: list[int]) -> bool:
        """Whether, at every yaw, the open gripper lowered onto the target's goal would touch a
        standing object taller than ``TOPPLES`` that still has to move: it knocks it over and
        can fling it out of reach. (Counting low neighbours too deferred most goals in clutter
        and cost completion there.)"""
        goal = self.gt.episode.goal_poses[target]
        near = [
            b
            for b in others
            if b != target
            and float(self.gt.points(b)[:, 2].max()) > TOPPLES
            and np.hypot(*(self.gt.world.pose(b)[0][:2] - (goal.x, goal.y))) < 0.2
        ]
        if not near:
            return False
        points = np.concatenate([self.gt.points(b) for b in near])
        tip = 0.01
        return all(gripper_hits(points, (goal.x, goal.y), k * math.pi / 8, 0.0, 0.0, tip) for k in range(8))

    def _beside_tall(self, target: int, tall_movers: list[int]) -> bool:
        goal = self.gt.episode.goal_poses[target]
        for b in tall_movers:
            pos, _ = self.gt.world.pose(b)
            if b != target and np.hypot(pos[0] - goal.x, pos[1] - goal.y) < WRIST_REACH:
                return True
        return False


def place_options(obj_pose, grip_xy, grip_yaw: float, goal_x: float, goal_y: float, goal_yaw: float, order: int):
    """Gripper poses (x, y, yaw) that set an object held at this grip down at the goal pose.

    Every yaw the symmetry allows is tried, in the one turn of the wrist window that fits
    (continuous symmetry: eight turns of the object). Least wrist turn first.
    """
    c, s = math.cos(-grip_yaw), math.sin(-grip_yaw)
    dx, dy = obj_pose.x - grip_xy[0], obj_pose.y - grip_xy[1]
    rel = (c * dx - s * dy, s * dx + c * dy)  # object in the gripper frame
    dyaw = obj_pose.yaw - grip_yaw
    if order > 0:
        yaws = [goal_yaw + 2 * math.pi * k / order for k in range(order)]
    else:  # any yaw looks the same: the wrist may turn freely, which helps it clear neighbours
        yaws = [obj_pose.yaw + k * math.pi / 4 for k in range(-4, 4)]
    out = []
    for object_yaw in yaws:
        for turn in (-2 * math.pi, 0.0, 2 * math.pi, 4 * math.pi, -4 * math.pi):
            gy = object_yaw - dyaw + turn
            if Panda.wrist_can_turn_to(gy):
                cy, sy = math.cos(gy), math.sin(gy)
                out.append((goal_x - (cy * rel[0] - sy * rel[1]), goal_y - (sy * rel[0] + cy * rel[1]), gy))
    return sorted(out, key=lambda o: abs(o[2] - grip_yaw))


class OracleGrasper(_OraclePart, Grasper):
    """Best collision-free top-down grasp on true geometry; pushes when none fits.

    For a target whose goal is free it prefers a grasp from which the wrist can turn the object
    to its goal yaw. It remembers how often it tried each object where it lies: after a miss it
    tries the next candidate, after four misses it pushes, and a push that left the object where
    it was is not repeated. After six pushes of one object it gives that object up.
    """

    MAX_TRIES = 4
    MAX_PUSHES = 6  # per object: a knocked-over bottle no push makes graspable is given up

    def reset(self, ground_truth: GroundTruth | None) -> None:
        super().reset(ground_truth)
        self.tries: dict[tuple, int] = {}
        self.pushes: dict[tuple, int] = {}
        self.pushes_of: dict[int, int] = {}

    def plan(self, obs: Observation, obj: int, allow_push: bool = False) -> Action | None:
        gt = self.gt
        if obj not in gt.world.objects:  # an instance id that is no body: nothing to plan on
            return None
        others = [b for b in gt.active() if b != obj]
        obstacles = np.concatenate([gt.points(b) for b in others]) if others else np.zeros((0, 3))
        pos, _ = gt.world.pose(obj)
        key = (obj, round(float(pos[0]), 2), round(float(pos[1]), 2))  # a moved object starts afresh
        tries = self.tries.get(key, 0)
        if tries < self.MAX_TRIES:
            options = self._grasp_options(obj, obstacles, pos[:2], want=tries + 1)
            if options:
                g, yaw = options[tries % len(options)]
                self.tries[key] = tries + 1
                return Action("grasp", g.x, g.y, yaw, g.z, info={"object": obj, "width": g.width})
        if not allow_push or self.pushes_of.get(obj, 0) >= self.MAX_PUSHES:
            return None
        pushes = self.pushes.get(key, 0)
        self.pushes[key] = pushes + 1
        self.pushes_of[obj] = self.pushes_of.get(obj, 0) + 1
        return self._push(obj, obstacles, pos[:2], rank=pushes)

    def _grasp_options(self, obj: int, obstacles: np.ndarray, center: np.ndarray, want: int) -> list:
        """Up to ``want`` (candidate, wrist yaw) pairs, best first; place-feasible ones first."""
        gt, robot = self.gt, self.gt.world.robot
        needs_goal_yaw = gt.is_target(obj) and not gt.done(obj) and not gt.goal_blockers(obj)
        good, fallback = [], []
        for g in plan_grasps(gt.points(obj), obstacles, center):
            for yaw in sorted((g.yaw, g.yaw + math.pi, g.yaw - math.pi), key=lambda y: abs(y - NEUTRAL_YAW)):
                if not (Panda.wrist_can_turn_to(yaw) and reachable_from_above(robot, g.x, g.y, yaw, g.z)):
                    continue
                if not needs_goal_yaw or self._goal_reachable_from(obj, g, yaw):
                    good.append((g, yaw))
                    break
                fallback.append((g, yaw))
            if len(good) >= want:
                break
        return good or fallback[:want]

    def _goal_reachable_from(self, obj: int, g, yaw: float) -> bool:
        w, goal = self.gt.world, self.gt.episode.goal_poses[obj]
        order = w.objects[obj].symmetry_order
        for px, py, gy in place_options(w.planar_pose(obj), (g.x, g.y), yaw, goal.x, goal.y, goal.yaw, order):
            if reachable_from_above(w.robot, px, py, gy, PLACE_CHECK_Z):
                return True
        return False

    def _push(self, obj: int, obstacles: np.ndarray, center: np.ndarray, rank: int = 0) -> Action | None:
        """Push the object out of its neighbours' way, into the emptiest direction.

        ``rank`` picks the next-best direction when the better ones left the object in place.
        """
        gt = self.gt
        pts = gt.points(obj)
        ws = gt.world.cfg.workspace.bounds
        scored = []
        for k in range(16):
            yaw = k * math.pi / 8
            d = np.array([math.cos(yaw), math.sin(yaw)])
            extent = float(((pts[:, :2] - center) @ d).min())  # behind the object (negative)
            start = center + (extent - 0.025) * d
            end_center = center + (PUSH_LENGTH - 0.025) * d
            if not (
                ws[0, 0] + 0.03 < end_center[0] < ws[0, 1] - 0.03 and ws[1, 0] + 0.03 < end_center[1] < ws[1, 1] - 0.03
            ):
                continue
            score = 0.0
            if len(obstacles):
                if (np.linalg.norm(obstacles[:, :2] - start, axis=1) < 0.02).any():
                    continue
                moved = pts[:, :2] + (PUSH_LENGTH - 0.025) * d
                tree_d = np.linalg.norm(obstacles[None, ::7, :2] - moved[::7, None], axis=-1).min(axis=0)
                score = float((tree_d < 0.02).sum())
            scored.append((score, k, start, yaw))
        scored.sort(key=lambda t: (t[0], t[1]))
        feasible = [
            (start, yaw) for _, _, start, yaw in scored if push_reachable(gt.world.robot, start[0], start[1], yaw)
        ]
        if not feasible:
            return None
        start, yaw = feasible[rank % len(feasible)]
        return Action("push", float(start[0]), float(start[1]), yaw, info={"object": obj})


def make_oracle_agent() -> ModularAgent:
    from declutter.agents.oracle.placer import OraclePlacer

    return ModularAgent(OracleSequencer(), OracleGrasper(), OraclePlacer(), name="oracle")
