"""Heuristic grasper baseline from depth alone: principal axes of the target's mask.

It closes the fingers across the mask's minor axis (and a few yaws and offsets around it),
at a height set by the target's top, and takes the first grasp whose finger pads and hand
would touch nothing standing higher than the fingertips; when none is free, it pushes the
target away from the mass of its neighbours. No learning and no ground truth beyond the mask.
An object off the workspace is seen on the same grid moved over it, as the learned grasper
sees it (``MaskSource.view_reaching``); pushes always end on the workspace.
"""

from __future__ import annotations

import math

import numpy as np

from declutter.agents.base import Action, Grasper, Observation
from declutter.agents.graspers.masks import MaskSource
from declutter.simulation.heightmap import WorkspaceConfig
from declutter.simulation.primitives import PUSH_LENGTH, grasp_height_for_top
from declutter.simulation.robot import FINGERTIP_BELOW_TARGET

MAX_WIDTH = 0.072  # m: the widest span the 8 cm opening closes on
FINGER_INNER, FINGER_OUTER, FINGER_HALF_DEPTH = 0.040, 0.060, 0.012
HAND_HALF_LENGTH, HAND_HALF_DEPTH, HAND_ABOVE_TIPS = 0.11, 0.038, 0.044  # the hand above the fingers
CLEARANCE = 0.006  # m: a cell this much above the fingertips is in their way
NEIGHBOUR_REACH = 0.12  # m: neighbours this close decide the push direction
PUSH_START_MAX_HEIGHT = 0.012


class HeuristicGrasper(Grasper):
    name = "heuristic"
    chooses_push = True
    needs_images = True

    def __init__(self, masks: MaskSource, workspace: WorkspaceConfig | None = None):
        self.masks = masks
        self.workspace = workspace or WorkspaceConfig()
        self._grid = self.workspace  # the grid of this decision's view
        self.uses_ground_truth = masks.uses_ground_truth

    def reset(self, ground_truth=None) -> None:
        self.masks.reset(ground_truth)
        self._tries: dict = {}

    def plan(self, obs: Observation, obj, allow_push: bool = True) -> Action | None:
        view, self._grid = self.masks.view_reaching(obs, obj, self.workspace)
        if not view.mask.any():
            return None
        xy = self._cells_xy(view.mask)
        key = (obj, *np.round(xy.mean(axis=0), 2))  # a moved object starts afresh
        tries = self._tries.get(key, 0)
        grasps = self._grasps(view, xy)
        if grasps and tries < 3:
            self._tries[key] = tries + 1
            x, y, yaw, gz = grasps[tries % len(grasps)]
            return Action("grasp", x, y, yaw, gz, info={"object": obj})
        if not allow_push:
            return None
        push = self._push(view, xy, tries)
        self._tries[key] = tries + 1
        return push

    # ------------------------------------------------------------------ geometry
    def _cells_xy(self, mask: np.ndarray) -> np.ndarray:
        return self._grid.mask_xy(mask)

    def _all_xyz(self, height: np.ndarray, above: float) -> np.ndarray:
        rows, cols = np.nonzero(height > above)
        return np.stack([*self._grid.to_world(rows, cols), height[rows, cols]], axis=1)

    def _grasps(self, view, xy: np.ndarray) -> list[tuple[float, float, float, float]]:
        """Collision-free (x, y, yaw, z) grasps, best first."""
        center = xy.mean(axis=0)
        cov = np.cov((xy - center).T) if len(xy) > 2 else np.eye(2)
        evals, evecs = np.linalg.eigh(cov)
        minor = math.atan2(evecs[1, 0], evecs[0, 0])  # eigh sorts ascending: column 0 is the minor axis
        target_top = float(view.height[view.mask].max())
        scene = self._all_xyz(view.height, 0.004)
        out = []
        for dyaw in (0.0, 0.2, -0.2, 0.4, -0.4, math.pi / 2):
            yaw = minor + dyaw
            c, s = math.cos(yaw), math.sin(yaw)
            u = (xy - center) @ np.array([c, s])
            v = (xy - center) @ np.array([-s, c])
            for v0 in (0.0, 0.012, -0.012, 0.024, -0.024):
                slab = np.abs(v - v0) < FINGER_HALF_DEPTH
                if slab.sum() < 3:
                    continue
                width = float(u[slab].max() - u[slab].min())
                if width > MAX_WIDTH:
                    continue
                u0 = 0.5 * (u[slab].max() + u[slab].min())
                gx, gy = center[0] + u0 * c - v0 * s, center[1] + u0 * s + v0 * c
                gz = grasp_height_for_top(target_top)
                tip = gz - FINGERTIP_BELOW_TARGET
                if self._fingers_hit(scene, gx, gy, yaw, tip):
                    continue
                out.append((abs(v0) + 0.5 * abs(dyaw) * 0.05 + 0.2 * width, (gx, gy, yaw, gz)))
        out.sort(key=lambda t: t[0])
        return [g for _, g in out]

    def _fingers_hit(self, scene: np.ndarray, x, y, yaw, tip) -> bool:
        c, s = math.cos(yaw), math.sin(yaw)
        d = scene[:, :2] - (x, y)
        u, v = d @ np.array([c, s]), d @ np.array([-s, c])
        pads = (np.abs(u) > FINGER_INNER) & (np.abs(u) < FINGER_OUTER) & (np.abs(v) < FINGER_HALF_DEPTH)
        hand = (np.abs(u) < HAND_HALF_LENGTH) & (np.abs(v) < HAND_HALF_DEPTH) & (scene[:, 2] > tip + HAND_ABOVE_TIPS)
        return bool((pads & (scene[:, 2] > tip + CLEARANCE)).any() or hand.any())

    def _push(self, view, xy: np.ndarray, rank: int) -> Action | None:
        """Push from behind the target, away from its neighbours; next-best direction on a retry."""
        center = xy.mean(axis=0)
        others = self._all_xyz(np.where(view.mask, 0.0, view.height), 0.01)
        near = others[np.linalg.norm(others[:, :2] - center, axis=1) < NEIGHBOUR_REACH] if len(others) else others
        away = center - near[:, :2].mean(axis=0) if len(near) else np.array([1.0, 0.0])
        base = math.atan2(away[1], away[0])
        yaws = sorted((k * math.pi / 8 for k in range(16)), key=lambda a: abs(math.remainder(a - base, 2 * math.pi)))
        b, s = self.workspace.bounds, self.workspace.pixel_size
        g = self._grid.bounds  # the view's grid
        free = []
        for yaw in yaws:
            dvec = np.array([math.cos(yaw), math.sin(yaw)])
            start = center + (float(((xy - center) @ dvec).min()) - 0.025) * dvec
            end = center + (PUSH_LENGTH - 0.025) * dvec
            if not (b[0, 0] + 0.03 < end[0] < b[0, 1] - 0.03 and b[1, 0] + 0.03 < end[1] < b[1, 1] - 0.03):
                continue
            r, c = int((start[0] - g[0, 0]) / s), int((start[1] - g[1, 0]) / s)
            k = int(0.012 / s)
            win = view.height[max(r - k, 0) : r + k + 1, max(c - k, 0) : c + k + 1]
            if win.size and float(win.max()) < PUSH_START_MAX_HEIGHT:
                free.append((float(start[0]), float(start[1]), yaw))
        if not free:
            return None
        x, y, yaw = free[rank % len(free)]
        return Action("push", x, y, yaw)
