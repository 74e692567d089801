"""Oracle placer: goal pose, buffer or bin, planned on ground truth."""

from __future__ import annotations

import math

import numpy as np

from declutter.agents.base import Action, Observation, Placer
from declutter.agents.oracle.grasp_planner import gripper_hits
from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.agents.oracle.parts import PLACE_CHECK_Z, _OraclePart, place_options
from declutter.simulation.primitives import reachable_from_above
from declutter.simulation.robot import FINGERTIP_BELOW_TARGET
from declutter.tasks import footprint as fp

MAX_REPEATS = 5  # places asked from one spot before the object goes to the bin after all


class OraclePlacer(_OraclePart, Placer):
    """Goal pose when the goal is free, else the nearest free buffer; non-targets to the bin.
    A target goes to the bin only after repeated failed places: a buffer on another target's
    goal, or failing that the spot it was picked up from, is better than losing it for good.

    When the wrist cannot turn the object to its goal yaw from the present grasp, it sets the
    object down a quarter turn round, near its goal, so the next grasp can.
    """

    def reset(self, ground_truth: GroundTruth | None) -> None:
        super().reset(ground_truth)
        self.repeats: dict[tuple, int] = {}
        self.buffer_tries: dict[tuple, int] = {}

    def plan(self, obs: Observation) -> Action:
        gt = self.gt
        held = gt.held_body()
        # A place that could not be executed leaves the hand where it was: then try elsewhere.
        gpos, gyaw = gt.world.robot.grasp_target_pose()
        key = (held, *np.round(gpos, 2))
        repeats = self.repeats[key] = self.repeats.get(key, 0) + 1
        if held is None or not gt.is_target(held) or repeats > MAX_REPEATS:
            return Action("place_in_bin", info={"object": held})
        goal = gt.episode.goal_poses[held]
        # Neighbours' surface points, once per decision: every candidate pose is checked against them.
        others = [gt.points(b) for b in gt.active() if b != held]
        obstacles = np.concatenate(others) if others else np.zeros((0, 3))
        # Whether the goal is taken, for the sequencer (``Action.info["goal_taken"]``): a target
        # set down off its goal for that reason waits for it to clear.
        taken = bool(gt.goal_blockers(held))
        if not taken and repeats == 1:
            action = self._gripper_pose_for(held, goal.x, goal.y, goal.yaw, obstacles, symmetric=True)
            if action is not None:
                action.info["to"] = "goal"
                return action
            for turn in (math.pi / 2, -math.pi / 2):
                action = self._buffer_pose(held, obstacles, turn)
                if action is not None:
                    action.info["to"] = "turn"
                    return action
        # A buffer asked for from this spot before (its place failed, or the object was brought
        # back here): the next spot, not the same one again.
        skip = self.buffer_tries[key] = self.buffer_tries.get(key, -1) + 1
        buffer = self._buffer_pose(held, obstacles, skip=skip)
        if buffer is None:  # clutter leaves no spot off every goal: another target's goal will do
            buffer = self._buffer_pose(held, obstacles, skip=skip, on_goals=True)
        if buffer is not None:
            buffer.info["goal_taken"] = taken
            return buffer
        # Not even a goal is free (dense clutter, a long object): set it down where it was picked
        # up. The hand is still over that spot, which the lift has just freed; a target in the
        # bin is lost for good.
        return Action(
            "place",
            float(gpos[0]),
            float(gpos[1]),
            float(gyaw),
            info={"object": held, "to": "back", "goal_taken": taken},
        )

    def _gripper_pose_for(
        self, body: int, x: float, y: float, yaw: float, obstacles: np.ndarray, symmetric: bool
    ) -> Action | None:
        """Gripper pose that puts the held object at (x, y, yaw), the wrist's choice of equivalent yaws.

        Options whose open fingers, hand or wrist would touch a neighbour at release come last.
        """
        gt, w = self.gt, self.gt.world
        gpos, gyaw = w.robot.grasp_target_pose()
        order = w.objects[body].symmetry_order if symmetric else 1
        # Fingertip height at release: the object is set down 8 mm above the table.
        tip = gpos[2] - FINGERTIP_BELOW_TARGET - float(gt.points(body)[:, 2].min()) + 0.008
        reachable = [
            o
            for o in place_options(w.planar_pose(body), gpos[:2], gyaw, x, y, yaw, order)
            if reachable_from_above(w.robot, o[0], o[1], o[2], PLACE_CHECK_Z)
        ]
        reachable.sort(key=lambda o: gripper_hits(obstacles, o[:2], o[2], 0.0, 0.0, tip))  # stable
        if not reachable:
            return None
        px, py, gy = reachable[0]
        return Action("place", float(px), float(py), float(gy), info={"object": body})

    def _buffer_pose(
        self, body: int, obstacles: np.ndarray, turn: float = 0.0, skip: int = 0, on_goals: bool = False
    ) -> Action | None:
        """A free spot near the goal that is no unfinished target's goal (``on_goals``: that may
        be one), the object turned by ``turn``; ``skip``: pass over that many feasible spots."""
        gt, w = self.gt, self.gt.world
        ep = gt.episode
        occupied = [gt.cells(b, dilate=3) for b in gt.active() if b != body]
        if not on_goals:
            occupied += [ep.goal_cells[t] for t in ep.targets if t != body and not gt.done(t)]
        occupied = np.unique(np.concatenate(occupied)) if occupied else np.zeros(0, dtype=np.int64)
        pts = w.objects[body].collision_points()
        yaw = w.planar_pose(body).yaw + turn
        goal = ep.goal_poses[body]
        ws = w.cfg.workspace.bounds
        xs = np.arange(ws[0, 0] + 0.05, ws[0, 1] - 0.05, 0.03)
        ys = np.arange(ws[1, 0] + 0.05, ws[1, 1] - 0.05, 0.03)
        grid = sorted(((x, y) for x in xs for y in ys), key=lambda p: math.hypot(p[0] - goal.x, p[1] - goal.y))
        for x, y in grid:
            cells = fp.model_cells(pts, x, y, yaw, dilate=2)
            if fp.overlap(cells, occupied) == 0 and (turn or fp.overlap(cells, ep.goal_cells[body]) == 0):
                action = self._gripper_pose_for(body, x, y, yaw, obstacles, symmetric=False)
                if action is not None and skip:
                    skip -= 1
                elif action is not None:
                    action.info["to"] = "buffer on a goal" if on_goals else "buffer"
                    return action
        return None
