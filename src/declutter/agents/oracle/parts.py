"""Oracle sequencer, grasper and placer: ground truth in, primitives out.

They are the upper bound of what the robot layer allows and the reference the learned parts
are measured against.
"""

from __future__ import annotations

import math

import numpy as np

from declutter.agents.base import Action, Grasper, ModularAgent, Observation, Placer, Sequencer
from declutter.agents.oracle.grasp_planner import plan_grasps
from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.simulation.primitives import PUSH_LENGTH
from declutter.tasks import footprint as fp
from declutter.tasks.metrics import blocking_edges


class _OraclePart:
    needs_images = False

    def reset(self, ground_truth: GroundTruth | None) -> None:
        if ground_truth is None:
            raise ValueError(f"{type(self).__name__} is an oracle part and needs ground truth")
        self.gt = ground_truth


class OracleSequencer(_OraclePart, Sequencer):
    """Free goals first, then blockers of goals, then the other non-targets, then buffer moves."""

    def order(self, obs: Observation) -> list[int]:
        gt = self.gt
        active = gt.active()
        movers = [b for b in active if gt.is_target(b) and not gt.done(b)]
        non_targets = [b for b in active if not gt.is_target(b)]
        # Targets that sit outside the workspace count as movers too (lost ones are gone).
        free = [t for t in movers if not gt.goal_blockers(t)]
        blocking = {b for t in movers for b in gt.goal_blockers(t)}
        nt_blocking = [b for b in non_targets if b in blocking]
        nt_rest = [b for b in non_targets if b not in blocking]
        cyclic = [t for t in movers if t not in free]
        # Among targets waiting on each other, move first the one blocking the most goals.
        edges = blocking_edges(gt.world, gt.episode, movers)
        cyclic.sort(key=lambda t: -sum(1 for a, b in edges if b == t))
        return free + nt_blocking + nt_rest + cyclic


class OracleGrasper(_OraclePart, Grasper):
    """Best collision-free top-down grasp on true geometry; pushes when none fits.

    It remembers how often it tried each object where it lies; after a miss it tries the next
    candidate, and after four misses it pushes.
    """

    def reset(self, ground_truth: GroundTruth | None) -> None:
        super().reset(ground_truth)
        self.tries: dict[int, int] = {}

    def plan(self, obs: Observation, obj: int, allow_push: bool = False) -> Action | None:
        gt, robot = self.gt, self.gt.world.robot
        others = [b for b in gt.active() if b != obj]
        obstacles = np.concatenate([gt.points(b) for b in others]) if others else np.zeros((0, 3))
        pos, _ = gt.world.pose(obj)
        key = (obj, round(float(pos[0]), 2), round(float(pos[1]), 2))  # a moved object starts afresh
        tries = self.tries.get(key, 0)
        if tries >= 4 and not allow_push:
            return None
        candidates = [
            g for g in plan_grasps(gt.points(obj), obstacles, pos[:2]) if robot.reachable([g.x, g.y, g.z], g.yaw)
        ]
        if candidates and tries < 4:
            g = candidates[tries % len(candidates)]
            self.tries[key] = tries + 1
            return Action("grasp", g.x, g.y, g.yaw, g.z, info={"object": obj, "width": g.width})
        if not allow_push:
            return None
        return self._push(obj, obstacles, pos[:2])

    def _push(self, obj: int, obstacles: np.ndarray, center: np.ndarray) -> Action | None:
        """Push the object out of its neighbours' way, into the emptiest direction."""
        gt = self.gt
        pts = gt.points(obj)
        ws = gt.world.cfg.workspace.bounds
        best, best_score = None, math.inf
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
            if len(obstacles):
                near_start = np.linalg.norm(obstacles[:, :2] - start, axis=1) < 0.02
                if near_start.any():
                    continue
                moved = pts[:, :2] + (PUSH_LENGTH - 0.025) * d
                tree_d = np.linalg.norm(obstacles[None, ::7, :2] - moved[::7, None], axis=-1).min(axis=0)
                score = float((tree_d < 0.02).sum())
            else:
                score = 0.0
            if score < best_score and gt.world.robot.reachable(
                [start[0], start[1], 0.03], (yaw + math.pi / 2) % math.pi
            ):
                best, best_score = Action("push", float(start[0]), float(start[1]), yaw, info={"object": obj}), score
        return best


class OraclePlacer(_OraclePart, Placer):
    """Goal pose when the goal is free, else the nearest free buffer; non-targets to the bin."""

    def plan(self, obs: Observation) -> Action:
        gt = self.gt
        held = gt.held_body()
        if held is None or not gt.is_target(held):
            return Action("place_in_bin", info={"object": held})
        goal = gt.episode.goal_poses[held]
        if not gt.goal_blockers(held):
            action = self._gripper_pose_for(held, goal.x, goal.y, goal.yaw, symmetric=True)
            if action is not None:
                action.info["to"] = "goal"
                return action
        buffer = self._buffer_pose(held)
        if buffer is not None:
            return buffer
        return Action("place_in_bin", info={"object": held, "why": "no buffer"})

    def _gripper_pose_for(self, body: int, x: float, y: float, yaw: float, symmetric: bool) -> Action | None:
        """Gripper pose that puts the held object at (x, y, yaw), the wrist's choice of equivalent yaws."""
        w = self.gt.world
        obj = w.planar_pose(body)
        gpos, gyaw = w.robot.grasp_target_pose()
        c, s = math.cos(-gyaw), math.sin(-gyaw)
        dx, dy = obj.x - gpos[0], obj.y - gpos[1]
        rel = np.array([c * dx - s * dy, s * dx + c * dy])
        dyaw = obj.yaw - gyaw
        order = w.objects[body].symmetry_order if symmetric else 1
        # Continuous symmetry (order 0): keep the object's current yaw.
        options = [yaw + 2 * math.pi * k / order for k in range(order)] if order > 0 else [gyaw + dyaw]
        cands = []
        for goal_yaw in options:
            for turn in (0.0, 2 * math.pi, -2 * math.pi):
                gy = goal_yaw - dyaw + turn
                cands.append((abs(gy - gyaw), gy))
        z = 0.05
        for _, gy in sorted(cands):
            if not w.robot.wrist_can_turn_to(gy):
                continue
            cy, sy = math.cos(gy), math.sin(gy)
            px, py = x - (cy * rel[0] - sy * rel[1]), y - (sy * rel[0] + cy * rel[1])
            if w.robot.reachable([px, py, z], gy):
                return Action("place", float(px), float(py), float(gy), info={"object": body})
        return None

    def _buffer_pose(self, body: int) -> Action | None:
        gt, w = self.gt, self.gt.world
        ep = gt.episode
        occupied = [gt.cells(b, dilate=3) for b in gt.active() if b != body]
        occupied += [ep.goal_cells[t] for t in ep.targets if t != body and not gt.done(t)]
        occupied = np.unique(np.concatenate(occupied)) if occupied else np.zeros(0, dtype=np.int64)
        pts = w.objects[body].collision_points()
        obj = w.planar_pose(body)
        goal = ep.goal_poses[body]
        ws = w.cfg.workspace.bounds
        xs = np.arange(ws[0, 0] + 0.05, ws[0, 1] - 0.05, 0.03)
        ys = np.arange(ws[1, 0] + 0.05, ws[1, 1] - 0.05, 0.03)
        grid = sorted(((x, y) for x in xs for y in ys), key=lambda p: math.hypot(p[0] - goal.x, p[1] - goal.y))
        for x, y in grid:
            cells = fp.model_cells(pts, x, y, obj.yaw, dilate=2)
            if fp.overlap(cells, occupied) == 0 and fp.overlap(cells, ep.goal_cells[body]) == 0:
                action = self._gripper_pose_for(body, x, y, obj.yaw, symmetric=False)
                if action is not None:
                    action.info["to"] = "buffer"
                    return action
        return None


def make_oracle_agent() -> ModularAgent:
    return ModularAgent(OracleSequencer(), OracleGrasper(), OraclePlacer(), name="oracle")
