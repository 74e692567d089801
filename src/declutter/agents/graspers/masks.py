"""Where a pixel grasper gets the chosen object's mask, and the heightmap it acts on.

A sequencer names an object; a grasper that acts from pixels needs that object's mask. With
the oracle sequencer the object is a simulator body and its mask is the simulator's (an oracle
part); with a graph sequencer it is an instance of the sequencer's own segmentation.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from declutter.agents.base import Observation
from declutter.perception.inputs import depth_to_points
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap, project_label_map

# m: a grid moved to reach an object off the workspace keeps the object this far inside its
# edge (push starts within 10 cm of it, grasp candidates around it) ...
MOVED_GRID_INSET = 0.12
MOVED_GRID_STEP = 0.02  # m: ... and moves in whole steps, so one object keeps one grid
# With a ``top_split`` segmenter, objects this close to the workspace's edge are grasped from a
# moved grid too (``MaskSource.edge_band``): part of them lies off the workspace's own grid.
EDGE_BAND_M = 0.04
STRAY_BASE = 10_000  # a graph sequencer names stray k (``Segmenter.last_strays``) STRAY_BASE + k
# An instance mostly hidden after a grasp is judged lifted on what shows, if at least this much
# shows and this share of it was emptied. One paired with the grasped one's goal (a piece the
# segmenter cut off it) needs only this share of its cells to show: the bowl of a spoon cut off
# its handle, 166 cells, showed 40 past the hand, all emptied (rot-swap episode 84, session 33).
HIDDEN_JUDGE_CELLS = 100  # 4 cm²
HIDDEN_JUDGE_PIECE_SHARE = 0.2
HIDDEN_GONE_SHARE = 0.8
# m: a piece that came up with the hand comes this near the grasp point (the hand's half-length).
# The arm reaching for a tennis ball hid two thirds of the foam brick placed 34 cm away; half of
# what showed read as emptied, the brick counted as lifted with the ball, and the ball, a
# non-target, was buffered as the brick, off the workspace (rot-sel episode 12).
LIFT_REACH_M = 0.11


@dataclass
class TargetView:
    """The observation on the workspace grid: colour, height and the target's cells."""

    color: np.ndarray
    height: np.ndarray
    mask: np.ndarray


class MaskSource(ABC):
    name = "masks"
    uses_ground_truth = False

    def reset(self, ground_truth=None) -> None:
        pass

    @abstractmethod
    def image_mask(self, obs: Observation, obj) -> np.ndarray:
        """(H, W) bool: the camera pixels of object ``obj``."""

    def view(self, obs: Observation, obj, workspace: WorkspaceConfig) -> TargetView:
        """The current image on the workspace grid with ``obj``'s cells."""
        return target_view(obs, self.image_mask(obs, obj), workspace)

    def view_reaching(self, obs: Observation, obj, workspace: WorkspaceConfig) -> tuple[TargetView, WorkspaceConfig]:
        """The view of ``obj`` on ``workspace``, or, if the median of its camera points lies off
        it (knocked off the workspace onto the table), on the same grid moved over it: an object
        pushed off the workspace could otherwise never be picked again (each of the learned
        grasper's 19 failures in 36 rot-clutter-sel episodes left an object off the workspace,
        on the table or in the bin). No pose is read. Nothing stops it at the bin or beyond the
        arm's reach: rules that did were measured and dropped (README, "In the full task,
        session 12")."""
        view = self.view(obs, obj, workspace)
        xy = self._median_xy(obs, obj)
        if xy is None:
            return view, workspace
        moved = grid_over(workspace, *xy, keep_within=self.edge_band())
        if moved == workspace:
            return view, workspace
        return target_view(obs, self.image_mask(obs, obj), moved), moved

    def edge_band(self) -> float:
        """How far inside the workspace's edge an object must lie for ``view_reaching`` to keep
        the workspace's own grid (m); 0: only objects off it get a moved grid."""
        return 0.0

    def adopt_volume_ratio(self) -> float | None:
        """How many times the volume of a held object and a piece that came up with it may
        differ from the volume of the piece's goal object for the held object to be adopted
        as that target; None: no volume check."""
        return None

    def _median_xy(self, obs: Observation, obj) -> tuple[float, float] | None:
        if obs.depth is None:
            return None
        pixels = np.flatnonzero(self.image_mask(obs, obj).ravel() & (obs.depth.ravel() > 0))
        if not len(pixels):
            return None
        pts = depth_to_points(obs.depth, obs.intrinsics, obs.extrinsics, pixels=pixels)
        pts = pts[np.isfinite(pts).all(axis=1)]
        return (float(np.median(pts[:, 0])), float(np.median(pts[:, 1]))) if len(pts) else None

    def goal_region(self, obs: Observation, obj, workspace: WorkspaceConfig) -> np.ndarray | None:
        """Heightmap-grid bool footprint of the goal object matched to ``obj``; None if ``obj``
        is a non-target (nothing in the goal image is it). The placer needs it; graspers do not."""
        raise NotImplementedError(f"{self.name} masks do not know which goal object is which")

    def goal_turn(self, obs: Observation, obj) -> float | None:
        """The planar turn (rad) that takes ``obj`` to its goal pose, as perception estimates
        it; None where it has no estimate."""
        return None

    def claim_goal(self, obs: Observation, obj, workspace: WorkspaceConfig) -> np.ndarray | None:
        """For unpaired ``obj``, about to go to the bin: the footprint of a goal it looks more like
        than what is paired with it, now paired with it; None (the bin) where there is none."""
        return None

    def off_workspace(self, obs: Observation, obj) -> bool:
        """Whether ``obj`` is a stray: an object seen off the workspace, which perception has not
        matched (it comes back onto the workspace first). False where masks are bodies."""
        return False

    def may_be_target(self, obs: Observation, obj) -> bool:
        """Whether ``obj``, paired with no goal object, may yet be one (see
        ``PerceivedScene.may_be_target``); False where pairing is certain."""
        return False

    def lifted_with(
        self,
        obs: Observation,
        obj,
        gone: np.ndarray,
        seen: np.ndarray,
        share: float,
        grasp_xy=None,
        judge_cells: int = HIDDEN_JUDGE_CELLS,
    ) -> list:
        """Other objects of the grasp-time frame with at least ``share`` of their ``seen``
        cells in ``gone`` (heightmap cells emptied by the grasp): pieces of the object in the
        hand that the segmentation split off. Empty where objects are bodies, not instances.
        An instance with less than ``share``² of its cells in view is judged on what shows if
        ``judge_cells`` show (``HIDDEN_JUDGE_CELLS``); given the grasp point ``grasp_xy``, one
        that comes no nearer to it than ``LIFT_REACH_M`` is not judged."""
        return []


class OracleBodyMasks(MaskSource):
    """The simulator's mask of a body (privileged: an oracle part)."""

    name = "oracle"
    uses_ground_truth = True

    def reset(self, ground_truth=None) -> None:
        if ground_truth is None:
            raise ValueError("oracle masks need ground truth")
        self.gt = ground_truth

    def image_mask(self, obs: Observation, obj) -> np.ndarray:
        return self.gt.segmentation(obs) == obj

    def goal_region(self, obs: Observation, obj, workspace: WorkspaceConfig) -> np.ndarray | None:
        if not self.gt.is_target(obj):
            return None
        labels = (self.gt.episode.goal_image.segmentation == obj).astype(np.int32) - 1  # 0 on it, -1 off
        return project_label_map(labels, obs.goal_depth, obs.intrinsics, obs.extrinsics, workspace) == 0


class SequencerInstanceMasks(MaskSource):
    """The instance mask of the graph sequencer's last segmentation of this frame."""

    name = "sequencer"

    def __init__(self, sequencer):
        self.sequencer = sequencer

    @property
    def uses_ground_truth(self) -> bool:
        return self.sequencer.uses_ground_truth

    def image_mask(self, obs: Observation, obj) -> np.ndarray:
        return self.sequencer.image_mask(obj)

    def view(self, obs: Observation, obj, workspace: WorkspaceConfig) -> TargetView:
        """From the sequencer's own projection of this frame (no second projection)."""
        scene = self.sequencer.last_scene
        if scene is None or scene.color is None or scene.current.shape != workspace.shape:
            return super().view(obs, obj, workspace)
        return TargetView(scene.color, scene.height, scene.current == obj)

    def goal_region(self, obs: Observation, obj, workspace: WorkspaceConfig) -> np.ndarray | None:
        scene = self.sequencer.last_scene
        if scene is None:
            raise RuntimeError("the sequencer has not perceived this frame yet")
        return scene.goal_region(obj)

    def goal_turn(self, obs: Observation, obj) -> float | None:
        """The matcher's own rotation estimate (colour and height turned onto the goal
        instance), if the sequencer's matcher makes one."""
        scene, rotations = self.sequencer.last_scene, getattr(self.sequencer.matcher, "rotations", None)
        if scene is None or rotations is None or scene.match.get(obj) is None:
            return None
        return rotations({obj: scene.match[obj]}).get(obj)

    def off_workspace(self, obs: Observation, obj) -> bool:
        return obj >= STRAY_BASE and self.sequencer.last_strays is not None

    def claim_goal(self, obs: Observation, obj, workspace: WorkspaceConfig) -> np.ndarray | None:
        if self.sequencer.claim_goal(obj) is None:
            return None
        return self.goal_region(obs, obj, workspace)

    def edge_band(self) -> float:
        """``EDGE_BAND_M`` with a ``top_split`` segmenter: a padlock knocked to 4 mm inside the
        edge showed a third of itself on the grid, and the two pushes the grasper tried there
        were out of reach (rot-clutter-sel episode 94, session 38)."""
        return EDGE_BAND_M if self.sequencer.segmenter.top_split else 0.0

    def adopt_volume_ratio(self) -> float | None:
        """The matcher's ``volume_tolerance`` where it weighs volumes (``learned-volume``): a
        screwdriver leaning on a soup can fell as the can came up, read as lifted with it, and
        the can was placed on the screwdriver's goal, the hand off the workspace
        (rot-clutter-sel episode 65, session 37)."""
        cfg = getattr(self.sequencer.matcher, "cfg", None)
        return cfg.volume_tolerance if getattr(cfg, "volume_weight", 0.0) else None

    def may_be_target(self, obs: Observation, obj) -> bool:
        scene = self.sequencer.last_scene
        return scene is not None and scene.may_be_target(obj)

    def lifted_with(
        self,
        obs: Observation,
        obj,
        gone: np.ndarray,
        seen: np.ndarray,
        share: float,
        grasp_xy=None,
        judge_cells: int = HIDDEN_JUDGE_CELLS,
    ) -> list:
        scene = self.sequencer.last_scene
        if scene is None or scene.current.shape != gone.shape:
            return []
        reach = None
        if grasp_xy is not None:
            rows, cols = np.indices(scene.current.shape)
            x, y = self.sequencer.cfg.workspace.to_world(rows, cols)
            reach = np.hypot(x - grasp_xy[0], y - grasp_xy[1]) <= LIFT_REACH_M
        goal = scene.match.get(obj)

        def judge(i, cells) -> float:
            """Cells that must show for a mostly hidden instance to be judged on what shows."""
            piece = goal is not None and scene.match.get(int(i)) == goal
            return min(judge_cells, HIDDEN_JUDGE_PIECE_SHARE * cells.sum()) if piece else judge_cells

        out = []
        for i in np.unique(scene.current):
            cells = scene.current == i
            visible = int((cells & seen).sum())
            # A placed one counts too: the segmenter cut a tennis ball 3 cm off its goal in two,
            # the piece off the goal went unpaired, and binning it binned the ball (rot-swap-sel).
            if i < 0 or i == obj or (reach is not None and not (cells & reach).any()):
                continue
            emptied = int((gone & cells & seen).sum())
            if visible >= share * share * cells.sum():
                if emptied >= share * visible:
                    out.append(int(i))
            elif visible >= judge(i, cells) and emptied >= HIDDEN_GONE_SHARE * visible:
                # Mostly hidden by the hand and what it holds, but what shows is all gone: the
                # screwdriver's shaft, cut off the handle that was grasped, showed 173 of its 781
                # cells, every one emptied, and the screwdriver went to the bin (rot episode 9).
                out.append(int(i))
        return out


def grid_over(
    workspace: WorkspaceConfig, x: float, y: float, inset: float = MOVED_GRID_INSET, keep_within: float = 0.0
) -> WorkspaceConfig:
    """``workspace`` itself if (x, y) lies on it, at least ``keep_within`` inside its edge;
    otherwise the same grid moved, in whole ``MOVED_GRID_STEP`` steps, the least that puts
    (x, y) ``inset`` inside its edge."""
    b = workspace.bounds
    k = keep_within
    if b[0, 0] + k <= x <= b[0, 1] - k and b[1, 0] + k <= y <= b[1, 1] - k:
        return workspace
    shift = []
    for v, (lo, hi) in ((x, b[0]), (y, b[1])):
        need = min(v - (lo + inset), 0.0) + max(v - (hi - inset), 0.0)  # < 0 below, > 0 above
        shift.append(np.sign(need) * np.ceil(abs(need) / MOVED_GRID_STEP - 1e-9) * MOVED_GRID_STEP)
    centre = (round(float(workspace.center[0] + shift[0]), 6), round(float(workspace.center[1] + shift[1]), 6))
    return WorkspaceConfig(center=centre, size=workspace.size, pixel_size=workspace.pixel_size)


def target_view(obs: Observation, image_mask: np.ndarray, workspace: WorkspaceConfig) -> TargetView:
    """Project the current RGB-D and the object's pixels onto the workspace heightmap."""
    if obs.rgb is None or obs.depth is None:
        raise ValueError("a pixel grasper needs the current RGB-D image")
    color, height, labels = project_heightmap(
        obs.rgb, obs.depth, obs.intrinsics, obs.extrinsics, workspace, labels=image_mask.astype(np.int32)
    )
    return TargetView(color, height, labels == 1)
