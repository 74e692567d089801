"""Graph sequencers (Alg. 2): take each object out, score the rest against the goal graph.

The scene with object ``k`` removed is rebuilt from the pixels (corridors that only ``k``
blocked open up), scored against the goal scene's graph, and the objects are ranked by that
similarity, best first; targets whose goal other objects now cover come last (their move
could only be a buffer move), and those with objects still to move close beside their goal
after those with room about theirs. Scorers: exact GED, a learned SimGNN, and, as the
paper's ablations, exact GED on position graphs and no graph at all (a random accessible
order).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from declutter.agents.base import Observation, Sequencer
from declutter.agents.graspers.masks import STRAY_BASE
from declutter.graphs.ged import graph_edit_distance
from declutter.graphs.perceived import (
    SETTLE_VISITS,
    SPILL_PICKS,
    PerceivedScene,
    SetDown,
    near_goal,
    perceive,
    spill_pieces,
)
from declutter.graphs.scene_graph import GraphConfig, SceneGraph
from declutter.perception.base import Matcher, Segmenter, instance_ids
from declutter.simulation.heightmap import WorkspaceConfig

# The last resort (``GraphSequencer._last_resort``) tries each spot this many times: a piece
# that is part of a placed object comes back to the same spot, and would loop to the step budget.
LAST_RESORT_TRIES = 2
LAST_RESORT_RADIUS_M = 0.03
LAST_RESORT_SPILL_CELLS = 100  # 4 cm²; ``perceive`` splits off spills of SPILL_CELLS (12 cm²)
# A target the placer set down off its goal because it found the goal taken
# (``Action.info["goal_taken"]``) was judged by the placer's rule, which may see more than
# ``PerceivedScene.goal_taken`` does (placed neighbours, a few cells of overlap). Once that has
# happened DECLINE_AFTER times running, the target waits as a taken one until another object
# is picked up from within DECLINED_MARGIN_CELLS of its goal. Without this, seq-20 episode 4
# (oracle placer, no graph) moved the foam brick from buffer to buffer 3 cm apart 8 times, and a
# spoon 26 times, while a ball grazed each goal (70 steps, lower bound 21). Waiting after the
# first time cost the learned agent: its placer sets a target picked up from its last buffer
# down at the goal after all (``LearnedPlacer._from_last_buffer``), which would have worked, and
# other objects moved meanwhile blocked it (rot episode 23, 6 steps to 8). A target buffered
# because its goal was out of reach from this grasp does not wait: the next grasp may reach it.
DECLINE_AFTER = 2
DECLINED_MARGIN_CELLS = 15  # 3 cm


def ged_similarity(ged: float, n1: int, n2: int) -> float:
    """SimGNN's normalised similarity exp(-GED / ((|G1| + |G2|) / 2))."""
    return float(np.exp(-ged / ((n1 + n2) / 2.0)))


def robot_neighbours(graph: SceneGraph) -> set[int]:
    """Instance ids a straight, free path joins to the robot vertex."""
    return {graph.ids[v] for v in np.flatnonzero(graph.adjacency[0]) if v != 0}


class GraphScorer(ABC):
    name = "scorer"

    def similarity(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        """Similarity of each graph to ``goal``. Taking out one of several interchangeable
        objects (say isolated non-targets) leaves the same labelled graph: each distinct graph
        is scored once, in order of first appearance."""
        keys = [(tuple(map(str, g.labels)), g.adjacency.tobytes()) for g in graphs]
        first = {k: n for n, k in reversed(list(enumerate(keys)))}
        unique = sorted(set(first.values()))
        scores = dict(zip(unique, self.score([graphs[n] for n in unique], goal)))
        return np.array([scores[first[k]] for k in keys], dtype=float)

    @abstractmethod
    def score(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        """Similarity of each of ``graphs`` (all distinct) to ``goal``."""


class ExactGEDScorer(GraphScorer):
    name = "exact-ged"

    def score(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        return np.array(
            [
                ged_similarity(
                    graph_edit_distance(g.labels, g.adjacency, goal.labels, goal.adjacency).distance, len(g), len(goal)
                )
                for g in graphs
            ]
        )


@dataclass
class GraphSequencerConfig:
    graph: GraphConfig = field(default_factory=GraphConfig)
    workspace: WorkspaceConfig = field(default_factory=WorkspaceConfig)
    seed: int = 0  # for the random order of the no-graph baseline and for ties
    # The spill of an object the robot has just set down, on what was free table, stays part of
    # it (``graphs.perceived.SetDown``). Off by default since session 28 (measured with
    # ``TrackingConfig.carried_radius_cells``, which see).
    keep_set_down_spills: bool = False
    # Targets whose free goal has objects still to move close beside it come after the others
    # (``PerceivedScene.goal_crowded``; session 43).
    crowded_last: bool = True
    # Objects seen off the workspace within reach (strays) come first until the endgame, not
    # only while a goal is unfilled: off the workspace, a target is no candidate for its goal,
    # and what else looks like that goal takes it. A Rubik's cube a stuck place left by the
    # workspace's edge lost its goal to a soup can, a non-target, and when brought back at the
    # end went to the bin (rot-sel episode 49, session 45). False: session 38's rule. On with
    # ``--sequencer simgnn-strays-first``.
    strays_first: bool = False


class GraphSequencer(Sequencer):
    """Ranks the objects not yet at their goal; ``scorer=None`` is the no-graph baseline."""

    def __init__(
        self,
        segmenter: Segmenter,
        matcher: Matcher,
        scorer: GraphScorer | None,
        config: GraphSequencerConfig | None = None,
        name: str = "graph",
    ):
        self.segmenter, self.matcher, self.scorer = segmenter, matcher, scorer
        self.cfg = config or GraphSequencerConfig()
        self.name = name
        self.uses_ground_truth = segmenter.uses_ground_truth or matcher.uses_ground_truth
        self.last: dict = {}
        self._goal_cache: tuple = (None, None)
        self.last_image_labels: np.ndarray | None = None  # the current image's segmentation, last decision
        self.last_scene: PerceivedScene | None = None  # what the last decision perceived (match included)
        self.last_strays: np.ndarray | None = None  # the segmenter's strays of that frame
        self._perceive_cache: dict = {}
        self._goal_visits: dict[int, int] = {}  # goal id -> pick-ups from near it (SETTLE_VISITS)
        self._spill_picks: dict[int, int] = {}  # goal id -> pick-ups of its placed object's spills
        self._last_resort_tried: list[np.ndarray] = []
        self._set_down: SetDown | None = None
        self._own: dict[int, np.ndarray] = {}
        self._declined: dict[int, tuple[int, np.ndarray]] = {}

    def reset(self, ground_truth=None) -> None:
        self.segmenter.reset(ground_truth)
        self.matcher.reset(ground_truth)
        self.rng = np.random.default_rng(self.cfg.seed)  # every episode draws the same stream
        self._perceive_cache: dict = {}
        self._goal_visits: dict[int, int] = {}
        self._spill_picks: dict[int, int] = {}
        self._last_resort_tried: list[np.ndarray] = []  # where _last_resort sent the grasper
        self._set_down: SetDown | None = None  # the object just set down, for the next perceive
        self._own: dict[int, np.ndarray] = {}  # goal id -> footprint of its object as the robot set it down
        # goal id -> (times running its target was set down off it, taken; its footprint grown)
        self._declined: dict[int, tuple[int, np.ndarray]] = {}

    def order(self, obs: Observation) -> list[int]:
        settled = frozenset(g for g, n in self._goal_visits.items() if n >= SETTLE_VISITS)
        whole = frozenset(g for g, n in self._spill_picks.items() if n >= SPILL_PICKS)
        set_down, self._set_down = self._set_down, None
        own = self._own if self.cfg.keep_set_down_spills else None
        scene = perceive(
            obs, self.segmenter, self.matcher, self.cfg.workspace, self._perceive_cache, settled, whole, set_down, own
        )
        if set_down is not None and (i := set_down.placed_instance(scene)) is not None:
            self._own[scene.match[i]] = scene.current == i
        self.last_image_labels, self.last_scene = scene.image_labels, scene
        ranked = self.rank(scene)
        self._count_visit(scene, ranked)
        # Objects seen off the workspace within reach come last in the endgame (and otherwise
        # first, ``strays_first``); the placer brings them back onto it.
        self.last_strays = self.segmenter.last_strays
        if self.last_strays is not None:
            strays = [STRAY_BASE + k for k in instance_ids(self.last_strays)]
            if strays and self.segmenter.top_split and self.cfg.strays_first and not scene.endgame:
                ranked = strays + ranked
            elif strays and self.segmenter.top_split and scene.unfilled and not scene.endgame:
                # A stray may be the object of a goal nothing fills: it comes back before the
                # unpaired objects, which wait for that goal in buffers. With the tennis ball
                # off the workspace, a spoon went from buffer to buffer 2 cm apart for 40
                # steps (rot-clutter-sel episode 2, ``learned-edge``, session 38).
                unpaired = [i for i in ranked if scene.match.get(i) is None]
                ranked = [i for i in ranked if scene.match.get(i) is not None] + strays + unpaired
            else:
                ranked = ranked + strays
        return ranked or self._last_resort(scene)

    def _last_resort(self, scene: PerceivedScene) -> list[int]:
        """With nothing else left, the unpaired pieces taken for parts of paired objects
        (``PerceivedScene.fragments``), largest first, then the smaller spills of placed
        instances (``LAST_RESORT_SPILL_CELLS``, made instances of their own in ``scene``), each
        spot at most ``LAST_RESORT_TRIES`` times: the episode would end here otherwise. A spoon
        dropped beside the plum on its goal was taken for a piece of it and never binned
        (rot-clutter-sel episode 5); a padlock the soup can set on its goal hid from the camera
        showed only a 3-6 cm² rim, merged with the can (episode 38). A piece that is part of a
        placed object comes up with it, and the placer puts it back on its goal
        (``LearnedPlacer._adopt_lifted``)."""
        ws = self.cfg.workspace

        def untried(mask: np.ndarray) -> np.ndarray | None:
            xy = np.array(ws.to_world(*np.argwhere(mask).mean(axis=0)))
            near = sum(np.hypot(*(xy - t)) < LAST_RESORT_RADIUS_M for t in self._last_resort_tried)
            return xy if near < LAST_RESORT_TRIES else None

        out = []
        for i in sorted(scene.fragments, key=lambda i: -int((scene.current == i).sum())):
            mask = scene.current == i
            if mask.any() and (xy := untried(mask)) is not None:
                out.append((i, xy))
        if not out:
            pieces = spill_pieces(scene.current, scene.goal, scene.match, scene.done, LAST_RESORT_SPILL_CELLS)
            for _, piece in sorted(pieces, key=lambda p: -int(p[1].sum())):
                if (xy := untried(piece)) is not None:
                    i = int(scene.current.max()) + 1
                    scene.current = np.where(piece, i, scene.current)
                    scene.match[i] = None
                    out.append((i, xy))
        if out:
            self._last_resort_tried.append(out[0][1])
        return [i for i, _ in out]

    def claim_goal(self, i: int) -> int | None:
        """The goal unpaired object ``i`` of the last decision, about to go to the bin, looks
        more like than what holds it does (``Matcher.outclaimed_goal``), given to it in this
        decision's pairing and the matcher's memory of it; None if none. Placed objects and
        pieces of paired ones (``PerceivedScene.fragments``) keep what they have."""
        scene = self.last_scene
        if scene is None or i >= STRAY_BASE or i in scene.fragments:
            return None
        g = self.matcher.outclaimed_goal(i, scene.match, scene.done)
        if g is None:
            return None
        for j, h in scene.match.items():
            if h == g:
                scene.match[j] = None
        scene.match[i] = g
        self.matcher.observe_claim(i, g)
        return g

    def observe_carried(self, i: int, xy: tuple[float, float], goal_taken: bool = False) -> None:
        """Object ``i`` of the last decision was carried and set down with the grasp point over
        ``xy`` (world, m), off its goal if the placer found that ``goal_taken``: the matcher
        passes its pairing to what lies there now, its spill on what was free table stays part
        of it (``graphs.perceived.SetDown``), and a target set down off a taken goal waits for
        it to clear (``DECLINED_MARGIN_CELLS``)."""
        scene = self.last_scene
        if scene is None or i >= STRAY_BASE or not (scene.current == i).any():
            return
        self._note_declined(scene, i, goal_taken)
        cell = self.cfg.workspace.to_pixel(*xy)
        self.matcher.observe_carried(i, cell)
        if self.cfg.keep_set_down_spills:  # else nothing reads the set-down memory
            self._own.pop(scene.match.get(i), None)  # it lies elsewhere now
            self._set_down = SetDown(cell, (scene.current < 0) | (scene.current == i))

    def _note_declined(self, scene: PerceivedScene, i: int, goal_taken: bool) -> None:
        """Another target's goal that object ``i`` was picked up near may be free now; the goal
        of a target the placer set down off it, finding it taken, is taken once more."""
        picked, g = scene.current == i, scene.match.get(i)
        self._declined = {h: v for h, v in self._declined.items() if h == g or not (v[1] & picked).any()}
        if g is None:
            return
        if not goal_taken:
            self._declined.pop(g, None)
        elif (goal := scene.goal == g).any():
            times = self._declined[g][0] if g in self._declined else 0
            self._declined[g] = (times + 1, ndimage.binary_dilation(goal, iterations=DECLINED_MARGIN_CELLS))

    def _waiting(self) -> set[int]:
        """Goal ids whose target waits for them to clear (``DECLINE_AFTER``)."""
        return {g for g, (times, _) in self._declined.items() if times >= DECLINE_AFTER}

    def image_mask(self, i: int) -> np.ndarray:
        """(H, W) bool: the camera pixels of object ``i`` of the last decision's order, an
        instance of its segmentation or stray ``i - STRAY_BASE``."""
        if i >= STRAY_BASE and self.last_strays is not None:
            return self.last_strays == i - STRAY_BASE
        if self.last_image_labels is None:
            raise RuntimeError("the sequencer has not segmented this frame yet")
        return self.last_image_labels == i

    def _count_visit(self, scene: PerceivedScene, ranked: list[int]) -> None:
        """The first-ranked object, if it lies near its goal, is about to be picked up from it
        again (see ``SETTLE_VISITS``); if it is a placed object's spill, so is that spill
        (``SPILL_PICKS``)."""
        if ranked and ranked[0] in scene.spilled_from:
            g = scene.spilled_from[ranked[0]]
            self._spill_picks[g] = self._spill_picks.get(g, 0) + 1
        g = scene.match.get(ranked[0]) if ranked else None
        if g is not None and near_goal(scene.current == ranked[0], scene.goal == g, self.cfg.workspace):
            self._goal_visits[g] = self._goal_visits.get(g, 0) + 1

    def rank(self, scene: PerceivedScene) -> list[int]:
        builder = scene.current_builder(self.cfg.workspace, self.cfg.graph)
        candidates = [i for i in builder.inst.ids if i not in scene.done and i not in scene.fragments]
        if not candidates:
            return []
        full = builder.graph()
        accessible, reach = full.accessible(), robot_neighbours(full)
        without = [builder.graph(removed=i) for i in candidates]
        if self.scorer is None:
            score = self.rng.random(len(candidates))
        else:
            key = hash(scene.goal.tobytes())  # the goal image, and so its graph, stays put all episode
            if self._goal_cache[0] != key:
                self._goal_cache = (key, scene.goal_graph(self.cfg.workspace, self.cfg.graph))
            goal = self._goal_cache[1]
            score = self.scorer.similarity(without, goal)
        waiting = self._waiting()
        waits = [scene.match.get(i) in waiting for i in candidates]
        taken = [w or scene.goal_taken(i) for w, i in zip(waits, candidates)]
        # A target with objects still to move close beside its free goal goes after those with
        # room about theirs: set down first, it may knock them over (``CROWD_MARGIN_CELLS``).
        crowded = (
            [not t and scene.goal_crowded(i) for t, i in zip(taken, candidates)]
            if self.cfg.crowded_last
            else [False] * len(candidates)
        )
        # A non-target in nobody's way (it lies on no goal and its removal opens no target a
        # straight path from the robot) waits until the targets are placed: the bin is for
        # good, and with fewer objects about the matcher may yet find it a goal (``perceive``).
        # One that may still be the object of a goal nothing fills (a toppled target the
        # matcher no longer knows) waits even if it is in the way, unless it lies on a goal:
        # moved early it can only go to a buffer, and it was moved from buffer to buffer.
        targets = {i for i in candidates if scene.match.get(i) is not None}
        covering = {i: scene.covers_a_goal(i) for i in candidates}
        # One lying where the goal image sees nothing goes first, and never waits: once the goal
        # objects stand, the camera will not see it (``HIDDEN_SHARE``).
        hidden = [scene.hidden_at_goal(i) for i in candidates]
        later = [
            scene.match.get(i) is None
            and not covering[i]
            and not hidden[k]
            and (scene.may_be_target(i) or not (robot_neighbours(without[k]) & targets) - reach)
            for k, i in enumerate(candidates)
        ]
        self.last = {
            "candidates": candidates,
            "score": np.asarray(score).tolist(),
            "goal_taken": taken,
            "goal_crowded": crowded,
            "hidden_at_goal": hidden,
            "declined": sorted(waiting),
        }
        # A target whose goal is covered can only go to a buffer: it comes after the others, in
        # score order, and only if it covers another goal itself (a swap cycle); one that blocks
        # nothing waits for its goal to clear, so no target is shuttled between buffers. A
        # waiting non-target comes after even those: ranked before a swap cycle, it was the one
        # object free to move, and went from buffer to buffer a few centimetres apart until the
        # step budget ran out (rot-swap-sel, 8 of 24 failures). A target waiting for its goal
        # to clear (``DECLINE_AFTER``) is no part of a swap cycle even if it covers a goal: with
        # no spot off the goals, the oracle placer set a spoon from one spot on the soup can's
        # goal to the next six times, while a non-target grazed the spoon's goal (seq-20
        # episode 4).
        ranked = sorted(
            range(len(candidates)),
            key=lambda k: (
                later[k],
                taken[k],
                not hidden[k],
                crowded[k],
                -score[k],
                candidates[k] not in accessible,
                k,
            ),
        )
        keep = [k for k in ranked if not taken[k] or (covering[candidates[k]] and not waits[k])]
        return [candidates[k] for k in (keep or ranked)]
