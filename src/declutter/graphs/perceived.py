"""The current and goal scenes as perception sees them, on the heightmap grid."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from declutter.agents.base import Observation
from declutter.graphs.scene_graph import GraphConfig, Instances, SceneGraph, SceneGraphBuilder
from declutter.perception.base import Matcher, Segmenter
from declutter.perception.matching.crops import top_down
from declutter.perception.matching.tracking import cells_to, nearest_instance
from declutter.simulation.heightmap import WorkspaceConfig, project_heightmap

DONE_IOU = 0.6  # a matched object whose footprint overlaps its goal footprint this much is placed,
DONE_RADIUS = 0.03  # m: and so is one whose footprint centre is this near its goal's, if it is round or
# overlaps its goal at least DONE_IOU_NEAR (an object a little off its goal overlaps it less;
# moving it again would not bring it much closer). Round: the goal footprint's axes differ by
# less than ROUND_ASPECT; an elongated object's overlap also says whether it is turned right.
DONE_IOU_NEAR = 0.35
ROUND_ASPECT = 0.75
DONE_INSIDE = 0.85  # share of an object's footprint inside a goal it shares with a neighbour
FRAGMENT_CELLS = 300  # 12 cm2: smaller unpaired pieces touching a paired object are part of it
# ... touching: within this many grid cells of it, diagonals included (6 mm). The learned
# segmenter cut a screwdriver's shaft off its handle with a 2.8-cell gap (diagonal), which the
# earlier 2-cell cross missed; the shaft was taken for a non-target and grasped on its own, far
# from the handle's weight, and missed (rot episode 16; 22 of 26 screwdriver misses in 40 rot
# episodes were on the shaft).
FRAGMENT_RING_CELLS = 3
# ... or reaching it through unlabelled cells standing this high above the table, at most
# FRAGMENT_BRIDGE_CELLS steps (diagonals included): the learned segmenter loses the middle of a
# screwdriver's thin shaft, which the heightmap still shows. The tip, cut off 1-3 cm from the
# handle, was taken for a non-target; grasps at it closed on nothing and knocked the placed
# screwdriver off its goal, 4-7 times in each of 6 of the first 50 rot-clutter-sel episodes
# (session 47, 5 of them failed). On the first views of 60 rot-clutter-sel test scenes, 30 of
# the 63 small pieces cut off an object touched no larger instance; 25 of them reach a larger
# piece of their object this way (2 reach another object first), and 5 of the 16 small whole
# instances reach another object (session 48; paired or not: the rule asks for a paired one).
FRAGMENT_BRIDGE_CELLS = 15  # 3 cm
FRAGMENT_BRIDGE_HEIGHT = 0.005  # m
BLOCKED_FRACTION = 0.03  # a goal this much covered by other objects is taken (at least BLOCKED_MIN cells)
BLOCKED_MIN = 15
# A goal free of other objects but with one of them this near it (cells, 1.6 cm) is crowded: the
# target set down there may graze it. Traced rot episode 8 (session 43): a screwdriver set on
# its goal, 1 of its 637 cells covered, knocked over the can 1 cm beside it and sent the tennis
# ball at its tip rolling 10 cm; both were targets still to move, and their goals were free.
CROWD_MARGIN_CELLS = 8
UNFILLED_COVER = 0.5  # a goal instance less covered than this by current objects is unfilled
# Goal instances smaller than this are pieces of a goal object unless the current scene shows an
# object their size (see ``goal_fragments``). On the learned segmenter's goal images of 100 rot
# and 100 rot-sel episodes, instances that held 30 % of an object had 411 cells or more; the
# rest, 44-164.
GOAL_FRAGMENT_CELLS = 250  # 10 cm²
# ... and so is one this near (grid cells) a goal instance of at least GOAL_FRAGMENT_CELLS,
# whatever the current scene shows: the screwdriver's thin shaft, cut off its handle in the
# goal image, is cut off in the current image too, so a piece its size is always there. On
# the learned segmenter's goal images of the first 30 rot-clutter-sel and 60 rot-sel episodes
# (test objects), every one of the 21 small instances was such a piece, 1-13.4 cells from the
# nearest other instance (the size rule alone caught 9). None of the test objects is this
# small; an unseen one that is keeps its goal only when it lies this far from the others (in
# clutter, 88 of 235 whole goal instances had another within 15 cells).
GOAL_FRAGMENT_REACH = 15  # 3 cm
FRAGMENT_RING_PX = 3  # camera pixels around a piece where its neighbours are looked for
# A paired goal instance this much larger than what is paired with it, with room for MERGED_ROOM_FIT
# of an unpaired object, may be two goal objects the segmenter merged: it is unfilled too. A padlock
# whose goal merged with the foam brick's was left unpaired and binned (rot episode 24). On the
# learned segmenter's first views of 100 rot and 100 rot-sel episodes, one-object goal instances
# had at most 454 cells of room (a soup can seen from two places); merged ones, 614-1 261.
MERGED_ROOM_CELLS = 500  # 20 cm²
MERGED_ROOM_FIT = 0.6
# Once the objects paired with a goal instance lie on it (this share of their cells), its room is
# what they leave uncovered, not its area less theirs: a standing soup can seen from the camera
# covers more heightmap cells than its share of a merged goal (990 against a 1 369-cell goal that
# held the can and a screwdriver). The area rule left 379 cells of room, the can covered 600
# cells less than that goal, and the screwdriver, unpaired, went to the bin (rot episode 35).
PLACED_HOLDER_SHARE = 0.5
# An object lying this much where the goal image sees nothing (behind a goal object from the
# camera) is moved before the rest: set on its goal beside it, a soup can hid a padlock from the
# camera, the padlock's goal stayed unfilled with nothing in view to move, and the episode ended
# (rot episode 95, session 33).
HIDDEN_SHARE = 0.5
SPILL_CELLS = FRAGMENT_CELLS  # a placed instance spilling this far beyond its goal holds a neighbour
SPILL_MARGIN = 3  # cells around a goal footprint that still count as on it
# A spill of a goal's placed object is split off at most until one of them was picked up: one
# that comes back after that is the object itself, lying otherwise than its goal shows. A soup can
# put on its goal on its side spilled 2 cm past the standing can's footprint; picking the
# "neighbour" up lifted the can, which was put back, spilled again, and at the third round the
# matcher lost the can to a non-target plum, and the can went to the bin (rot-sel episode 54).
SPILL_PICKS = 1
# ... nor is the spill of the object the robot has just set down, if the spill lies on what was
# free table before (this share of its cells, ``SetDown``): a neighbour merged with it was there
# already. A soup can put on its goal landed lying, 2 cm off; its spill was split off as an
# unpaired object, picking that up lifted the can, and the can went to the bin (rot-sel episode
# 76 of seed 1).
SET_DOWN_FREE_SHARE = 0.8
SET_DOWN_RADIUS_CELLS = 20  # 4 cm: the placed instance holds a cell this near the place point
# A goal whose object was picked up SETTLE_VISITS times from within SETTLE_RADIUS of it (and
# so put down near it again) is settled: the object near it now counts as placed. A toppled
# cube the matcher no longer recognises was put back 1-8 cm off its goal nine times running
# until the step budget ran out (rot episode 39).
SETTLE_RADIUS = 0.045  # m between footprint centres (an episode counts a target within 5 cm)
SETTLE_VISITS = 2


def covers(mask: np.ndarray, goal: np.ndarray) -> bool:
    """Whether ``mask`` covers enough of a goal footprint to take it."""
    return int((mask & goal).sum()) >= max(BLOCKED_MIN, BLOCKED_FRACTION * int(goal.sum()))


@dataclass(frozen=True)
class SetDown:
    """Where the robot has just set an object down (grid cell of the place point), and the
    grid cells that were free table (no instance) in the frame it was grasped from."""

    cell: tuple[int, int]
    free_before: np.ndarray

    def holds(self, footprint: np.ndarray) -> bool:
        """Whether ``footprint`` has a cell within ``SET_DOWN_RADIUS_CELLS`` of the place point."""
        return cells_to(footprint, self.cell) <= SET_DOWN_RADIUS_CELLS

    def placed_instance(self, scene: PerceivedScene) -> int | None:
        """The placed, paired instance of ``scene`` nearest the place point, if it holds it."""
        placed = [i for i in scene.done if scene.match.get(i) is not None]
        return nearest_instance(scene.current, placed, self.cell, SET_DOWN_RADIUS_CELLS)

    def on_free_table(self, piece: np.ndarray) -> bool:
        """Whether ``SET_DOWN_FREE_SHARE`` of ``piece`` lay on free table before."""
        n = int(piece.sum())
        return n > 0 and (piece & self.free_before).sum() >= SET_DOWN_FREE_SHARE * n


@dataclass
class PerceivedScene:
    current: np.ndarray  # instance label map on the heightmap grid
    goal: np.ndarray
    match: dict[int, int | None]  # current id -> goal id, None for non-targets
    done: set[int]  # current ids that sit at their goal
    image_labels: np.ndarray | None = None  # the current image's segmentation (camera pixels)
    color: np.ndarray | None = None  # the current image on the heightmap grid (one projection for
    height: np.ndarray | None = None  # every part that decides from this frame)
    fragments: set[int] = field(default_factory=set)  # unpaired pieces of a paired object: not moved
    spilled_from: dict[int, int] = field(default_factory=dict)  # spill instance -> goal id of the placed one
    unfilled: list[int] = field(default_factory=list)  # goal instances nothing pairs with or covers
    endgame: bool = False  # every paired object is placed (left-overs were offered the unfilled goals)
    goal_unseen: np.ndarray | None = None  # heightmap cells the goal image does not see (behind goal objects)

    def hidden_at_goal(self, i: int) -> bool:
        """Whether instance ``i`` lies mostly where the goal image sees nothing
        (``HIDDEN_SHARE``): once the goal objects stand, the camera will not see it either."""
        if self.goal_unseen is None:
            return False
        mine = self.current == i
        n = int(mine.sum())
        return n > 0 and int((mine & self.goal_unseen).sum()) >= HIDDEN_SHARE * n

    def may_be_target(self, i: int) -> bool:
        """Whether unpaired instance ``i`` may still be the object of a goal nothing fills: moved
        before the end (it is in the way), it goes to a buffer, not the bin."""
        return self.match.get(i) is None and bool(self.unfilled) and not self.endgame

    def partners(self, i: int) -> list[int]:
        """The other current objects paired with the goal instance ``i`` is paired with (two
        touching goal objects the segmenter merged into one instance)."""
        g = self.match.get(i)
        return [] if g is None else [j for j, h in self.match.items() if h == g and j != i]

    def goal_region(self, i: int) -> np.ndarray | None:
        """The footprint ``i`` should go to: its goal instance's, less what its partners cover
        now (their part of a merged goal); None for a non-target."""
        g = self.match.get(i)
        if g is None:
            return None
        return (self.goal == g) & ~np.isin(self.current, self.partners(i))

    def goal_taken(self, i: int) -> bool:
        """Whether objects still to move now lie on the goal of current instance ``i`` (a
        target): moving it now can only go to a buffer. Placed objects block nothing (goals
        never overlap; a placed neighbour may graze one), nor do partners on a merged goal."""
        region = self.goal_region(i)
        if region is None:
            return False
        return covers(self._to_move_but(i), region)

    def goal_crowded(self, i: int) -> bool:
        """Whether objects still to move lie within ``CROWD_MARGIN_CELLS`` of the goal of
        current instance ``i`` (a target), as much as would take it (``covers``)."""
        region = self.goal_region(i)
        if region is None or not region.any():
            return False
        # Grown within its bounding box and the margin (the same cells as growing the whole map).
        rows, cols = np.nonzero(region)
        m = CROWD_MARGIN_CELLS
        box = np.s_[max(rows.min() - m, 0) : rows.max() + m + 1, max(cols.min() - m, 0) : cols.max() + m + 1]
        near = ndimage.binary_dilation(region[box], iterations=m)
        return covers(self._to_move_but(i, box), near)

    def _to_move_but(self, i: int, box=np.s_[:, :]) -> np.ndarray:
        """Cells (within ``box``) of the objects other than ``i`` still to move: placed objects
        block nothing (goals never overlap; a placed neighbour may graze one), nor do ``i``'s
        partners."""
        skip = list(self.done) + self.partners(i)
        current = self.current[box]
        return (current >= 0) & (current != i) & ~np.isin(current, skip)

    def covers_a_goal(self, i: int) -> bool:
        """Whether instance ``i`` lies on the goal of another target not yet placed."""
        mine = self.current == i
        for j, g in self.match.items():
            if g is None or j == i or j in self.done:
                continue
            if covers(mine, self.goal == g):
                return True
        return False

    def current_builder(self, ws: WorkspaceConfig, cfg: GraphConfig) -> SceneGraphBuilder:
        labels = {i: g for i, g in self.match.items() if g is not None}
        return SceneGraphBuilder(Instances.from_label_map(self.current, ws, cfg.min_pixels), labels, cfg)

    def goal_graph(self, ws: WorkspaceConfig, cfg: GraphConfig) -> SceneGraph:
        inst = Instances.from_label_map(self.goal, ws, cfg.min_pixels)
        return SceneGraphBuilder(inst, {g: g for g in inst.ids}, cfg).graph()


def perceive(
    obs: Observation,
    segmenter: Segmenter,
    matcher: Matcher,
    ws: WorkspaceConfig,
    cache: dict | None = None,
    settled: frozenset[int] = frozenset(),
    whole: frozenset[int] = frozenset(),
    set_down: SetDown | None = None,
    own: dict[int, np.ndarray] | None = None,
) -> PerceivedScene:
    """``cache`` (a dict the caller keeps for the episode) saves re-projecting the goal image,
    which never changes, and re-joining its pieces (per set of pieces, see ``goal_fragments``)
    at every decision. ``settled``: goal ids whose object counts as
    placed when near them (``SETTLE_RADIUS``); ``whole``: goal ids whose placed object keeps its
    spill (``SPILL_PICKS``); ``set_down``: the object the robot has just set down, which keeps its
    spill on free table (``SET_DOWN_FREE_SHARE``); ``own``: {goal id: footprint of the object the
    robot set down for it then}, whose spill stays as long as it lies inside that footprint."""
    if obs.rgb is None or obs.depth is None:
        raise ValueError("graph sequencing needs the current RGB-D image; this observation has none")
    seg = segmenter.segment_current(obs)
    goal_seg = segmenter.segment_goal(obs)
    key = (hash(goal_seg.tobytes()), hash(obs.goal_depth.tobytes()))
    if cache is not None and cache.get("key") == key:
        goal, goal_unseen = cache["goal"], cache["goal_unseen"]
    else:
        # One projection gives the label map (as ``project_label_map`` would) and the cells unseen.
        _, seen, goal = project_heightmap(
            obs.goal_rgb, obs.goal_depth, obs.intrinsics, obs.extrinsics, ws, labels=goal_seg, unseen_height=np.nan
        )
        goal_unseen = np.isnan(seen)
        if cache is not None:
            cache.clear()
            cache.update(key=key, goal=goal, goal_unseen=goal_unseen)
    view = top_down(obs.rgb, obs.depth, seg, obs.intrinsics, obs.extrinsics, ws)
    if segmenter.may_merge_objects:
        goal_seg, goal = _goal_without_fragments(goal_seg, goal, view.labels, cache)
    match = matcher.match(obs, seg, goal_seg, current_view=view)
    current = view.labels
    done = placed(current, goal, match, ws, settled)
    # With the simulator's masks a spill is no merged neighbour, and a new id would be no body.
    spilled_from: dict[int, int] = {}
    if segmenter.may_merge_objects:
        current, spilled, spilled_from = split_spills(current, goal, match, done, whole, set_down, own)
    else:
        spilled = match
    new = sorted(spilled.keys() - match.keys())
    if new:
        matcher.score_new_instances(current, new)
        spilled = matcher.pair_new_instances(spilled, new, done)
    match = spilled
    pieces = fragments(current, match, view.height)
    unfilled = unfilled_goals(current, goal, match, pieces)
    endgame = all(i in done for i, g in match.items() if g is not None)
    if endgame:
        extra = matcher.pair_leftovers([i for i, g in match.items() if g is None and i not in pieces], unfilled)
        if extra:
            match = {**match, **extra}
            done = placed(current, goal, match, ws, settled)
            pieces = fragments(current, match, view.height)
            unfilled = unfilled_goals(current, goal, match, pieces)
    matcher.observe_pairing(current, match)
    return PerceivedScene(
        current, goal, match, done, seg, view.colour, view.height, pieces, spilled_from, unfilled, endgame, goal_unseen
    )


def goal_fragments(grid_labels: np.ndarray, current: np.ndarray) -> list[int]:
    """Goal instances smaller than ``GOAL_FRAGMENT_CELLS`` on the grid that lie within
    ``GOAL_FRAGMENT_REACH`` of a larger goal instance, or have no current instance of their
    size (half to twice their area): every goal object is in the current scene, so such a goal
    instance is a piece cut off a goal object. A small object on its own stays a goal while the
    current scene shows something its size."""
    ids, counts = np.unique(grid_labels[grid_labels >= 0], return_counts=True)
    sizes = np.bincount(current[current >= 0].ravel())
    sizes = sizes[sizes > 0]
    near, mapped = None, False  # (distance, nearest large instance) per cell, computed once when needed
    out = []
    for i, n in zip(ids, counts):
        if n >= GOAL_FRAGMENT_CELLS:
            continue
        if not ((sizes >= n / 2) & (sizes <= 2 * n)).any():
            out.append(int(i))
            continue
        if not mapped:
            near, mapped = (
                _nearest_large_map(grid_labels, np.isin(grid_labels, ids[counts >= GOAL_FRAGMENT_CELLS])),
                True,
            )
        if _nearest_large(grid_labels, int(i), near) is not None:
            out.append(int(i))
    return out


def _nearest_large_map(grid_labels: np.ndarray, large: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """For every grid cell, its distance (cells) to the nearest cell of ``large`` (a mask of the
    large goal instances' cells) and that cell's instance; None if there is none."""
    if not large.any():
        return None
    dist, (rows, cols) = ndimage.distance_transform_edt(~large, return_indices=True)
    return dist, grid_labels[rows, cols]


def _nearest_large(grid_labels: np.ndarray, i: int, near: tuple[np.ndarray, np.ndarray] | None) -> int | None:
    """The large goal instance nearest to instance ``i`` on the grid (``near`` from
    ``_nearest_large_map``), if it lies within ``GOAL_FRAGMENT_REACH`` cells; else None."""
    if near is None:
        return None
    dist, owner = near
    cells = np.flatnonzero(grid_labels.ravel() == i)
    if not len(cells):
        return None
    k = cells[np.argmin(dist.ravel()[cells])]
    return None if dist.ravel()[k] > GOAL_FRAGMENT_REACH else int(owner.ravel()[k])


def absorb_goal_fragments(
    image_labels: np.ndarray, grid_labels: np.ndarray, fragments: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """The goal segmentation (camera pixels, heightmap grid) with each of ``fragments`` joined
    to the goal instance it touches most in the image, else to the large goal instance within
    ``GOAL_FRAGMENT_REACH`` of it on the grid, else dropped: a piece cut off a goal object is a
    goal no object fills. A padlock was paired with a 78-cell piece of the screwdriver's goal
    and set there, and the screwdriver then went onto the padlock's goal (rot episode 43)."""
    if not fragments:
        return image_labels, grid_labels
    image_labels, grid_labels = image_labels.copy(), grid_labels.copy()
    ids, counts = np.unique(grid_labels[grid_labels >= 0], return_counts=True)
    large = np.isin(grid_labels, ids[(counts >= GOAL_FRAGMENT_CELLS) & ~np.isin(ids, fragments)])
    large_map = _nearest_large_map(grid_labels, large)  # large cells are never relabelled below
    for f in fragments:
        piece = image_labels == f
        ring = ndimage.binary_dilation(piece, iterations=FRAGMENT_RING_PX) & ~piece
        near = image_labels[ring]
        near = near[(near >= 0) & ~np.isin(near, fragments)]
        if len(near):
            to = int(np.bincount(near).argmax())
        else:
            nearest = _nearest_large(grid_labels, f, large_map)
            to = -1 if nearest is None else nearest
        image_labels[piece] = to
        grid_labels[grid_labels == f] = to
    return image_labels, grid_labels


def _goal_without_fragments(goal_seg, goal, current, cache) -> tuple[np.ndarray, np.ndarray]:
    """``absorb_goal_fragments`` of this frame's fragments, kept in ``cache`` per fragment set."""
    found = tuple(goal_fragments(goal, current))
    if cache is None:
        return absorb_goal_fragments(goal_seg, goal, list(found))
    if ("fragments", found) not in cache:
        cache[("fragments", found)] = absorb_goal_fragments(goal_seg, goal, list(found))
    return cache[("fragments", found)]


def placed(
    current: np.ndarray,
    goal: np.ndarray,
    match: dict[int, int | None],
    ws: WorkspaceConfig,
    settled: frozenset[int] = frozenset(),
) -> set[int]:
    """The paired current instances that sit at their goal (see ``at_goal``), or near a
    ``settled`` one."""
    shared = {g for g in match.values() if g is not None and list(match.values()).count(g) > 1}
    # Pieces of one object paired with one goal sit there together: a spoon set on its goal at
    # the workspace's corner, cut in two, had its handle half outside the goal footprint; that
    # half was "moved" to the goal by its own template, which set the spoon 6 cm off it, off
    # the workspace (rot episode 97).
    together = {g for g in shared if at_goal(np.isin(current, [i for i, h in match.items() if h == g]), goal == g, ws)}
    out = set()
    for i, g in match.items():
        if g is None:
            continue
        mine, theirs = current == i, goal == g
        if (
            g in together
            or at_goal(mine, theirs, ws, shared=g in shared)
            or (g in settled and near_goal(mine, theirs, ws))
        ):
            out.add(i)
    return out


def centre_distance_m(cells: np.ndarray, goal_cells: np.ndarray, ws: WorkspaceConfig) -> float:
    """Metres between the centres of two non-empty sets of heightmap cells ((n, 2) indices)."""
    offset = cells.mean(axis=0) - goal_cells.mean(axis=0)
    return float(np.hypot(*offset)) * ws.pixel_size


def near_goal(footprint: np.ndarray, goal: np.ndarray, ws: WorkspaceConfig, radius: float = SETTLE_RADIUS) -> bool:
    """Whether the centres of a footprint and its goal footprint lie within ``radius``."""
    if not footprint.any() or not goal.any():
        return False
    return centre_distance_m(np.argwhere(footprint), np.argwhere(goal), ws) <= radius


def unfilled_goals(
    current: np.ndarray, goal: np.ndarray, match: dict[int, int | None], pieces: set[int] | frozenset = frozenset()
) -> list[int]:
    """Goal instances paired with no current object and not mostly covered by paired objects
    or their ``pieces`` (a piece the segmenter split off a goal object is covered by that
    object once it is placed), and paired ones with room left for an unpaired object (see
    ``MERGED_ROOM_CELLS``, ``PLACED_HOLDER_SHARE``). An unpaired object covering a goal nothing pairs with may be that
    goal's object, unrecognised: a soup can knocked over onto its own goal covered it, no goal
    was unfilled, and the can went to the bin (rot episode 63)."""
    area = np.bincount(current[current >= 0].ravel(), minlength=max(match, default=-1) + 1)
    left = [int(area[i]) for i, g in match.items() if g is None]
    held: dict[int, int] = {}  # goal id -> cells of the current objects paired with it
    for i, g in match.items():
        if g is not None:
            held[g] = held.get(g, 0) + int(area[i])
    covering = np.isin(current, [i for i, g in match.items() if g is not None or i in pieces])
    out = []
    for g in np.unique(goal):
        if g < 0:
            continue
        cells = goal == g
        if int(g) not in held:
            if (cells & covering).sum() < UNFILLED_COVER * cells.sum():
                out.append(int(g))
            continue
        room = int(cells.sum()) - held[int(g)]
        holders = np.isin(current, [i for i, h in match.items() if h == g])
        if (holders & cells).sum() >= PLACED_HOLDER_SHARE * held[int(g)]:  # they lie on it
            room = max(room, int((cells & ~holders).sum()))
        if room >= MERGED_ROOM_CELLS and any(room >= MERGED_ROOM_FIT * a for a in left):
            out.append(int(g))
    return out


def split_spills(
    current: np.ndarray,
    goal: np.ndarray,
    match: dict[int, int | None],
    done: set[int],
    whole: frozenset[int] = frozenset(),
    set_down: SetDown | None = None,
    own: dict[int, np.ndarray] | None = None,
) -> tuple[np.ndarray, dict[int, int | None], dict[int, int]]:
    """A placed object's instance that spills beyond its goal footprint by a neighbour's worth
    (``SPILL_CELLS``, its largest connected piece) holds a neighbour the segmenter merged with
    it: the spill becomes an unpaired instance of its own. A cube beside the brick on its goal
    was counted as that target, placed, and never binned (rot-sel). A spill lying mostly on
    another goal is that goal's object and stays, and so does that of an object placed on a goal
    in ``whole`` (``SPILL_PICKS``), and that of the object just set down where the spill lies on
    free table (``set_down``) or inside the footprint it had when the robot set it down there
    (``own``, {goal id: footprint}). Returns the labels, the pairing and {spill: goal id}."""
    out, match, sources = current, dict(match), {}
    next_id = int(current.max()) + 1
    for i, piece in spill_pieces(current, goal, match, done, SPILL_CELLS):
        if match[i] in whole:
            continue
        if set_down is not None and set_down.on_free_table(piece) and set_down.holds(current == i):
            continue
        if own and match[i] in own and _inside(piece, own[match[i]]):
            continue
        if out is current:
            out = current.copy()
        out[piece] = next_id
        match[next_id] = None
        sources[next_id] = match[i]
        next_id += 1
    return out, match, sources


def _inside(piece: np.ndarray, footprint: np.ndarray) -> bool:
    """Whether ``SET_DOWN_FREE_SHARE`` of ``piece`` lies within ``footprint`` grown by ``SPILL_MARGIN``."""
    grown = ndimage.binary_dilation(footprint, iterations=SPILL_MARGIN)
    return (piece & grown).sum() >= SET_DOWN_FREE_SHARE * piece.sum()


def spill_pieces(
    current: np.ndarray, goal: np.ndarray, match: dict[int, int | None], done: set[int], min_cells: int
) -> list[tuple[int, np.ndarray]]:
    """(placed instance, its largest connected piece beyond its goal footprint) for the placed
    instances whose piece has ``min_cells`` or more and lies mostly on no other goal."""
    out = []
    for i in sorted(done):
        g = match.get(i)
        spill = (current == i) & ~ndimage.binary_dilation(goal == g, iterations=SPILL_MARGIN)
        if spill.sum() < min_cells:
            continue
        pieces, n = ndimage.label(spill)
        sizes = ndimage.sum(spill, pieces, range(1, n + 1))
        piece = pieces == int(np.argmax(sizes)) + 1
        others = (goal >= 0) & (goal != g)
        if piece.sum() >= min_cells and (piece & others).sum() <= 0.5 * piece.sum():
            out.append((i, piece))
    return out


def fragments(current: np.ndarray, match: dict[int, int | None], height: np.ndarray | None = None) -> set[int]:
    """Unpaired instances smaller than ``FRAGMENT_CELLS`` that touch a larger paired one, or, with
    the heightmap ``height``, reach one through raised unlabelled cells (``FRAGMENT_BRIDGE_CELLS``):
    a piece the segmenter split off an object (a screwdriver's tip), not a non-target to bin."""
    out = set()
    sizes = np.bincount(current[current >= 0].ravel()) if (current >= 0).any() else np.zeros(0, int)
    k = np.ones((3, 3), bool)
    for i, g in match.items():
        n = int(sizes[i]) if 0 <= i < len(sizes) else 0
        if g is not None or not 0 < n < FRAGMENT_CELLS:
            continue
        piece = current == i

        def larger_paired(cells: np.ndarray, n: int = n) -> bool:
            return any(j >= 0 and match.get(int(j)) is not None and sizes[j] > n for j in np.unique(cells))

        ring = ndimage.binary_dilation(piece, k, iterations=FRAGMENT_RING_CELLS) & ~piece
        if larger_paired(current[ring]) or (height is not None and _bridged(current, height, piece, larger_paired)):
            out.add(i)
    return out


def _bridged(current: np.ndarray, height: np.ndarray, piece: np.ndarray, larger_paired) -> bool:
    """Whether ``piece`` reaches an instance ``larger_paired`` accepts through unlabelled cells
    above ``FRAGMENT_BRIDGE_HEIGHT``, in at most ``FRAGMENT_BRIDGE_CELLS`` steps (within the
    ring of ``FRAGMENT_RING_CELLS`` around the last cells reached), searched in a window around it."""
    rows, cols = np.nonzero(piece)
    pad = FRAGMENT_BRIDGE_CELLS + FRAGMENT_RING_CELLS + 1
    box = np.s_[
        max(0, rows.min() - pad) : rows.max() + pad + 1,
        max(0, cols.min() - pad) : cols.max() + pad + 1,
    ]
    labels, reach = current[box], piece[box]
    free = (labels < 0) & (np.nan_to_num(height[box]) > FRAGMENT_BRIDGE_HEIGHT)
    k = np.ones((3, 3), bool)
    for _ in range(FRAGMENT_BRIDGE_CELLS):
        grown = ndimage.binary_dilation(reach, k) & free & ~reach
        if not grown.any():
            return False
        reach = reach | grown
        ring = ndimage.binary_dilation(grown, k, iterations=FRAGMENT_RING_CELLS) & ~reach
        if larger_paired(labels[ring]):
            return True
    return False


def at_goal(footprint: np.ndarray, goal: np.ndarray, ws: WorkspaceConfig, shared: bool = False) -> bool:
    """Whether an object's heightmap footprint sits on its goal footprint (see DONE_IOU,
    DONE_RADIUS). On a ``shared`` goal (merged with a neighbour's) it is enough that the
    footprint lies within it (``DONE_INSIDE``)."""
    if shared and footprint.any():
        return (footprint & goal).sum() / footprint.sum() >= DONE_INSIDE
    union = int((footprint | goal).sum())
    if not union or not footprint.any() or not goal.any():
        return False
    iou = (footprint & goal).sum() / union
    if iou >= DONE_IOU:
        return True
    cells = np.argwhere(goal)
    if len(cells) < 3:
        return False
    if centre_distance_m(np.argwhere(footprint), cells, ws) > DONE_RADIUS:
        return False
    spread = np.sqrt(np.clip(np.linalg.eigvalsh(np.cov(cells.T)), 0.0, None))
    return bool(iou >= DONE_IOU_NEAR or spread[0] >= ROUND_ASPECT * spread[1])
