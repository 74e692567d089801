"""Acting with the Q-network: masked Q-maps, the best (or an exploratory) pixel and rotation.

GRASP maps are masked to the target's cells, PUSH maps to free table near the target (a push
must start where the lowered fingers touch only the table, and a push far from the target
cannot free it); the action is the best cell over both.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from declutter.policies.push_grasp.configuration import PushGraspConfig
from declutter.policies.push_grasp.inputs import cell_to_world, network_input, pooled, standing_points
from declutter.policies.push_grasp.modeling import PushGraspNet
from declutter.simulation.gripper import FINGER_INNER, gripper_hits
from declutter.simulation.heightmap import WorkspaceConfig
from declutter.simulation.primitives import PUSH_LENGTH, grasp_height_for_top, grasp_target_z, push_path
from declutter.simulation.robot import FINGERTIP_BELOW_TARGET
from declutter.simulation.world import BinConfig

PUSH_START_MAX_HEIGHT = 0.012  # m: a push starts on bare table (fingers lowered to ~1 cm)
PUSH_REACH = 0.10  # m: pushes start within this distance of the target
FINGER_FOOTPRINT = 0.012  # m: half-size of the closed fingers' footprint at the push start
CLEAR_CANDIDATES = 200  # best actions checked for a gripper clear of neighbours (keep_clear)
REACH_CHECKS = 24  # candidates out of the arm's reach passed over per decision (2-4 ms a check)
GRASP_TOP_RADIUS = 0.012  # m: the target's top near the grasp point sets the grasp height
CENTRE_SLAB = 0.01  # m: half-width across the closing axis of the target strip a grasp is centred on
CENTRE_SHIFT_MAX = 0.03  # m: a grasp is moved at most this far along its closing axis
# m: a target strip this wide between the open fingers is not grasped (with ``keep_clear``).
# Measured on lone test objects at every 10 degrees: soup can 6.8-7.9 cm (7.9 at one angle of
# 48), tennis ball 6.0-7.2, padlock 4.6-8.1, cube 6.3-8.6 (7.9-8.6 where it jammed), brick
# 5.6-9.6 (8.1-9.6 where it jammed). The open hand is 8 cm.
WIDE_TARGET = 0.079
# m: of the clear grasps, one across a narrower strip than this is taken before a wider one
# (``keep_clear``). 40 grasps of a lone foam brick (``tools/release_trials.py --widths``,
# session 44): all 28 below 7.5 cm were held and let go of; of the 12 at 7.8-7.9 cm, one stuck
# in the open hand and two were not held. The network likes the brick across its 7.8 cm length;
# so grasped, it stuck at its goal and was carried off the workspace (rot-swap episode 76).
SNUG_TARGET = 0.075
PUSH_END_MARGIN = 0.04  # m: pushes end this far inside the workspace
# With ``keep_clear``, a grasp where the target's top (within GRASP_TOP_RADIUS) is lower than
# THIN_SHARE of its top over the whole mask (the TOP_PERCENTILE height, robust to depth noise)
# and lower than THIN_TOP is taken only if no other clear one is left: a screwdriver's shaft, a
# spoon's handle. In 40 rot episodes of the learned agent (test objects, seed 0), 24 of 42
# missed grasps had their true local top below 0.6 of the object's (screwdriver: 22 of its 26
# misses, grasped 10 cm from its centre of mass on the shaft), against 4 of 270 held grasps.
# THIN_TOP keeps the rule to thin parts (the screwdriver's shaft tops out at 1.8 cm, the spoon's
# handle at 1.2): an object tall everywhere, say a cube tilted on a neighbour, is grasped as the
# network prefers. Dense eval-grasp gives the same 83.3 % with or without THIN_TOP, and with
# 8d913bc's policy, on this session's machine (the 91.0 % of the table was another run).
THIN_SHARE = 0.7
THIN_TOP = 0.025  # m
TOP_PERCENTILE = 95


def _strip(points: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
    """Closing-axis coordinates of the target cells between the open fingers of a grasp."""
    c, s = math.cos(yaw), math.sin(yaw)
    d = points - (x, y)
    u, v = d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c
    return u[(np.abs(v) < CENTRE_SLAB) & (np.abs(u) < FINGER_INNER + 0.01)]


def strip_width(points: np.ndarray, x: float, y: float, yaw: float) -> float:
    """Width (m) of the target strip between the open fingers of a grasp (``_strip``), as
    ``WIDE_TARGET`` and ``SNUG_TARGET`` judge it; 0 when no target cell lies there."""
    strip = _strip(points, x, y, yaw)
    return float(strip.max() - strip.min()) if strip.size else 0.0


def centred_grasp(points: np.ndarray, x: float, y: float, yaw: float) -> tuple[float, float]:
    """(x, y) slid along the closing axis to the middle of the target strip between the open
    fingers, if the strip fits between them (at most ``CENTRE_SHIFT_MAX``; twice, so a grasp far
    off centre, whose strip the open fingers cut, settles).

    The Q-network grasped cans 2 cm off their axis along the closing direction (test objects,
    eval-grasp sparse): one finger met the can first, pushed it, and the chord slipped out.
    Both fingers reaching the target together is what the coupled Panda fingers need.
    """
    if len(points) == 0:
        return x, y
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = x, y
    for _ in range(2):
        strip = _strip(points, cx, cy, yaw)
        if strip.size == 0 or strip.max() - strip.min() > 2 * FINGER_INNER - 0.005:
            break
        shift = (strip.max() + strip.min()) / 2
        cx, cy = cx + shift * c, cy + shift * s
    total = math.hypot(cx - x, cy - y)
    if total > CENTRE_SHIFT_MAX:
        cx, cy = x + (cx - x) * CENTRE_SHIFT_MAX / total, y + (cy - y) * CENTRE_SHIFT_MAX / total
    return cx, cy


@dataclass
class Decision:
    primitive: str  # "push" | "grasp"
    rotation: int
    row: int  # network cell
    col: int
    q: float
    x: float
    y: float
    yaw: float
    z: float | None  # grasp-target height for a grasp
    explored: bool = False
    thin: bool = False  # taken on a thin part of the target, no clear thick grasp left (THIN_SHARE)
    crowded: bool = False  # with keep_clear: no candidate's gripper was clear of the neighbours

    def to_dict(self) -> dict:
        return asdict(self)


def _best_first(flat: np.ndarray, k: int) -> np.ndarray:
    """Indices of the (at most) ``k`` best finite scores of ``flat``, best first."""
    k = min(k, int(np.isfinite(flat).sum()))
    if not k:
        return np.array([], dtype=int)
    order = np.argpartition(-flat, k - 1)[:k]
    return order[np.argsort(-flat[order], kind="stable")]


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Square dilation by ``radius`` cells (two separable max-pools: cheap at any radius)."""
    if radius <= 0:
        return mask
    t = torch.from_numpy(mask.astype(np.float32))[None, None]
    t = F.max_pool2d(t, (2 * radius + 1, 1), stride=1, padding=(radius, 0))
    t = F.max_pool2d(t, (1, 2 * radius + 1), stride=1, padding=(0, radius))
    return t[0, 0].numpy() > 0


_PUSH_ENDS: dict = {}


def _push_ends_inside(cfg: PushGraspConfig, cell: float, offset: tuple[int, int] = (0, 0)) -> np.ndarray:
    """(rotations, grid, grid): pushes from each cell along each rotation that end at least
    ``PUSH_END_MARGIN`` inside the workspace (a push towards the edge shoves objects off it).
    ``offset``: the grid's first cell on the workspace's grid (rows, columns), for a grid moved
    off it, whose pushes then end on the workspace: they bring a stray back."""
    key = (cfg.grid, cfg.rotations, cell, offset)
    if key not in _PUSH_ENDS:
        g, m = cfg.grid, PUSH_END_MARGIN / cell
        rows = np.arange(g)[:, None] + 0.5 + offset[0]
        cols = np.arange(g)[None, :] + 0.5 + offset[1]
        out = []
        for k in range(cfg.rotations):
            a = cfg.angle(k)
            er, ec = rows + PUSH_LENGTH * math.cos(a) / cell, cols + PUSH_LENGTH * math.sin(a) / cell
            out.append((er >= m) & (er <= g - m) & (ec >= m) & (ec <= g - m))
        _PUSH_ENDS[key] = np.stack(out)
    return _PUSH_ENDS[key]


def action_masks(
    height: np.ndarray,
    mask: np.ndarray,
    cfg: PushGraspConfig,
    workspace: WorkspaceConfig,
    home: WorkspaceConfig | None = None,
):
    """Where each primitive may start: push (rotations, grid, grid), grasp (grid, grid).
    ``home``: the workspace, when ``workspace`` is the same grid moved off it (pushes end on it)."""
    s = cfg.input_stride
    cell = workspace.pixel_size * s
    offset = (0, 0)
    if home is not None:
        offset = tuple(int(round(v)) for v in (workspace.bounds[:, 0] - home.bounds[:, 0]) / cell)
    grasp = pooled(mask, s)
    blocked = _dilate(pooled(height > PUSH_START_MAX_HEIGHT, s), int(round(FINGER_FOOTPRINT / cell)))
    near = _dilate(grasp, int(round(PUSH_REACH / cell)))
    return (near & ~blocked)[None] & _push_ends_inside(cfg, cell, offset), grasp


class PushGraspPolicy:
    """A :class:`PushGraspNet` plus the masks and the pixel-to-world geometry it acts through."""

    def __init__(
        self, net: PushGraspNet, workspace: WorkspaceConfig | None = None, obstacles: np.ndarray | None = None
    ):
        self.net = net.eval()
        # Fixed obstacles off the heightmap for ``keep_clear`` (N, 3): the bin's walls. A spoon at
        # the workspace's +y edge, 3.4 cm from the near wall, failed 37 grasps in a row
        # (rot-sel episode 14); by this check 36 of those grasps brought the fingers or the hand
        # over the 9 cm wall, where the lowered hand stops 5.2 cm up (README, session 20).
        self.obstacles = BinConfig().wall_points() if obstacles is None else obstacles
        self.cfg = net.config
        self._centre: np.ndarray | None = None  # this decision's target cells, if grasps are centred
        self._failed: list[tuple[float, float, float]] = []  # this decision's grasps not to repeat
        self.workspace = workspace or WorkspaceConfig()
        self._ws = self.workspace  # the grid of this decision's maps
        expected = self.cfg.grid * self.cfg.input_stride
        if self.workspace.shape != (expected, expected):
            raise ValueError(
                f"the network expects a {expected}-cell heightmap, the workspace has {self.workspace.shape}"
            )

    @classmethod
    def from_pretrained(cls, folder: str | Path, workspace: WorkspaceConfig | None = None) -> PushGraspPolicy:
        return cls(PushGraspNet.from_pretrained(folder), workspace)

    def _grid(self, workspace: WorkspaceConfig | None) -> WorkspaceConfig:
        if workspace is None:
            return self.workspace
        if workspace.shape != self.workspace.shape or workspace.pixel_size != self.workspace.pixel_size:
            raise ValueError(f"a moved grid must keep the policy's cells: {workspace} against {self.workspace}")
        return workspace

    def q_maps(self, color, height, mask) -> torch.Tensor:
        return self.net.q_maps(network_input(color, height, mask, self.cfg))

    def decide(
        self,
        color: np.ndarray,
        height: np.ndarray,
        mask: np.ndarray,
        epsilon: float = 0.0,
        rng: np.random.Generator | None = None,
        exclude: np.ndarray | None = None,
        q: torch.Tensor | None = None,
        keep_clear: bool = False,
        centre: bool = False,
        failed: list[tuple[float, float, float]] | None = None,
        workspace: WorkspaceConfig | None = None,
        reaches=None,
    ) -> Decision:
        """Best masked action; with probability ``epsilon`` (drawn from ``rng``) a random valid one.

        ``exclude`` (2, rotations, grid, grid) bool marks actions not to repeat (see
        ``FailedGraspMemory``), and ``failed`` the failed grasps as executed (x, y, yaw), checked
        with ``keep_clear``; ``q`` reuses Q-maps already computed for this input.
        ``keep_clear``: of the ``CLEAR_CANDIDATES`` best actions, the first whose gripper meets
        no other standing object is taken (see ``_hits``): training rewards a held target and
        a changed scene, nothing else, so the network does not mind a hand that topples a
        neighbour; one on a thin part of the target only if no such grasp on a thick part
        is left (``THIN_SHARE``); and one across a strip ``SNUG_TARGET`` or wider only if no
        snug one on a thick part is left among those candidates. ``centre``: a grasp is slid along its closing axis to the
        middle of the target between the open fingers (``centred_grasp``). ``workspace``: the grid these maps
        cover, if not the policy's own (the same size, moved to reach an object off it; the
        network is fully convolutional, so only the pixel-to-world geometry changes).
        ``reaches(decision)``, with ``keep_clear``: whether the arm can execute it (the agent's
        arm model); the first ``REACH_CHECKS`` candidates it says no to are passed over.
        """
        self._ws = self._grid(workspace)
        self._centre = self._ws.mask_xy(mask) if centre else None
        self._failed = failed or []
        self._reaches, self._reach_checks = reaches, 0
        q = self.q_maps(color, height, mask) if q is None else q
        push_ok, grasp_ok = action_masks(
            height, mask, self.cfg, self._ws, None if workspace is None else self.workspace
        )
        valid = np.stack([np.broadcast_to(m, q.shape[1:]) for m in (push_ok, grasp_ok)]).copy()
        if exclude is not None and (valid & ~exclude).any():
            valid &= ~exclude
        explored = False
        if epsilon > 0 and rng is not None and rng.random() < epsilon:
            explored = True
            heads = [h for h in (0, 1) if valid[h].any()]
            head = heads[int(rng.integers(len(heads)))]
            options = np.argwhere(valid[head])
            rot, row, col = options[int(rng.integers(len(options)))]
            flat = (head, rot, row, col)
        else:
            scores = np.where(valid, q.numpy(), -np.inf)
            flat = np.unravel_index(int(np.argmax(scores)), scores.shape)
            if keep_clear:
                return self._clear_decision(scores, q, height, mask, flat)
        head, rot, row, col = (int(v) for v in flat)
        return self._decision(head, rot, row, col, float(q[head, rot, row, col]), height, mask, explored)

    def _clear_decision(self, scores, q, height, mask, best) -> Decision:
        order = _best_first(scores.reshape(-1), CLEAR_CANDIDATES)
        points, thin_fallback = None, None
        top = float(np.percentile(height[mask], TOP_PERCENTILE)) if mask.any() else 0.0  # the target's, for _thin
        wide = None  # the first clear grasp on a thick part across a strip SNUG_TARGET or wider
        for index in order:
            head, rot, row, col = (int(v) for v in np.unravel_index(int(index), scores.shape))
            d = self._decision(head, rot, row, col, float(q[head, rot, row, col]), height, mask, False)
            if points is None:
                points = standing_points(height, self._ws, d.x, d.y, radius=0.35, exclude=mask)
                points = np.concatenate([points, self.obstacles]) if len(self.obstacles) else points
            if self._repeats(d) or self._too_wide(d):
                continue
            thin = self._thin(d, height, mask, top)
            if thin_fallback is not None and (thin or d.primitive == "push"):
                continue  # only a clear grasp on a thick part beats the thin one now
            snug = self._width(d) < SNUG_TARGET
            if wide is not None and (thin or d.primitive == "push" or not snug):
                continue  # only a snug clear grasp on a thick part beats the wide one now
            if self._hits(points, d) or self._out_of_reach(d):
                continue
            if not thin:
                if snug:  # a push is snug too (no width)
                    return d
                wide = d
                continue
            thin_fallback = d
        if wide is not None:
            return wide
        if thin_fallback is not None:
            thick = self._thick_grasp(scores, q, height, mask, top, points)
            return thick if thick is not None else replace(thin_fallback, thin=True)
        # None clear: the best, flagged. Looking further for a clear one lost more than it won
        # (session 45, rot-clutter-sel): the best clear grasp of each rotation lost 6 of 8
        # episodes traced and won none; clear pushes as well pushed 151 times against 24 in 27
        # episodes, which completed 11 against 16.
        head, rot, row, col = (int(v) for v in best)
        d = self._decision(head, rot, row, col, float(q[head, rot, row, col]), height, mask, False)
        return replace(d, crowded=True)

    def _thick_grasp(self, scores, q, height, mask, top: float, points) -> Decision | None:
        """The best clear grasp on a thick part of the target, among the ``CLEAR_CANDIDATES``
        best grasps whose cell is on one: a screwdriver's shaft has many more cells and turns
        than its handle, and the best candidates overall may all lie on it."""
        ws, stride = self._ws, self.cfg.input_stride
        k = int(round(GRASP_TOP_RADIUS / ws.pixel_size))
        t = torch.from_numpy(np.where(mask, height, 0.0).astype(np.float32))[None, None]
        local = F.max_pool2d(t, 2 * k + 1, stride=1, padding=k)[0, 0].numpy()
        thick = local >= min(THIN_SHARE * top, THIN_TOP)
        rows, cols = scores.shape[2:]
        thick = thick[stride // 2 :: stride, stride // 2 :: stride][:rows, :cols]
        grasp = np.where(thick[None], scores[1], -np.inf).reshape(-1)
        for index in _best_first(grasp, CLEAR_CANDIDATES):
            rot, row, col = (int(v) for v in np.unravel_index(int(index), scores.shape[1:]))
            d = self._decision(1, rot, row, col, float(q[1, rot, row, col]), height, mask, False)
            if self._repeats(d) or self._too_wide(d) or self._thin(d, height, mask, top) or self._hits(points, d):
                continue
            if self._out_of_reach(d):  # asked last: each refusal counts against REACH_CHECKS
                continue
            return d
        return None

    def _out_of_reach(self, d: Decision) -> bool:
        """Whether the arm model says the arm cannot execute ``d`` (a grasp or push the executor
        would refuse with ``ik_failed``, a planning step spent for nothing); once
        ``REACH_CHECKS`` such answers came, no more are asked for this decision."""
        if self._reaches is None or self._reach_checks >= REACH_CHECKS:
            return False
        if self._reaches(d):
            return False
        self._reach_checks += 1
        return True

    def _repeats(self, d: Decision) -> bool:
        """Whether grasp ``d``, as executed (centred), is one of the ``failed`` grasps (x, y,
        yaw): within ``EXCLUDE_RADIUS`` cells and a rotation step, either way round. Centring
        maps cells along the closing axis onto one grasp, which excluding cells cannot stop."""
        if d.primitive != "grasp" or not self._failed:
            return False
        near = EXCLUDE_RADIUS * self._ws.pixel_size * self.cfg.input_stride
        step = 2 * math.pi / self.cfg.rotations + 1e-6
        return any(
            math.hypot(d.x - x, d.y - y) <= near and abs(math.remainder(d.yaw - yaw, math.pi)) <= step
            for x, y, yaw in self._failed
        )

    def _width(self, d: Decision) -> float:
        """The target's width across the closing axis of grasp ``d`` (m; 0 for a push or
        without the target's cells)."""
        if d.primitive != "grasp" or self._centre is None or not len(self._centre):
            return 0.0
        return strip_width(self._centre, d.x, d.y, d.yaw)

    def _too_wide(self, d: Decision) -> bool:
        """Whether the target, across the closing axis of grasp ``d``, is as wide as the open
        hand (``WIDE_TARGET``): the fingers come down on it or wedge it between them, and a
        wedged object is not let go of at the place (a Rubik's cube turned 45 degrees to the
        axis, its 8.1 cm diagonal over the 8 cm opening, was carried off to the parking pose)."""
        return self._width(d) >= WIDE_TARGET

    def _thin(self, d: Decision, height: np.ndarray, mask: np.ndarray, object_top: float) -> bool:
        """Whether grasp ``d`` closes on a low part of the target, much lower than its
        ``object_top`` (``THIN_SHARE``, ``THIN_TOP``): a thin shaft or handle, held far from the
        heavy part."""
        if d.primitive != "grasp" or object_top <= 0.0:
            return False
        return self._target_top(height, mask, d.x, d.y) < min(THIN_SHARE * object_top, THIN_TOP)

    @staticmethod
    def _hits(points: np.ndarray, d: Decision) -> bool:
        """Whether the gripper of decision ``d`` meets a standing neighbour: a grasp's open
        gripper lowered onto the target; a push's hand and wrist (its closed fingers are meant
        to touch) at the start, middle and end of the stroke."""
        if d.primitive == "grasp":
            return gripper_hits(points, (d.x, d.y), d.yaw, 0.0, 0.0, grasp_target_z(d.z) - FINGERTIP_BELOW_TARGET)
        start, end, finger_yaw, z = push_path(d.x, d.y, d.yaw)
        tip = z - FINGERTIP_BELOW_TARGET
        return any(
            gripper_hits(
                points,
                (start[0] + f * (end[0] - start[0]), start[1] + f * (end[1] - start[1])),
                finger_yaw,
                0.0,
                0.0,
                tip,
                FINGER_INNER,
            )
            for f in (0.0, 0.5, 1.0)
        )

    def _decision(self, head, rot, row, col, q, height, mask, explored) -> Decision:
        x, y = cell_to_world(row, col, self._ws, self.cfg.input_stride)
        yaw = self.cfg.angle(rot)
        z = None
        if head == 1:
            if self._centre is not None:
                x, y = centred_grasp(self._centre, x, y, yaw)
            z = grasp_height_for_top(self._target_top(height, mask, x, y))
        return Decision("grasp" if head == 1 else "push", rot, row, col, q, x, y, yaw, z, explored)

    def _target_top(self, height: np.ndarray, mask: np.ndarray, x: float, y: float) -> float:
        ws = self._ws
        r0, c0 = ws.to_pixel(x, y)
        k = int(round(GRASP_TOP_RADIUS / ws.pixel_size))
        win = (slice(max(r0 - k, 0), r0 + k + 1), slice(max(c0 - k, 0), c0 + k + 1))
        cells = height[win][mask[win]]
        return float(cells.max()) if cells.size else float(height[win].max())


CHANGED_HEIGHT, CHANGED_CELLS = 0.01, 300  # a heightmap changed this much shows a changed scene
EXCLUDE_RADIUS = 3  # network cells around a failed grasp not to try again
UNREACHABLE_RADIUS = 12  # network cells (4.8 cm) for one out of reach: the whole of a hand-sized object


def _window(d: Decision, r: int) -> tuple[slice, slice]:
    """The network cells within ``r`` of decision ``d``'s cell (rows, columns)."""
    return slice(max(d.row - r, 0), d.row + r + 1), slice(max(d.col - r, 0), d.col + r + 1)


class FailedGraspMemory:
    """Grasps that failed, so the greedy policy does not repeat them (what a robot that
    watches its own failures would do).

    Training's memory (``by_place=False``) is per object and forgets when the scene changes.
    The agent's (``by_place=True``) is by place, since instance ids are new with every
    segmentation: a grasp whose cell still has something standing on it next time failed (a
    held object has left), and its cells, its rotation and the neighbouring ones (either way
    round) are not tried again until a grasp leaves or a push changes the scene; a push that
    changed nothing (the arm could not reach it) is not tried again either. A failed grasp
    nudges its object, which cleared the per-object memory, and a push out of reach was
    repeated 47 times.
    """

    def __init__(self, cfg: PushGraspConfig, by_place: bool = False):
        self.cfg, self.by_place = cfg, by_place
        self.exclude: dict = {}
        self.failed: list[tuple[float, float, float]] = []  # by place: failed grasps as executed
        self.pending: tuple | None = None  # (object, decision, heightmap) of the last grasp

    def grasped(self, obj, d: Decision, height: np.ndarray) -> None:
        self.pending = (obj, d, height) if d.primitive == "grasp" or self.by_place else None

    def update(self, height: np.ndarray, holding: bool, unreachable: bool = False) -> bool:
        """Called with the next heightmap: did the last grasp fail (and what to remember)?
        ``unreachable``: the arm could not reach it at that rotation, so that rotation and its
        neighbours are not tried anywhere near it either (by place): the Q-network's next pick
        was the same rotation a few cells on, out of reach again. Returns whether it forgot
        everything (a grasp held, a push changed the scene)."""
        if self.pending is None:
            return False
        obj, d, before = self.pending
        self.pending = None
        if holding:
            return False
        cfg = self.cfg
        changed = int((np.abs(height - before) > CHANGED_HEIGHT).sum()) > CHANGED_CELLS
        window = _window(d, EXCLUDE_RADIUS)
        if d.primitive == "push":  # by place only: a push that changed nothing (out of reach)
            if changed:
                self.forget()
                return True
            self._mask(None)[(0, d.rotation, *window)] = True
            return False
        if self.by_place:
            here = _window(d, 1)
            standing = pooled(height > CHANGED_HEIGHT, cfg.input_stride)[here].any()
            stood = pooled(before > CHANGED_HEIGHT, cfg.input_stride)[here].any()
            # The object left with the hand: the grasp held (one out of reach never did: a phantom
            # instance too low to stand out was tried 25 times running). Where nothing stood
            # before either, the grasp closed on bare table: a soup can lying down was missed 8 cm
            # beyond its end 40 times running, each read as held (rot-swap-sel episode 37).
            if not unreachable and not standing and stood:
                self.forget()
                return True
            obj, turns = None, (-1, 0, 1)
            if unreachable:
                window = _window(d, UNREACHABLE_RADIUS)
            self.failed.append((d.x, d.y, d.yaw))
        elif changed:
            self.exclude.pop(obj, None)  # the scene moved: every grasp is worth a new look
            return False
        else:
            turns = (0,)
        ex = self._mask(obj)
        for k in turns:
            for rot in (d.rotation + k, d.rotation + k + cfg.rotations // 2):
                ex[(1, rot % cfg.rotations, *window)] = True
        return False

    def forget(self) -> None:
        self.exclude.clear()
        self.failed.clear()

    def _mask(self, key) -> np.ndarray:
        cfg = self.cfg
        return self.exclude.setdefault(key, np.zeros((2, cfg.rotations, cfg.grid, cfg.grid), dtype=bool))

    def excluded(self, obj) -> np.ndarray | None:
        return self.exclude.get(None if self.by_place else obj)
