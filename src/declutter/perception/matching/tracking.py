"""Which instance of this frame is which of the last: the learned matcher's memory of identity.

Paired from its look alone at every frame, an object whose look changed is lost: a soup can a
missed grasp knocked onto its side looked like its goal at 1.43 before and at -0.26 after,
the screwdriver (a non-target, 0.69) took the can's goal and the can went to the bin
(rot-swap-sel episode 37). An object keeps its pairing while nothing looks like its goal as
much as it did: its successor inherits how well it looked (:func:`inherited_pairings`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from declutter.perception.matching.crops import TopDownScene
from declutter.perception.matching.extents import elongated, heightmap_volume, sorted_extents, volume_mismatch


@dataclass(frozen=True)
class TrackingConfig:
    # A goal whose best similarity now is this much below its object's at the last pairing has
    # lost sight of that object. Frame to frame, an unmoved object's similarity varied by up to
    # 0.5 in the traces (a spoon: 1.28, 1.76, 1.39, 1.81).
    drop: float = 0.5
    radius_cells: int = 60  # 12 cm on the 2 mm grid: where a knocked object is looked for
    # A knocked object is no speck: its successor there has at least this share of its cells.
    # A soup can (1 027 cells) knocked onto its side (1 625) passed its goal to a 69-cell
    # sliver at the workspace's edge, nearer its old place; the can, unpaired, went to the bin
    # (rot-swap episode 56).
    knocked_min_share: float = 0.3
    # Tipping changes an object's footprint but hardly the volume under its top surface (a
    # soup can: about 400 cm3 standing, 390 lying), so a lost object's successor holds within
    # this factor of its volume: a new instance of another volume is not it by look
    # (``same_look``), and of the knocked object's candidates the nearest of its volume is it
    # (else the nearest, as without). A push knocked a placed soup can (987 cells) onto its
    # side 11 cm away and uncovered a plum 4 cm from the can's old place (463 cells, a fifth
    # of its volume); the plum, re-identified by look as the can, took its goal, and the lying
    # can went to the bin (rot-clutter-sel episode 1). None: off, by default; the
    # ``learned-volume`` matcher sets 2.5.
    volume_ratio: float | None = None
    volume_max_elongation: float = 2.5  # a piece of an object this long may hold less (``SameVolume``)
    on_goal_share: float = 0.5  # share of a new instance on the goal: the object put there
    # An object with this share of its footprint inside one instance now, less than this share of
    # which lies on its footprint and the rest mostly on another goal, has not moved: the segmenter
    # merged it with an object put on its goal beside it, and it passes nothing on (the spill split
    # of ``graphs.perceived`` parts them; a can tipped over where it stood still passes its claim).
    # A plum placed beside the spoon merged with it (IoU 0.64 with the spoon's footprint); the
    # merged instance took the spoon's goal, so the plum's spilled nothing, a screwdriver took the
    # plum's goal, and the episode was lost (rot episode 23).
    merged_share: float = 0.8
    # Re-identify by look (MatchNet descriptors, last frame against this one): a new instance
    # whose descriptor scores at least this against one that went missing, in the one-to-one
    # assignment of the two sets, is that object, and no one else's successor. None: off.
    # A plum dropped on the soup can's goal knocked the can over, and as the new instance on
    # the goal took its pairing; the plum scored 1.0 against itself a frame before, the lying
    # can -0.3 against the standing one (rot-clutter-sel episode 26, session 22). With it on,
    # the goal no longer "still sees" its object in the second soup can standing on its own
    # goal (1.46 against the lost can's 1.60), which had stopped the succession there. At 0.8,
    # against off (results/learned-experiments/s22-same-look/, s23-same-look-blind/): the first
    # 30 rot-clutter-sel episodes 13 completed against 12 (26 gained), rot 29 against 28,
    # rot-sel and rot-swap-sel the same; rot-swap-clutter-sel 15 against 16 (with the buffers'
    # blind-spot rule; episode 23 lost after an 8 mm buffer shift, traced). On since session 23.
    same_look: float | None = 0.8
    # Unmoved instances paired with no goal last frame are no lost object's either (with
    # ``same_look``, like unmoved ones paired with another goal): judged no goal's object while
    # the lost one lay elsewhere, they are not it now. Knocked onto its side by the place of a
    # plum beside it, a soup can no longer looked like its goal, but a foam brick, a
    # non-target lying still, did enough for the goal to "still see" its object: the lying can
    # inherited nothing, the brick took the goal and the can went to the bin (rot-swap-sel
    # episode 39).
    still_unpaired_are_others: bool = True
    # The robot knows where it set an object down: an object carried and placed passes its
    # pairing to the new instance nearest the place point, within this many cells, before the
    # rules for objects that moved by themselves. By those, a screwdriver set on its goal that
    # landed upside down lost its goal to a plum its grasp had knocked away (the plum, merged
    # with it in the grasp's frame, was re-identified by look as that instance), and the
    # screwdriver, unpaired on its own goal, went to the bin (rot-clutter-sel episode 10, see
    # ``inherited_pairings``). None: off, by default since session 28: with this and the
    # set-down spill rule (``GraphSequencerConfig.keep_set_down_spills``) on, the first 60
    # rot-clutter-sel episodes completed 30 against 33, the first 30 rot-swap-clutter-sel 14
    # against 15, the four sparse rows 379 of 400 against 377 (results/learned-experiments/
    # s28-setdown/). 20 cells (4 cm on the 2 mm grid) turns it on.
    carried_radius_cells: int | None = None


def _joint_counts(labels: np.ndarray, before: np.ndarray) -> tuple[dict, np.ndarray, np.ndarray]:
    """({(now, before): shared cells} for every pair of instances that share cells, cells of
    each instance now, cells of each instance before), from one ``np.unique``."""
    now_ok, before_ok = labels >= 0, before >= 0
    both = now_ok & before_ok
    if not both.any():
        return {}, np.zeros(0, np.int64), np.zeros(0, np.int64)
    base = int(before.max()) + 1
    codes, shared = np.unique(labels[both].astype(np.int64) * base + before[both], return_counts=True)
    pairs = {divmod(int(code), base): int(n) for code, n in zip(codes, shared)}
    return pairs, np.bincount(labels[now_ok]), np.bincount(before[before_ok])


def overlaps(labels: np.ndarray, before: np.ndarray) -> dict[tuple[int, int], float]:
    """Footprint IoU of every (now, before) pair of instances that share cells."""
    pairs, n_now, n_before = _joint_counts(labels, before)
    return {(i, j): float(s / (n_now[i] + n_before[j] - s)) for (i, j), s in pairs.items()}


def inherited_pairings(
    labels: np.ndarray,
    before: np.ndarray,
    paired: dict[int, int | None],
    claims: dict[int, float],
    looks: dict[int, dict[int, float]],
    goal_labels: np.ndarray,
    still_iou: float,
    cfg: TrackingConfig,
    appearance: dict[tuple[int, int], float] | None = None,
    carried: dict[int, tuple[int, int]] | None = None,
    heights: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[tuple[int, int], float]:
    """{(goal, instance now): similarity} for goals that lost sight of an object of theirs.

    ``paired``: the last frame's pairing of the instances of ``before``; ``claims``: how much
    each of them looked like its goal then; ``looks``: {goal: {instance now: similarity}};
    ``still_iou``: the footprint IoU at which an instance is one of the last frame's, unmoved.

    An object whose goal now sees nothing within ``cfg.drop`` of its claim (its partners on a
    goal the segmenter merged, still where they lay, aside) passes the claim on to its
    successor: the instance on the same footprint (it lies where it lay, looking otherwise),
    else a new instance on the goal (the robot put it there), else, of the new ones that lie on
    no other goal and hold ``cfg.knocked_min_share`` of its cells, the nearest within
    ``cfg.radius_cells`` (knocked), else the only one if it was the only object to go
    (carried to a buffer). An object merged where it lay with one
    put on its goal beside it (``cfg.merged_share``) passes nothing on.

    ``appearance``: {(instance now, instance before): descriptor score}; with
    ``cfg.same_look``, new instances re-identified as objects that went missing
    (:func:`reidentified`) are those objects: they are no other object's successor, and they
    do not count as the goal still seeing its object unless they were paired with the same
    goal (pieces of one object); nor do unmoved instances paired with another goal (a copy of
    the lost object's model, placed on its own goal, looks as it did).

    ``carried``: {instance before: grid cell (row, col)} of an object the robot carried and set
    down there since; its successor is the new instance nearest that cell
    (``cfg.carried_radius_cells``), whatever its goal sees now and whatever was re-identified
    as it by look.

    ``heights``: (now, before) top-down heights above the table (m) on the grid of ``labels``;
    with ``cfg.volume_ratio`` a successor must hold about the lost object's volume.
    """
    iou = overlaps(labels, before)
    merged = _merged_into(labels, before, cfg.merged_share)
    still = [(i, j) for (i, j), v in iou.items() if v >= still_iou]
    stayed, kept = {i for i, _ in still}, {j for _, j in still}
    new = [int(i) for i in np.unique(labels[labels >= 0]) if int(i) not in stayed]
    gone = [int(j) for j in np.unique(before[before >= 0]) if int(j) not in kept]
    alike = None if heights is None or cfg.volume_ratio is None else SameVolume(heights, labels, before, cfg)
    known = reidentified(new, gone, appearance, cfg.same_look, alike)
    out: dict[tuple[int, int], float] = {}
    for j, g in paired.items():
        if g is None or j not in claims or g not in looks:
            continue
        partners = {i for i, k in still if k != j and paired.get(k) == g}
        # New instances that are other objects; a piece of the same object (the segmenter cut
        # a screwdriver in two, both pieces paired with g and carried together) is no other.
        others = {i for i, k in known.items() if k != j and paired.get(k) != g}
        if cfg.same_look is not None:  # and unmoved ones paired with another goal (a copy of j's model) or none
            could_be_j = (g,) if cfg.still_unpaired_are_others else (None, g)
            others |= {i for i, k in still if paired.get(k) not in could_be_j}
        itself = [i for i, k in known.items() if k == j]
        # Set down by the robot: what lies there is it, however much something else looks like
        # its goal or like it now. In episode 10 the screwdriver's instance had held the plum
        # beside it too; the grasp knocked the plum away, and the plum, re-identified by look as
        # that instance, scored 1.34 against the screwdriver's goal, the screwdriver put there
        # upside down 0.73.
        put = _carried_successor(labels, j, new, others, carried, cfg)
        if put is None:
            seen = [v for i, v in looks[g].items() if i not in partners and i not in others]
            if seen and max(seen) >= claims[j] - cfg.drop:
                continue
            if j in merged and _beside_a_placed_one(labels, before, j, merged[j], g, goal_labels):
                continue
        same = [(iou[(i, k)], i) for i, k in still if k == j]
        if put is not None:
            succ = put
        elif same:
            succ = max(same)[1]
        elif itself:
            succ = itself[0]
        else:
            left_new = [i for i in new if i not in others]
            left_gone = [k for k in gone if k == j or k not in known.values()]
            succ = _moved_successor(labels, before, j, g, left_new, left_gone, goal_labels, cfg, alike)
        if succ is not None:
            out[(g, succ)] = max(out.get((g, succ), -np.inf), claims[j])
    return out


def reidentified(
    new: list[int],
    gone: list[int],
    appearance: dict[tuple[int, int], float] | None,
    same_look: float | None,
    alike=None,
) -> dict[int, int]:
    """{new instance: instance before} for the pairs of the one-to-one assignment of new
    instances to those that went missing, by descriptor score, that score ``same_look`` or more
    (and, given ``alike(new, before)``, pass it: of about the same volume)."""
    if same_look is None or not appearance or not new or not gone:
        return {}
    score = np.array(
        [[appearance.get((i, j), -np.inf) if alike is None or alike(i, j) else -np.inf for j in gone] for i in new]
    )
    rows, cols = linear_sum_assignment(-np.where(np.isfinite(score), score, -1e6))
    return {new[r]: gone[c] for r, c in zip(rows, cols) if score[r, c] >= same_look}


def _merged_into(labels: np.ndarray, before: np.ndarray, share: float) -> dict[int, int]:
    """{before: now} for instances of ``before`` with ``share`` of their footprint inside one
    instance now that is mostly something else (less than ``share`` of it on theirs)."""
    pairs, n_now, n_before = _joint_counts(labels, before)
    return {j: i for (i, j), s in pairs.items() if s >= share * n_before[j] and s < share * n_now[i]}


def _on_another_goal(cells: np.ndarray, g: int, goal_labels: np.ndarray, share: float) -> bool:
    """Whether at least ``share`` of ``cells`` (a mask) lies on goals other than ``g``."""
    under = goal_labels[cells]
    return bool(len(under)) and float(((under >= 0) & (under != g)).mean()) >= share


def _beside_a_placed_one(labels, before, j: int, i: int, g: int, goal_labels: np.ndarray) -> bool:
    """Whether what instance ``i`` holds beyond ``j``'s old footprint lies mostly on another goal:
    an object put on its goal beside ``j``, which the segmenter merged with it."""
    return _on_another_goal((labels == i) & (before != j), g, goal_labels, 0.5)


def cells_to(mask: np.ndarray, cell: tuple[int, int]) -> float:
    """Grid cells from ``cell`` (row, col) to the nearest cell of ``mask``; inf if it is empty."""
    cells = np.argwhere(mask)
    if not len(cells):
        return float("inf")
    return float(np.hypot(cells[:, 0] - cell[0], cells[:, 1] - cell[1]).min())


def nearest_instance(labels: np.ndarray, ids, cell: tuple[int, int], radius: float) -> int | None:
    """Of the instances ``ids`` of ``labels``, the one whose nearest cell lies closest to
    ``cell``, if within ``radius`` cells (ties: the lower id); None if none is that near."""
    near = [(d, i) for i in ids if (d := cells_to(labels == i, cell)) <= radius]
    return min(near)[1] if near else None


def _carried_successor(labels, j, new, others, carried, cfg) -> int | None:
    """The new instance (not another object's) nearest the cell where the robot set ``j`` down,
    within ``cfg.carried_radius_cells``; None if ``j`` was not carried or nothing new is near."""
    if not carried or j not in carried or cfg.carried_radius_cells is None:
        return None
    return nearest_instance(labels, [i for i in new if i not in others], carried[j], cfg.carried_radius_cells)


class SameVolume:
    """``(i, j)``: whether instance ``i`` now holds within ``cfg.volume_ratio`` of the volume
    instance ``j`` held before. Less of it passes where either is longer than
    ``cfg.volume_max_elongation`` times its middle extent: the segmenter cuts spoons and
    screwdrivers in pieces, and a piece is still the object."""

    def __init__(self, heights: tuple[np.ndarray, np.ndarray], labels: np.ndarray, before: np.ndarray, cfg):
        blank = np.zeros((*labels.shape, 3), np.uint8)
        self.scenes = (TopDownScene(blank, heights[0], labels), TopDownScene(blank, heights[1], before))
        self.slack, self.long = float(np.log(cfg.volume_ratio)), cfg.volume_max_elongation
        self._volume: dict[tuple[int, int], float] = {}
        self._long: dict[tuple[int, int], bool] = {}

    def _of(self, when: int, i: int) -> tuple[float, bool]:
        key = (when, i)
        if key not in self._volume:
            scene = self.scenes[when]
            self._volume[key] = heightmap_volume(scene, i)
            self._long[key] = elongated(sorted_extents(scene, i), self.long)
        return self._volume[key], self._long[key]

    def __call__(self, i: int, j: int) -> bool:
        (now, long_now), (was, long_was) = self._of(0, i), self._of(1, j)
        m = volume_mismatch(now, was, long_now or long_was)
        return m is not None and m <= self.slack


def _moved_successor(labels, before, j, g, new, gone, goal_labels, cfg, alike=None) -> int | None:
    if not new:
        return None
    on_goal = goal_labels == g
    shares = [(float(on_goal[labels == i].mean()), i) for i in new]
    share, i = max(shares)
    if share >= cfg.on_goal_share:
        return i
    was = np.argwhere(before == j)
    # A new instance mostly on another goal is that goal's object, put there: a soup can set
    # on its goal beside the screwdriver, merged with part of it, took the screwdriver's goal
    # as its nearest new instance, and the screwdriver was never moved (rot episode 72).
    free = [
        i
        for i in new
        if not _on_another_goal(labels == i, g, goal_labels, cfg.on_goal_share)
        and (labels == i).sum() >= cfg.knocked_min_share * len(was)
    ]
    if len(was) and free:
        centre = was.mean(axis=0)
        dist = sorted((float(np.hypot(*(np.argwhere(labels == i).mean(axis=0) - centre))), i) for i in free)
        near = [i for d, i in dist if d <= cfg.radius_cells]
        if near and alike is not None:
            near = [i for i in near if alike(i, j)] or near
        if near:
            return near[0]
    return free[0] if len(new) == 1 and free and gone == [j] else None
