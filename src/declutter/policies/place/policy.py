"""Deciding a place from PlaceNet's match scores: the goal, a buffer, or the bin.

1. The template (current features at the grasp, masked to the object) is matched against the
   goal features at ``inference_rotations`` turns. Given the footprint of the goal object that
   perception matched to this one (``goal_region``), only places that put the grasp point on
   it count; a non-target never gets here (its matcher sends it to the bin). Without one, an
   object whose best match does not beat the learned none logit is a non-target: the bin.
2. An occupancy term, the number of the object's template cells that would land on something
   standing in the scene now, is subtracted (``occupancy_weight`` per cell) near the best
   match, or over the whole goal if that match lands on something standing though the goal
   is free; rotations the wrist cannot turn to are ruled out.
3. If its goal is taken (a swap), the object goes to a buffer, the free cell nearest to where
   it was grasped that covers nothing standing now and no object's goal, unturned, and out of
   the camera's blind spots in the goal image where there is such a cell. Taken: with
   a matched goal footprint, by the sequencer's rule (other objects cover enough of it, see
   ``graphs.perceived.covers``), so the two parts agree; without one, when the best match lands
   on occupied cells.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from declutter.graphs.perceived import covers
from declutter.policies.place.configuration import PlaceConfig
from declutter.policies.place.modeling import PlaceNet, correlate, turn
from declutter.policies.push_grasp.inputs import cell_to_world, network_input, pooled, standing_points
from declutter.simulation.gripper import gripper_hits
from declutter.simulation.heightmap import WorkspaceConfig
from declutter.simulation.robot import Panda

OCCUPIED_HEIGHT = 0.01  # m
GOAL_TAKEN_CELLS = 6  # network cells of the object on something standing: its goal is taken
RELEASE_LIFTS = (0.0, 0.02, 0.04)  # m: release heights tried above the usual one
REGION_MARGIN = 2  # network cells around the matched goal footprint the grasp point may land on
NEAR_CELLS = 2  # network cells around the best match that the gripper clearance search tries
BUFFER_MARGIN = 2  # cells kept free around a buffer placement
GOAL_MARGIN = 4  # cells (1.6 cm) a buffer placement keeps off every goal footprint
AVOID_BUFFER_M = 0.05  # a buffer place the arm could not reach rules out the table this near it
BUFFER_CLEARANCE_TRIES = 300  # free buffer cells, nearest first, that the gripper clearance check tries
AVOID_TURN = math.radians(15)  # a failed turn rules out the turns this near it
TURN_WINDOW = math.radians(45)  # turns further than this from the matcher's estimate are ruled out


@dataclass
class PlaceDecision:
    to: str  # goal | buffer | bin
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0  # gripper closing-axis yaw at release
    turn: float = 0.0  # how far the object is turned (rad)
    score: float = math.nan
    none_logit: float = math.nan
    overlap: float = 0.0
    lift: float = 0.0  # let go this much higher than grasped (m): the hand clears a tall neighbour
    # Occupied cells under the best match, when it landed on something standing and gave way to
    # the best free pose (``decide``); 0 when it did not.
    match_overlap: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)


def carry(point: np.ndarray, frm: np.ndarray, to: np.ndarray, turn: float) -> np.ndarray:
    """Where ``point`` goes under the planar rigid motion that takes ``frm`` to ``to`` and turns
    by ``turn`` about it."""
    c, s = math.cos(turn), math.sin(turn)
    d = point - frm
    return to + np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def grasp_point(mask: np.ndarray, ws: WorkspaceConfig, offset=(0.0, 0.0)) -> np.ndarray:
    """The object's cell (world x, y) nearest to its mask centroid moved by ``offset``: grasp
    points lie on the object."""
    xy = ws.mask_xy(mask)
    aim = xy.mean(axis=0) + offset
    return xy[int(np.argmin(np.linalg.norm(xy - aim, axis=1)))]


def turn_distance(angles: np.ndarray, turn: float) -> np.ndarray:
    """How far (rad, in [0, pi]) each of ``angles`` is from ``turn``, the short way round."""
    return np.abs((angles - turn + math.pi) % (2 * math.pi) - math.pi)


def bounding_box(cells: np.ndarray, margin: int = 0, side: int | None = None) -> tuple[int, int, int, int]:
    """(r0, r1, c0, c1), half-open, of a non-empty bool grid's true cells, ``margin`` cells
    wider on each side, inside a ``side`` x ``side`` grid."""
    rows, cols = np.flatnonzero(cells.any(axis=1)), np.flatnonzero(cells.any(axis=0))
    n = cells.shape[0] if side is None else side
    return (
        max(int(rows[0]) - margin, 0),
        min(int(rows[-1]) + 1 + margin, n),
        max(int(cols[0]) - margin, 0),
        min(int(cols[-1]) + 1 + margin, n),
    )


def goal_input(color: np.ndarray, height: np.ndarray, cfg: PlaceConfig) -> torch.Tensor:
    """(1, 4, grid, grid): the goal heightmap's colour and height (no mask)."""
    dummy = np.ones(height.shape, dtype=bool)
    return network_input(color, height, dummy, _as_grasp_cfg(cfg))[:, :4]


def current_input(color: np.ndarray, height: np.ndarray, mask: np.ndarray, cfg: PlaceConfig) -> torch.Tensor:
    """(1, 5, grid, grid): the current heightmap and the grasped object's mask."""
    return network_input(color, height, mask, _as_grasp_cfg(cfg))


def _as_grasp_cfg(cfg: PlaceConfig):
    from declutter.policies.push_grasp.configuration import PushGraspConfig

    return PushGraspConfig(input_stride=cfg.input_stride, grid=cfg.grid, height_scale=cfg.height_scale, trunk="tiny")


def wrist_yaw(grasp_yaw: float, turn_by: float) -> float | None:
    """The closing-axis yaw that turns the held object by ``turn_by``, inside the wrist window."""
    for k in (0, 1, -1, 2, -2):
        y = grasp_yaw + turn_by + 2 * math.pi * k
        if Panda.wrist_can_turn_to(y):
            return y
    return None


def grown(cells: torch.Tensor, margin: int) -> torch.Tensor:
    """(G, G) 0/1 cells dilated by ``margin`` cells each way (a square neighbourhood)."""
    return torch.nn.functional.max_pool2d(cells[None, None], 2 * margin + 1, 1, margin)[0, 0]


def _refined_turn(
    turn_by: float, yaw: float, step: float, grasp_yaw: float, turn_prior: float | None, avoid_turns
) -> tuple[float, float]:
    """(turn, closing-axis yaw at release): the match picks the turn to one rotation step (10
    degrees); the matcher's own estimate, when it falls within that step, not near a turn that
    just failed, and the wrist can make it, is finer (median error 1.7 degrees on rot-sel)."""
    if turn_prior is None or turn_distance(np.array([turn_by]), turn_prior)[0] > step:
        return turn_by, yaw
    if (turn_distance(np.asarray(avoid_turns, dtype=float), turn_prior) < AVOID_TURN).any():
        return turn_by, yaw
    fine = turn_by + math.remainder(turn_prior - turn_by, 2 * math.pi)
    fine_yaw = wrist_yaw(grasp_yaw, fine)
    return (turn_by, yaw) if fine_yaw is None else (fine, fine_yaw)


class PlacePolicy:
    def __init__(self, net: PlaceNet, workspace: WorkspaceConfig | None = None):
        self.net = net.eval()
        self.cfg = net.config
        self.workspace = workspace or WorkspaceConfig()
        self._goal_cache: tuple = (None, None, None)

    @classmethod
    def from_pretrained(cls, folder: str | Path, workspace: WorkspaceConfig | None = None) -> PlacePolicy:
        return cls(PlaceNet.from_pretrained(folder), workspace)

    def cell(self, x: float, y: float, grid: WorkspaceConfig | None = None) -> tuple[int, int]:
        """Network cell of (x, y) on the workspace (or on ``grid``, a moved copy), clipped to it."""
        ws = grid or self.workspace
        b, step = ws.bounds, ws.pixel_size * self.cfg.input_stride
        n = self.cfg.grid - 1
        return int(np.clip((x - b[0, 0]) // step, 0, n)), int(np.clip((y - b[1, 0]) // step, 0, n))

    def _goal(self, goal_color: np.ndarray, goal_height: np.ndarray):
        key = hash(goal_height.tobytes())  # the goal stays put all episode: encode it once
        if self._goal_cache[0] != key:
            feats = self.net.goal_features(goal_input(goal_color, goal_height, self.cfg))
            occupied = pooled(goal_height > OCCUPIED_HEIGHT, self.cfg.input_stride)
            self._goal_cache = (key, feats, occupied)
        return self._goal_cache[1], self._goal_cache[2]

    @torch.no_grad()
    def decide(
        self,
        goal_color: np.ndarray,
        goal_height: np.ndarray,
        grasp_color: np.ndarray,
        grasp_height: np.ndarray,
        grasp_mask: np.ndarray,
        grasp_xy: tuple[float, float],
        grasp_yaw: float,
        now_height: np.ndarray,
        goal_region: np.ndarray | None = None,
        allow_buffer: bool = True,
        fingertip_z: float | None = None,
        anchor_xy: tuple[float, float] | None = None,
        turn_prior: float | None = None,
        avoid_turns: tuple[float, ...] | list[float] = (),
        avoid_buffers: tuple | list = (),
        goal_unseen: np.ndarray | None = None,
    ) -> PlaceDecision:
        """Where the object grasped at ``grasp_xy`` (seen then as ``grasp_*``) goes now;
        ``goal_region`` (heightmap-grid bool) is its matched goal object's footprint, if known.
        ``allow_buffer=False`` places at the best free pose near the goal even if it is taken;
        ``fingertip_z`` (the fingertips' height at release) turns on the gripper clearance check.

        ``anchor_xy`` (default: the grasp point) centres the template: PlaceNet was trained on
        templates within a centimetre or so of the object's centre (``grasp_point``), and a
        screwdriver grasped near one end, matched from there, was put down turned end for end.
        The match says where the anchor goes; the grasp point follows it rigidly (``carry``).

        ``turn_prior`` (rad), the matcher's own estimate of the turn, keeps the turn within
        ``TURN_WINDOW`` of it: PlaceNet's scores for a long unseen object (a screwdriver) peak
        twice, half a turn apart, and the wrong peak sometimes wins; the matcher's template
        check, colour and height turned onto the goal instance, tells the ends apart.
        ``avoid_turns``: turns whose place just failed (the arm could not reach the pose) are
        ruled out, with their neighbours, if any other turn is left; ``avoid_buffers``: (x, y)
        of buffer places that failed so, and ``goal_unseen``: the heightmap cells the goal image
        does not see (see :meth:`decide_buffer`)."""
        cfg = self.cfg
        goal_feats, goal_occupied = self._goal(goal_color, goal_height)
        grasp_xy = np.asarray(grasp_xy, dtype=float)
        anchor = grasp_xy if anchor_xy is None else np.asarray(anchor_xy, dtype=float)
        row, col = self.cell(*anchor)
        current = current_input(grasp_color, grasp_height, grasp_mask, cfg)
        template = self.net.template(current, row, col)
        angles = torch.tensor(cfg.angles(cfg.inference_rotations), dtype=torch.float32)
        region = None if goal_region is None else self.region_cells(goal_region)
        # Only places on the goal footprint count: score just its bounding box (see correlate),
        # with the cells around it that the search near the best match looks at.
        window = None if region is None else bounding_box(region, NEAR_CELLS, cfg.grid)
        logits = self._full(self.net.scores(goal_feats, template, angles, window).numpy(), window, -np.inf)
        none = float(self.net.none_logit)
        if region is not None:
            logits = np.where(region[None], logits, -np.inf)
        elif goal_region is None and logits.max() < none:
            return PlaceDecision("bin", score=float(logits.max()), none_logit=none)
        # The object's own cells, turned like the template, against what stands there now.
        footprint = self._footprints(current, row, col, angles)
        now = self._occupied(now_height)
        overlap = self._full(correlate(now[None], footprint[:, None], window).numpy(), window, 0.0)
        yaws = [wrist_yaw(grasp_yaw, float(a)) for a in angles]
        feasible = np.array([y is not None for y in yaws])
        if turn_prior is not None:
            near = turn_distance(angles.numpy(), turn_prior) <= TURN_WINDOW + 1e-4
            if (feasible & near).any():
                feasible &= near
        for failed in avoid_turns:
            near = turn_distance(angles.numpy(), failed) < AVOID_TURN
            if (feasible & ~near).any():
                feasible &= ~near
        logits = np.where(feasible[:, None, None], logits, -np.inf)
        r, i, j = np.unravel_index(int(np.argmax(logits)), logits.shape)
        if goal_region is not None:
            taken = covers(now_height > OCCUPIED_HEIGHT, goal_region)
        else:
            taken = overlap[r, i, j] >= GOAL_TAKEN_CELLS
        if taken and allow_buffer:
            return self._buffer(
                footprint,
                now,
                goal_occupied,
                grasp_xy,
                anchor,
                grasp_yaw,
                float(logits[r, i, j]),
                none,
                avoid_buffers,
                self._hidden(goal_unseen),
                now_height,
                fingertip_z,
            )
        score = logits - cfg.occupancy_weight * overlap  # the best free pose near the match
        match_overlap = 0.0
        if overlap[r, i, j] >= GOAL_TAKEN_CELLS and np.isfinite(score).any():
            # The best match lands on something standing though the goal is free: a broken goal
            # instance matched the turned template best (rot episode 35, session 43: a
            # screwdriver's shaft set across the placed can, 122 cells on it). The best pose
            # with the occupancy term counted over the whole goal, not only near that match.
            match_overlap = float(overlap[r, i, j])
            r, i, j = np.unravel_index(int(np.argmax(score)), score.shape)

        def hand_at(rr: int, ii: int, jj: int, turn_by: float | None = None) -> np.ndarray:
            """Where the grasp point goes if the anchor lands on cell (ii, jj) turned by rotation
            rr (or by ``turn_by``, rad)."""
            landing = np.asarray(cell_to_world(ii, jj, self.workspace, cfg.input_stride))
            return carry(grasp_xy, anchor, landing, float(angles[rr]) if turn_by is None else turn_by)

        r, i, j, lift = self._near_best(score, r, i, j, yaws, now_height, fingertip_z, hand_at)
        turn_by, yaw = _refined_turn(
            float(angles[r]), yaws[r], 2 * math.pi / len(angles), grasp_yaw, turn_prior, avoid_turns
        )
        x, y = hand_at(r, i, j, turn_by)
        return PlaceDecision(
            "goal",
            float(x),
            float(y),
            yaw,
            turn_by,
            float(logits[r, i, j]),
            none,
            float(overlap[r, i, j]),
            lift,
            match_overlap,
        )

    def _near_best(self, score, r, i, j, yaws, now_height, fingertip_z, hand_at) -> tuple[int, int, int, float]:
        """(rotation, row, col, lift): the best-scoring pose within ``NEAR_CELLS`` and one rotation step
        of the match whose open gripper, lowered to ``fingertip_z``, touches nothing standing now;
        failing that, the same a little higher up (``RELEASE_LIFTS``: the object drops a few cm);
        failing that, or with no height given, the best pose. The hand setting a target down
        beside a tall neighbour would knock it over."""
        n = len(yaws)
        options = []
        for rr in {r, (r - 1) % n, (r + 1) % n}:
            if yaws[rr] is None:
                continue
            for ii in range(max(i - NEAR_CELLS, 0), min(i + NEAR_CELLS + 1, score.shape[1])):
                for jj in range(max(j - NEAR_CELLS, 0), min(j + NEAR_CELLS + 1, score.shape[2])):
                    if np.isfinite(score[rr, ii, jj]) or rr == r:
                        options.append((float(score[rr, ii, jj]), rr, ii, jj))
        options.sort(key=lambda o: -o[0])
        best = next(o[1:] for o in options if o[1] == r) + (0.0,)  # the match's own rotation
        if fingertip_z is None:
            return best
        points = standing_points(now_height, self.workspace, *hand_at(r, i, j))
        for lift in RELEASE_LIFTS:
            for _, rr, ii, jj in options:
                if not gripper_hits(points, hand_at(rr, ii, jj), yaws[rr], 0.0, 0.0, fingertip_z + lift):
                    return rr, ii, jj, lift
        return best

    def within_region(self, logits: np.ndarray, goal_region: np.ndarray) -> np.ndarray:
        """Logits of places whose grasp cell lands on (or next to) the goal footprint; all of
        them if the footprint is empty on the network grid."""
        region = self.region_cells(goal_region)
        return logits if region is None else np.where(region[None], logits, -np.inf)

    def region_cells(self, goal_region: np.ndarray) -> np.ndarray | None:
        """Network cells (bool) on or within ``REGION_MARGIN`` of the goal footprint; None if
        the footprint is empty on the network grid."""
        region = self._network_cells(goal_region, "goal region")
        if not region.any():
            return None
        return grown(region, REGION_MARGIN).numpy() > 0.5

    def _full(self, maps: np.ndarray, window: tuple[int, int, int, int] | None, fill: float) -> np.ndarray:
        """(R, G, G) maps from a window's (see ``correlate``), ``fill`` outside it."""
        if window is None:
            return maps
        r0, r1, c0, c1 = window
        out = np.full((len(maps), self.cfg.grid, self.cfg.grid), fill, dtype=maps.dtype)
        out[:, r0:r1, c0:c1] = maps
        return out

    def _footprints(self, current: torch.Tensor, row: int, col: int, angles: torch.Tensor) -> torch.Tensor:
        """(R, crop, crop) 0/1: the grasped object's cells around the grasp, turned by each angle."""
        n, h = self.cfg.crop, self.cfg.crop // 2
        mask = torch.nn.functional.pad(current[0, 4:5], (h, h, h, h))[:, row : row + n, col : col + n]
        return (turn(mask, angles)[:, 0] > 0.5).float()

    def _occupied(self, height: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(pooled(height > OCCUPIED_HEIGHT, self.cfg.input_stride).astype(np.float32))

    @torch.no_grad()
    def decide_buffer(
        self,
        view,
        grasp_xy,
        grasp_yaw: float,
        now_height: np.ndarray,
        goal_height: np.ndarray,
        anchor_xy=None,
        avoid: tuple | list = (),
        view_grid: WorkspaceConfig | None = None,
        goal_unseen: np.ndarray | None = None,
        fingertip_z: float | None = None,
    ):
        """A buffer place for the object seen in ``view`` (colour, height, mask at grasp time),
        at least ``AVOID_BUFFER_M`` from each (x, y) in ``avoid`` (buffer places the arm could
        not reach: the nearest free spot was tried three times over, then the target binned).
        ``view_grid``: the grid ``view`` is on, if not the workspace (an object picked up off
        it: the buffer on the workspace nearest to where it lay brings it back).

        ``goal_unseen`` (heightmap-grid bool): cells the goal image does not see, behind the
        goal objects from the camera. A buffer there is kept for when no other cell is free:
        once the goal objects stand, the object waiting there is hidden, and nothing is left
        to do with its goal unfilled (rot-swap episode 52: a padlock buffered 8 cm behind
        the soup can's goal vanished when the can was set on it). ``fingertip_z`` turns on the
        gripper clearance check (:meth:`_clear_buffer`)."""
        grasp_xy = np.asarray(grasp_xy, dtype=float)
        anchor = grasp_xy if anchor_xy is None else np.asarray(anchor_xy, dtype=float)
        row, col = self.cell(*anchor, grid=view_grid)
        current = current_input(view.color, view.height, view.mask, self.cfg)
        footprint = self._footprints(current, row, col, torch.zeros(1))
        goal_occupied = pooled(goal_height > OCCUPIED_HEIGHT, self.cfg.input_stride)
        return self._buffer(
            footprint,
            self._occupied(now_height),
            goal_occupied,
            grasp_xy,
            anchor,
            grasp_yaw,
            math.nan,
            math.nan,
            avoid,
            self._hidden(goal_unseen),
            now_height,
            fingertip_z,
        )

    def _hidden(self, unseen: np.ndarray | None) -> torch.Tensor | None:
        """Network cells with an unseen heightmap cell in them; None for no map."""
        return None if unseen is None else self._network_cells(unseen, "goal_unseen")

    def _network_cells(self, mask: np.ndarray, name: str) -> torch.Tensor:
        """A heightmap-grid bool mask pooled onto the network grid (0/1 float), after checking
        its shape (``name`` says which argument it was)."""
        side = self.cfg.grid * self.cfg.input_stride
        if mask.shape != (side, side):
            raise ValueError(f"{name} must be a ({side}, {side}) heightmap mask, got {mask.shape}")
        return torch.from_numpy(pooled(mask, self.cfg.input_stride).astype(np.float32))

    def _buffer(
        self,
        footprint,
        now,
        goal_occupied,
        grasp_xy,
        anchor,
        grasp_yaw,
        score,
        none,
        avoid,
        hidden,
        now_height: np.ndarray,
        fingertip_z: float | None,
    ) -> PlaceDecision:
        """Unturned, on free table that is no object's goal, nearest to where it lies (the
        footprint is centred on ``anchor``; the grasp point keeps its offset from it); where
        some such cell has no ``hidden`` cell under the footprint, one of those; with
        ``fingertip_z``, the nearest where the open gripper clears what stands in ``now_height``
        (see :meth:`_clear_buffer`)."""
        cfg = self.cfg
        goal = torch.from_numpy(goal_occupied.astype(np.float32))
        blocked = torch.maximum(grown(now.float(), BUFFER_MARGIN), grown(goal, GOAL_MARGIN))
        # Off the grid counts as blocked: pad with ones so the whole footprint stays inside.
        edge = torch.ones(cfg.grid, cfg.grid)
        edge[3:-3, 3:-3] = 0
        hits = correlate(torch.maximum(blocked, edge)[None], footprint[:1, None])[0].numpy()
        total = float(footprint[0].sum())
        inside = correlate(torch.ones(1, cfg.grid, cfg.grid), footprint[:1, None])[0].numpy()
        free = (hits < 0.5) & (inside > total - 0.5)
        cells = np.argwhere(free)
        step = self.workspace.pixel_size * cfg.input_stride
        hands = self.workspace.bounds[:, 0] + (cells + 0.5) * step + grasp_xy - anchor  # the grasp point's
        for ax, ay in avoid:  # buffer places that failed rule out the table near them
            keep = np.hypot(hands[:, 0] - ax, hands[:, 1] - ay) >= AVOID_BUFFER_M
            cells, hands = cells[keep], hands[keep]
        if hidden is not None and hidden.any() and len(cells):
            blind = correlate(hidden[None], footprint[:1, None])[0].numpy()[cells[:, 0], cells[:, 1]] >= 0.5
            cells, hands = (cells[~blind], hands[~blind]) if not blind.all() else (cells, hands)
        if not len(cells):
            return PlaceDecision("bin", score=score, none_logit=none)
        r0, c0 = self.cell(*anchor)
        hands = hands[np.argsort((cells[:, 0] - r0) ** 2 + (cells[:, 1] - c0) ** 2, kind="stable")]
        k, lift = self._clear_buffer(hands, grasp_yaw, now_height, fingertip_z)
        x, y = hands[k]
        return PlaceDecision("buffer", float(x), float(y), grasp_yaw, 0.0, score, none, lift=lift)

    def _clear_buffer(
        self, hands: np.ndarray, yaw: float, now_height: np.ndarray, fingertip_z: float | None
    ) -> tuple[int, float]:
        """(index into ``hands``, lift): the nearest of the first ``BUFFER_CLEARANCE_TRIES`` hand
        positions (nearest first) whose open gripper, lowered to ``fingertip_z``, touches nothing
        standing now, as :meth:`_near_best` checks a goal place; failing that, the same a little
        higher up; failing that, or with no height given, the nearest. The free-table check sees
        the object's own footprint only, and the fingers open past it: a screwdriver buffered
        3 cm from a soup can standing on its goal knocked the can over as the fingers opened, and
        the can, lying, rolled and went to the bin (rot-clutter-sel episode 1, session 33)."""
        if fingertip_z is None:
            return 0, 0.0
        tries = hands[:BUFFER_CLEARANCE_TRIES]
        centre = tries.mean(axis=0)
        reach = float(np.hypot(*(tries - centre).T).max()) + 0.15
        points = standing_points(now_height, self.workspace, *centre, radius=reach)
        for lift in RELEASE_LIFTS:
            for k, hand in enumerate(tries):
                if not gripper_hits(points, hand, yaw, 0.0, 0.0, fingertip_z + lift):
                    return k, lift
        return 0, 0.0
