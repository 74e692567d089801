"""The learned matcher: MatchNet descriptors of both scenes' objects, one-to-one by the
Hungarian method. Every goal object is in the current scene, so each goal instance takes
its best current partner (unless the similarity is below ``min_similarity``); a current
instance left over still pairs with a goal instance with room for it (two touching goal objects
the segmenter merged into one); the rest are the non-targets.

The descriptor's few best candidates for each goal instance are checked by template matching
(the object turned onto the goal instance, colour and height compared): that score is added to
theirs. Descriptors learned from 15 training objects confuse thin unseen objects (a spoon and a
screwdriver); the shapes, compared directly, do not.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from declutter.agents.base import Observation
from declutter.perception.base import Matcher
from declutter.perception.matching.crops import TopDownScene, object_crop, top_down
from declutter.perception.matching.extents import extent_penalties, volume_penalties
from declutter.perception.matching.modeling import MatchNet
from declutter.perception.matching.rotation import estimate_rotation
from declutter.perception.matching.tracking import TrackingConfig, inherited_pairings, overlaps

MATCHNET_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "matchnet"


@dataclass(frozen=True)
class MatcherConfig:
    top_k: int = 3  # candidates per goal instance checked by template matching
    template_weight: float = 1.0
    template_points: int = 250
    template_step_deg: int = 10
    # Sizes no resting pose changes (``extents``): a pairing whose sorted 3D extents differ by
    # more than ``extent_tolerance`` (largest log ratio; 0.2 is 22 %) loses ``extent_weight`` per
    # unit beyond it, at most ``extent_cap``: enough that a plum no longer takes a soup can's
    # goal (0.88 by its look), not so much that a goal object the segmenter cut in two loses its
    # whole self (a hammer's head and handle). Chosen on train objects; ``tools/toppled_matching.py``
    # measures it (each object knocked onto its side with chance 0.3 in 60
    # rot-sel scenes, 0.2 in 20 rot-clutter-sel ones): wrong-object pairings 22 -> 9, goals given
    # their own object 90.0 -> 89.7 %. On test objects, the same plus 60 rot-sel scenes with none
    # knocked over (seed 1): 40 -> 14 and 92.4 -> 93.3 %. Off by default (0): in episodes it
    # did not pay. With 2.0, on the first 30 episodes of each (``results/learned-experiments/
    # s21-69c9d4e/``): rot-clutter-sel 16 completed against 17 (the soup can in the bin in 6
    # failed episodes against 11), rot-swap-clutter-sel 12 against 17, rot-sel 29 against 30,
    # rot 29 against 29. Three of the lost episodes ended with a thin target (spoon,
    # screwdriver) in the bin; the segmenter cuts those in pieces, whose extents are not the
    # goal's (not traced further).
    extent_weight: float = 0.0
    extent_tolerance: float = 0.2
    extent_top_share: float = 0.5
    extent_cap: float = 0.6
    # An instance longer than this times its middle extent may be a piece of a long object
    # (the segmenter cuts spoons and screwdrivers), so only width and height are compared; a
    # compact one, perhaps toppled, is compared on all three. Session 22, tools/toppled_matching.py
    # with weight 2: wrong-object pairings (train clutter, train rot-sel) 9, 0 with all three
    # extents, 13, 0 with this at 2.2; on test 8, 5 -> 6, 6, goals given their own object
    # 93.4, 90.7 -> 94.6, 92.1 %. Off (inf) by default, as the penalty is: with both on, the
    # first 30 rot-clutter-sel episodes completed 14 against 12, but as many failed ones ended
    # with the target soup can in the bin (8), and more with a spoon or screwdriver there (5
    # against 3); rot-sel 30 against 30; rot-swap-clutter-sel 4 of the first 9 against 6
    # (results/learned-experiments/s22-extent-pieces/).
    extent_max_elongation: float = float("inf")
    # Volumes under the top surface (``extents.volume_penalties``): a pairing whose volumes
    # differ by more than ``volume_tolerance`` times loses ``volume_weight`` per unit of log
    # ratio beyond it, at most ``volume_cap`` (a smaller current volume is no fault where
    # either is longer than ``volume_max_elongation`` times its middle extent: pieces). On 60
    # test rot-clutter-sel scenes (learned segmenter), the 374 true pairs' ratios ran from 0.28
    # (a screwdriver piece) to 2.15, 1 % below 0.51, no compact object below 0.48; 20 of the
    # matcher's 42 wrong pairs lay beyond 2.5 times (a plum on a soup can's goal: 0.18-0.24).
    # The ``learned-volume`` matcher turns it on (and ``TrackingConfig.volume_ratio``).
    volume_weight: float = 0.0
    volume_tolerance: float = 2.5
    volume_cap: float = 1.5
    volume_max_elongation: float = 2.5
    # A goal instance this much larger than what is paired with it may be two touching objects
    # the segmenter merged: a current object left over pairs with it too, if it fits in the
    # rest (``merge_room`` of its own area) and is this similar (well above ``min_similarity``).
    merge_room: float = 0.6
    merge_similarity: float = 0.6
    # Once every paired object is placed, a left-over object pairs with a goal instance nothing
    # fills at this much lower similarity: a target the first pairing missed (toppled, or merged
    # with a neighbour then) is the likeliest thing to fill it; the bin would lose it for good.
    leftover_similarity: float = -0.5
    # An instance that lies where one lay at the last pairing (footprint IoU at least
    # ``still_iou``) is that object, unmoved: its pairing then, to a goal or to none, gets this
    # much more (see ``LearnedMatcher.observe_pairing``).
    still_iou: float = 0.5
    still_bonus: float = 0.5
    # An object whose look changed (knocked over) keeps its pairing through its successor
    # instance (``tracking.inherited_pairings``); None pairs from the look alone.
    tracking: TrackingConfig | None = field(default_factory=TrackingConfig)
    # The turn estimate settles half-turn ambiguities with the overlay shifted up to this many
    # cells (15: 3 cm; ``rotation._settle_flip``); 0 leaves it off. The ``learned-flip``
    # matcher turns it on (session 30), and ``learned-claim-flip``, the learned agent's since
    # session 44.
    half_turn_shift_cells: int = 0
    # Before the bin, an unpaired object that looks more like a goal than what is paired with it
    # (raw similarity, or the look it inherited, plus this margin) takes that goal
    # (:meth:`LearnedMatcher.outclaimed_goal`). The unmoved objects' prior (``still_bonus``) had
    # kept a plum on a screwdriver's goal (similarity 1.11) while the screwdriver, uncovered
    # since the first pairing, scored 1.57 against it and went to the bin (rot-clutter-sel
    # episode 37, session 39). None leaves it off (``--matcher learned``); ``learned-claim``
    # and ``learned-claim-flip`` (the learned agent's matcher since session 44) set 0.
    claim_margin: float | None = None


class LearnedMatcher(Matcher):
    name = "learned"

    def __init__(self, weights: str | Path | MatchNet | None = None, config: MatcherConfig | None = None):
        self.cfg = config or MatcherConfig()
        self.model = weights if isinstance(weights, MatchNet) else MatchNet.from_pretrained(weights or MATCHNET_WEIGHTS)
        self.model.eval()
        self._goal: tuple = (None, None, None)
        self.last: dict = {}
        # The last frame's (goal key, top-down labels, pairing, {paired instance: its similarity to its goal}).
        self._previous: tuple | None = None
        self._previous_height: np.ndarray | None = None  # the last pairing's top-down heights
        self._previous_looks: dict[int, np.ndarray] = {}  # the last pairing's descriptors (same_look)
        self._looks_now: dict[int, np.ndarray] = {}
        self._inherited: dict[tuple[int, int], float] = {}  # this frame's (goal, instance): similarity passed on
        self._carried: dict[int, tuple[int, int]] = {}  # last pairing's instance -> grid cell it was set down over

    def reset(self, ground_truth=None) -> None:
        self._goal = (None, None, None)
        self._previous = None
        self._previous_height = None
        self._previous_looks, self._looks_now = {}, {}
        self._inherited = {}
        self._carried = {}

    def observe_pairing(self, labels: np.ndarray, match: dict[int, int | None]) -> None:
        """The caller's final pairing of this frame's top-down ``labels`` (after its own
        corrections), which the next :meth:`match` keeps for objects that have not moved.
        Re-paired from scratch at every frame, a non-target the matcher had left alone for
        two steps took the goal of a Rubik's cube a missed grasp had knocked over, and the
        cube, no longer recognised, went to the bin (rot-sel episode 9). How much each goal's
        object looked like it is kept too, for ``tracking.inherited_pairings``."""
        sim, g_ids, c_ids = (self.last.get(k) for k in ("similarity", "goal_ids", "ids"))
        row = {g: r for r, g in enumerate(g_ids or [])}
        col = {i: k for k, i in enumerate(c_ids or [])}
        claims: dict[int, float] = {}  # instance -> how much it looked like its goal
        for i, g in match.items():
            if g is None:
                continue
            look = self._inherited.get((g, i))
            if look is None and sim is not None and g in row and i in col:
                look = float(sim[row[g], col[i]])
            if look is not None:
                claims[i] = look
        self._previous = (self._goal[0], labels.copy(), dict(match), claims)
        cur = self.last.get("current")
        self._previous_height = cur.height.copy() if cur is not None and cur.height.shape == labels.shape else None
        self._previous_looks = self._descriptors(labels)
        self._carried = {}

    def observe_carried(self, instance: int, cell: tuple[int, int]) -> None:
        """Kept for the next :meth:`match` only (``tracking.inherited_pairings``'s ``carried``)."""
        self._carried[int(instance)] = (int(cell[0]), int(cell[1]))

    def _descriptors(self, labels: np.ndarray) -> dict[int, np.ndarray]:
        """{instance: MatchNet descriptor} of ``labels`` over the last :meth:`match`'s maps, for tracking
        by look (``TrackingConfig.same_look``); empty when that is off."""
        cur = self.last.get("current")
        t = self.cfg.tracking
        if t is None or t.same_look is None or cur is None or cur.labels.shape != labels.shape:
            return {}
        if np.array_equal(labels, cur.labels) and set(cur.ids) <= set(self._looks_now):
            return {i: self._looks_now[i] for i in cur.ids}  # match described these already
        ids, desc = self.describe(TopDownScene(cur.colour, cur.height, labels))
        return dict(zip(ids, desc))

    def _appearance(self) -> dict[tuple[int, int], float] | None:
        """{(instance now, instance at the last pairing): descriptor score}, or None."""
        before, now = self._previous_looks, self._looks_now
        if not before or not now:
            return None
        return {(i, j): float(a @ b) for i, a in now.items() for j, b in before.items()}

    def _same_episode(self, labels: np.ndarray) -> bool:
        prev = self._previous
        return prev is not None and prev[0] == self._goal[0] and prev[1].shape == labels.shape

    def _still_prior(self, labels: np.ndarray, g_ids: list, c_ids: list) -> np.ndarray:
        """(goals, instances) bonus for the pairings of unmoved objects (``still_iou``)."""
        prior = np.zeros((len(g_ids), len(c_ids)), dtype=np.float32)
        c = self.cfg
        if not c.still_bonus or not self._same_episode(labels):
            return prior
        _, before, paired, _ = self._previous
        col, row = {i: k for k, i in enumerate(c_ids)}, {g: r for r, g in enumerate(g_ids)}
        for (i, j), iou in overlaps(labels, before).items():
            if i not in col or j not in paired or iou < c.still_iou:
                continue
            g = paired[j]
            if g is None:
                prior[:, col[i]] -= c.still_bonus
            elif g in row:
                prior[row[g], col[i]] += c.still_bonus
        return prior

    def _inherit(self, scored, similarity, cur: TopDownScene, goal_scene: TopDownScene, g_ids, c_ids) -> None:
        """Raise ``scored`` in place where a goal's object, no longer recognised, passed its
        pairing on (``tracking.inherited_pairings``); remembered for the next frame's claims."""
        self._inherited = {}
        if self.cfg.tracking is None or not self._same_episode(cur.labels) or not len(g_ids) or not len(c_ids):
            return
        _, before, paired, claims = self._previous
        looks = {g: {i: float(similarity[r, k]) for k, i in enumerate(c_ids)} for r, g in enumerate(g_ids)}
        found = inherited_pairings(
            cur.labels,
            before,
            paired,
            claims,
            looks,
            goal_scene.labels,
            self.cfg.still_iou,
            self.cfg.tracking,
            self._appearance(),
            self._carried,
            None if self._previous_height is None else (cur.height, self._previous_height),
        )
        col, row = {i: k for k, i in enumerate(c_ids)}, {g: r for r, g in enumerate(g_ids)}
        for (g, i), look in found.items():
            if g in row and i in col:
                r, k = row[g], col[i]
                scored[r, k] = max(scored[r, k], look)
                self._inherited[(g, i)] = look

    @torch.no_grad()
    def describe(self, scene: TopDownScene, ids: list[int] | None = None) -> tuple[list[int], np.ndarray]:
        """MatchNet descriptors of ``ids`` (default: every instance of ``scene``)."""
        c = self.model.config
        ids = scene.ids if ids is None else ids
        if not ids:
            return ids, np.zeros((0, c.embedding), dtype=np.float32)
        crops = np.stack([object_crop(scene, i, c.crop_cells, c.crop_stride) for i in ids])
        return ids, self.model(torch.from_numpy(crops)).numpy()

    def _goal_scene(self, obs: Observation, goal: np.ndarray):
        key = hash(goal.tobytes())
        if self._goal[0] != key:
            scene = top_down(obs.goal_rgb, obs.goal_depth, goal, obs.intrinsics, obs.extrinsics)
            self._goal = (key, scene, self.describe(scene))
        return self._goal[1], self._goal[2]

    def match(
        self, obs: Observation, current: np.ndarray, goal: np.ndarray, current_view: TopDownScene | None = None
    ) -> dict[int, int | None]:
        if obs.rgb is None or obs.depth is None:
            raise ValueError("matching needs the current RGB-D image; this observation has none")
        cur = current_view or top_down(obs.rgb, obs.depth, current, obs.intrinsics, obs.extrinsics)
        self._inherited = {}
        goal_scene, (g_ids, g_desc) = self._goal_scene(obs, goal)
        c_ids, c_desc = self.describe(cur)
        self._looks_now = dict(zip(c_ids, c_desc))
        out: dict[int, int | None] = {int(i): None for i in np.unique(current) if i >= 0}
        similarity = g_desc @ c_desc.T
        c = self.cfg
        if c.top_k and c.template_weight:
            for r in range(len(g_ids)):
                for k in np.argsort(-similarity[r])[: c.top_k]:
                    _, score = estimate_rotation(
                        cur, c_ids[k], goal_scene, g_ids[r], c.template_points, c.template_step_deg
                    )
                    similarity[r, k] += c.template_weight * score
        similarity -= self._extent_penalties(goal_scene, g_ids, cur, c_ids)
        if len(g_ids) and len(c_ids):
            scored = similarity + self._still_prior(cur.labels, g_ids, c_ids)
            self._inherit(scored, similarity, cur, goal_scene, g_ids, c_ids)
            rows, cols = linear_sum_assignment(-scored)
            for r, k in zip(rows, cols):
                if scored[r, k] >= self.model.config.min_similarity:
                    out[c_ids[k]] = g_ids[r]
            self._pair_into_merged_goals(out, scored, cur, goal_scene, g_ids, c_ids)
        self.last = {"current": cur, "goal": goal_scene, "similarity": similarity, "goal_ids": g_ids, "ids": c_ids}
        return out

    def _extent_penalties(self, goal_scene, g_ids, cur, c_ids) -> np.ndarray:
        """Size cues no resting pose changes: sorted extents and volume."""
        c = self.cfg
        volume = volume_penalties(
            goal_scene, g_ids, cur, c_ids, c.volume_weight, c.volume_tolerance, c.volume_cap, c.volume_max_elongation
        )
        return volume + extent_penalties(
            goal_scene,
            g_ids,
            cur,
            c_ids,
            c.extent_weight,
            c.extent_tolerance,
            c.extent_top_share,
            c.extent_cap,
            c.extent_max_elongation,
        )

    def _pair_into_merged_goals(self, out, similarity, cur, goal_scene, g_ids, c_ids) -> None:
        """Pair left-over current objects with goal instances that have room for them (see
        ``MatcherConfig.merge_room``), most similar first."""
        c = self.cfg
        area = {i: len(cur.instance_cells(i)) for i in c_ids}
        room = {g: len(goal_scene.instance_cells(g)) for g in g_ids}
        for i, g in out.items():
            if g is not None:
                room[g] -= area.get(i, 0)
        left = [k for k, i in enumerate(c_ids) if out.get(i) is None]
        for k in sorted(left, key=lambda k: -float(similarity[:, k].max())):
            fits = [r for r, g in enumerate(g_ids) if room[g] >= c.merge_room * area[c_ids[k]]]
            if not fits:
                continue
            r = max(fits, key=lambda r: similarity[r, k])
            if similarity[r, k] >= c.merge_similarity:
                out[c_ids[k]] = g_ids[r]
                room[g_ids[r]] -= area[c_ids[k]]

    def score_new_instances(self, labels: np.ndarray, ids: list[int]) -> None:
        """A spill split off a placed instance (``graphs.perceived.split_spills``) is an object
        the segmenter merged with it, perhaps a target: without a score of its own it could not
        pair with its goal at the end and went to the bin (rot, a plum beside the brick)."""
        cur, goal_scene = self.last.get("current"), self.last.get("goal")
        if cur is None or not ids or labels.shape != cur.labels.shape:
            return
        scene = TopDownScene(cur.colour, cur.height, labels)
        g_ids = self.last["goal_ids"]
        similarity = self._goal[2][1] @ self.describe(scene, ids)[1].T
        if self.cfg.template_weight:
            for r, g in enumerate(g_ids):
                for k, i in enumerate(ids):
                    _, score = estimate_rotation(
                        scene, i, goal_scene, g, self.cfg.template_points, self.cfg.template_step_deg
                    )
                    similarity[r, k] += self.cfg.template_weight * score
        similarity -= self._extent_penalties(goal_scene, g_ids, scene, ids)
        self.last = {
            **self.last,
            "current": scene,
            "similarity": np.concatenate([self.last["similarity"], similarity], axis=1),
            "ids": list(self.last["ids"]) + list(ids),
        }

    def pair_new_instances(self, match: dict[int, int | None], new: list[int], keep: set[int]) -> dict[int, int | None]:
        """A piece split off a placed instance was no part of the first pairing, made on the
        merged one, and another object may have taken its goal meanwhile: a plum buffered
        beside the soup can's goal merged with the can once it was placed there, and the foam
        brick, a non-target, was paired with the plum's goal (similarity 1.36 against the
        plum's 1.80), placed on it, and the plum went to the bin (rot-swap-sel episode 29)."""
        sim, g_ids, c_ids = (self.last.get(k) for k in ("similarity", "goal_ids", "ids"))
        if sim is None or not new or not len(g_ids):
            return match
        col = {i: k for k, i in enumerate(c_ids)}
        held = {match.get(i) for i in keep}
        rows = [r for r, g in enumerate(g_ids) if g not in held]
        out = dict(match)
        scored = [i for i in new if i in col]
        for i in sorted(scored, key=lambda i: -float(sim[rows, col[i]].max()) if rows else 0.0):
            if not rows:
                break
            r = max(rows, key=lambda r: sim[r, col[i]])
            best, g = float(sim[r, col[i]]), g_ids[r]
            holders = [j for j, h in out.items() if h == g]
            if best >= self.model.config.min_similarity and all(sim[r, col[j]] < best for j in holders if j in col):
                for j in holders:
                    out[j] = None
                out[i] = g
                rows.remove(r)
        return out

    def outclaimed_goal(self, instance: int, match: dict[int, int | None], keep: set[int]) -> int | None:
        margin = self.cfg.claim_margin
        sim, g_ids, c_ids = (self.last.get(k) for k in ("similarity", "goal_ids", "ids"))
        if margin is None or sim is None or instance not in c_ids or match.get(instance) is not None:
            return None
        col = {i: k for k, i in enumerate(c_ids)}
        held = {match.get(i) for i in keep}
        best = None
        for r, g in enumerate(g_ids):
            mine = float(sim[r, col[instance]])
            holders = [j for j, h in match.items() if h == g]
            if g in held or not holders or mine < self.model.config.min_similarity:
                continue  # a goal nothing holds is the leftovers' (``pair_leftovers``)
            looks = [
                max(float(sim[r, col[j]]) if j in col else -np.inf, self._inherited.get((g, j), -np.inf))
                for j in holders
            ]
            gap = mine - max(looks) - margin
            if gap > 0 and (best is None or gap > best[0]):
                best = (gap, g)
        return None if best is None else best[1]

    def observe_claim(self, instance: int, goal: int) -> None:
        """The previous pairing's holders of ``goal`` are unpaired, and ``instance`` claims it
        with its own look: once set down, its successor inherits the goal (``_inherit``), and an
        unmoved holder loses ``still_bonus``."""
        if self._previous is None:
            return
        key, labels, paired, claims = self._previous
        paired, claims = dict(paired), dict(claims)
        for j, h in paired.items():
            if h == goal:
                paired[j] = None
                claims.pop(j, None)
        sim, g_ids, c_ids = (self.last.get(k) for k in ("similarity", "goal_ids", "ids"))
        if sim is not None and goal in g_ids and instance in c_ids:
            claims[instance] = float(sim[list(g_ids).index(goal), list(c_ids).index(instance)])
        paired[instance] = goal
        self._previous = (key, labels, paired, claims)

    def pair_leftovers(self, leftovers: list[int], goals: list[int]) -> dict[int, int]:
        sim, g_ids, c_ids = (self.last.get(k) for k in ("similarity", "goal_ids", "ids"))
        if sim is None or not leftovers or not goals:
            return {}
        rows = [r for r, g in enumerate(g_ids) if g in goals]
        cols = [k for k, i in enumerate(c_ids) if i in leftovers]
        if not rows or not cols:
            return {}
        sub = sim[np.ix_(rows, cols)]
        out = {}
        for a, b in zip(*linear_sum_assignment(-sub)):
            if sub[a, b] >= self.cfg.leftover_similarity:
                out[c_ids[cols[b]]] = g_ids[rows[a]]
        return out

    def rotations(self, match: dict[int, int | None]) -> dict[int, float]:
        """Planar yaw change (radians) from current to goal of every matched instance of the
        last :meth:`match` call."""
        cur, goal = self.last.get("current"), self.last.get("goal")
        if cur is None:
            raise RuntimeError("call match() before rotations()")
        out = {}
        cur_ids, goal_ids = set(cur.ids), set(goal.ids)
        for i, g in match.items():
            if g is not None and i in cur_ids and g in goal_ids:
                out[i] = estimate_rotation(cur, i, goal, g, shift_cells=self.cfg.half_turn_shift_cells)[0]
        return out
