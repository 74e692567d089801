"""The learned placer part: PlaceNet template matching between the grasp-time view and the
goal image (paper §3.2), with buffers for taken goals and the bin for non-targets.

It needs what the robot saw when it grasped (the agent tells it, see ``observe_grasp``):
at place time the object is in the hand, out of the camera's view. The bin decision and the
goal object come from the same matching the sequencer used (its mask source): PlaceNet's own
none-logit threshold tells targets from non-targets far worse (README, "Place"), so it is
kept for a mask source that cannot tell (``use_matching=False``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.ndimage import binary_dilation

from declutter.agents.arm_model import ArmModel
from declutter.agents.base import Action, Observation, Placer
from declutter.agents.graspers.masks import MaskSource, TargetView
from declutter.perception.matching.extents import volume_mismatch, volume_under
from declutter.policies.place.policy import OCCUPIED_HEIGHT, PlacePolicy, carry, grasp_point, wrist_yaw
from declutter.simulation.heightmap import project_heightmap
from declutter.simulation.primitives import normalize_grasp_yaw, release_fingertip_z
from declutter.simulation.robot import WRIST_YAW_WINDOW, Panda

# A target picked up with its centre this near where the last buffer move set one down is
# not buffered again (``LearnedPlacer._from_last_buffer``). Centres, not grasp points: a
# screwdriver buffered 3 cm off and grasped again elsewhere along it, 4.6 cm from the first
# grasp, was buffered again (rot episode 0).
BUFFER_LOOP_RADIUS = 0.04  # m
# What the grasp lifted: heightmap cells at least this much lower after it than before. An
# instance with this share of its cells among them came up in the hand (the rest of an object
# the segmentation cut in two, when one piece was grasped).
LIFTED_DROP_M = 0.01
LIFTED_SHARE = 0.5  # of the cells the hand does not hide
HAND_ABOVE_M = 0.05
# What the grasp left: cells of a paired instance still standing, unemptied, after the grasp.
# This many (and this share of the instance) are another object merged with the held one.
LEFT_MIN_CELLS = 120  # 4.8 cm²: a plum's footprint is about 20 cm²
LEFT_MIN_SHARE = 0.15
LEFT_GROW_CELLS = 2  # the rim of what stayed goes with it
# The held object's rim, which its instance mask misses (the learned foreground loses the edges),
# went up with it: cells this near the mask are not standing on the table any more. Counted as
# standing, the rim of a spoon set 2 cm off its goal covered 53 of its goal's cells, the goal
# was taken, and the spoon went to a buffer instead of back onto it (rot episode 79, twice).
HELD_RIM_CELLS = 3
# An unpaired object goes to a buffer, not the bin, when a paired instance may have come up with
# it: this much of it shows past the hand, all but emptied. Binned, a screwdriver handle the
# segmenter cut off its shaft (117 cells, paired with nothing) took the screwdriver with it: the
# shaft, paired with its goal, showed 84 of its 696 cells, every one emptied, short of the 100
# that adopt its goal (rot episode 89). Set down, the object is seen whole at the next look.
SUSPECT_JUDGE_CELLS = 40  # 1.6 cm²
SAME_GOAL_SHARE = 0.5  # a lifted instance whose goal footprint is this much the held one's is a piece of it
REACH_TRIES = 4  # places the arm model finds out of reach, each ruled out, before another kind is tried
DEFAULT_WEIGHTS = Path(__file__).resolve().parents[2] / "assets" / "weights" / "place"


def grasp_yaw_for_turn(yaw: float, turn: float, reaches=None) -> float:
    """Of ``yaw`` and the same grasp half a turn round (both inside the wrist's window), the one
    that leaves the wrist most room to turn the object by ``turn`` afterwards; with
    ``reaches(grasp_yaw, release_yaw)`` (2: the arm reaches both poses, 1: the grasp only,
    0: not the grasp), the one it rates highest first."""
    best, room = yaw, (-math.inf, -math.inf)
    for y in (yaw, yaw + math.pi, yaw - math.pi):
        if not Panda.wrist_can_turn_to(y):
            continue
        end = wrist_yaw(y, turn)
        margin = -1.0 if end is None else min(end - WRIST_YAW_WINDOW[0], WRIST_YAW_WINDOW[1] - end)
        rank = (0.0 if reaches is None or end is None else float(reaches(y, end)), margin)
        if rank > room:
            best, room = y, rank
    return best


class LearnedPlacer(Placer):
    name = "learned"
    needs_images = True

    def __init__(
        self,
        policy: PlacePolicy,
        masks: MaskSource,
        use_matching: bool = True,
        buffers_in_view: bool = True,
        arm: ArmModel | None = None,
    ):
        self.policy, self.masks, self.use_matching = policy, masks, use_matching
        # The agent's model of its arm: poses it cannot reach are not tried (``_reachable``).
        self.arm = arm
        # Buffers out of the goal image's blind spots where there is room (PlacePolicy.decide_buffer).
        self.buffers_in_view = buffers_in_view
        self.uses_ground_truth = masks.uses_ground_truth
        self.last: dict = {}
        self.last_lifted: list = []
        self.last_unadopted: list = []  # lifted pieces whose goal the volume check refused
        self.last_claimed = False  # the held object took a goal on its way to the bin (_claim_goal)
        self.last_left_behind = 0  # cells of the grasped instance that stayed on the table

    @classmethod
    def from_pretrained(
        cls,
        masks: MaskSource,
        weights: str | Path | None = None,
        use_matching: bool = True,
        arm: ArmModel | None = None,
    ) -> LearnedPlacer:
        """``arm``: the agent's arm model, shared with its other parts (default: its own)."""
        policy = PlacePolicy.from_pretrained(Path(weights) if weights else DEFAULT_WEIGHTS)
        return cls(policy, masks, use_matching, arm=arm or ArmModel())

    def reset(self, ground_truth=None) -> None:
        self.masks.reset(ground_truth)
        self._grasp: tuple[TargetView, Action] | None = None
        self._goal: tuple | None = None
        self._region, self._matched, self._turn_prior, self._maybe = None, True, None, False
        self._obj, self._lift_checked = None, True
        self._lifted_cells: np.ndarray | None = None  # grid cells of other instances that came up with it
        self._stray: tuple | None = None  # (grid, workspace heightmap) of an object picked up off it
        self._tries, self._put_back_tried = 0, False
        self._failed_turns: list[float] = []
        self._failed_buffers: list[tuple[float, float]] = []
        self._last_buffer: tuple[float, float] | None = None  # where it set the object's centre down

    def observe_grasp(self, obs: Observation, obj, action: Action) -> Action:
        """The view and grasp the next place starts from (called by the agent as it grasps),
        and the footprint of the goal object matched to the grasped one (None: a non-target).

        Returns the grasp to execute: the same grasp, its wrist yaw perhaps half a turn
        round (the fingers cannot tell), so that the turn the matcher expects at the goal is
        one the wrist can make (``grasp_yaw_for_turn``)."""
        ws = self.policy.workspace
        self._stray = None
        if self.masks.off_workspace(obs, obj):
            # Unmatched until it is back on the workspace: its view on the grid moved over it,
            # and the workspace as it is, to find it a free spot.
            view, grid = self.masks.view_reaching(obs, obj, ws)
            self._stray = (grid, self.masks.view(obs, obj, ws).height)
            self._region, self._matched, self._turn_prior, self._maybe = None, False, None, False
        else:
            self._region = self.masks.goal_region(obs, obj, ws) if self.use_matching else None
            self._matched = self._region is not None or not self.use_matching
            self._turn_prior = self.masks.goal_turn(obs, obj) if self.use_matching and self._matched else None
            # Unpaired, but some goal is unfilled: perhaps its object, moved now because it is in the way.
            self._maybe = not self._matched and self.masks.may_be_target(obs, obj)
            view = self.masks.view(obs, obj, ws)
            if self._turn_prior is not None:
                reaches = self._reaches_goal(view, action)
                yaw = grasp_yaw_for_turn(normalize_grasp_yaw(action.yaw), self._turn_prior, reaches)
                action = replace(action, yaw=yaw)
        self._grasp = (view, action)
        self._obj, self._lift_checked, self.last_lifted = obj, self._stray is not None, []
        self.last_unadopted, self.last_claimed = [], False
        self._lifted_cells = None
        self.last_left_behind = 0
        self._tries, self._put_back_tried = 0, False
        self._failed_turns: list[float] = []
        self._failed_buffers: list[tuple[float, float]] = []
        return action

    def _reaches_goal(self, view: TargetView, grasp: Action):
        """``reaches(grasp_yaw, release_yaw)`` for ``grasp_yaw_for_turn``: 2 if the arm reaches
        the grasp and the place that sets the object's centre on its goal's (the goal object's
        footprint, ``self._region``), 1 the grasp only, 0 not the grasp; None without an arm
        model or a footprint."""
        if self.arm is None or self._region is None or not self._region.any() or not view.mask.any():
            return None
        ws = self.policy.workspace
        anchor, centre = grasp_point(view.mask, ws), ws.mask_xy(self._region).mean(axis=0)
        hand = np.array([grasp.x, grasp.y])

        def reaches(grasp_yaw: float, release_yaw: float) -> int:
            if not self.arm.reaches_grasp(grasp.x, grasp.y, grasp_yaw, grasp.z):
                return 0
            x, y = carry(hand, anchor, centre, release_yaw - grasp_yaw)
            return 1 + int(self.arm.reaches_place(x, y, release_yaw, grasp.z))

        return reaches

    def _reachable(self, d, grasp: Action) -> bool:
        """Whether the arm reaches place decision ``d`` (always, without an arm model)."""
        return self.arm is None or d.to == "bin" or self.arm.reaches_place(d.x, d.y, d.yaw, grasp.z, d.lift)

    def _bring_back(self, obs: Observation, view: TargetView, grasp: Action) -> Action:
        """The free spot on the workspace, off every goal, nearest to where the stray lay."""
        grid, home = self._stray
        _, goal_height, goal_unseen = self._goal_view(obs)
        anchor = grasp_point(view.mask, grid) if view.mask.any() else None
        d = self.policy.decide_buffer(
            view,
            (grasp.x, grasp.y),
            normalize_grasp_yaw(grasp.yaw),
            home,
            goal_height,
            anchor,
            self._failed_buffers,
            view_grid=grid,
            goal_unseen=goal_unseen,
            fingertip_z=release_fingertip_z(grasp.z),
        )
        self.last = d.to_dict()
        if d.to == "bin":
            return Action("place_in_bin", info={"why": "no free spot to bring a stray back to"})
        return Action("place", d.x, d.y, d.yaw, z=d.lift, info={"to": "back", "turn": 0.0})

    def _put_back(self, grasp: Action, why: str, goal_taken: bool = False) -> Action:
        """A target with nowhere to go is set down where it was picked up, once: the lift has
        just freed that spot and the arm reached it. Binned, it would be lost for good."""
        if not self._matched or self._put_back_tried:
            return Action("place_in_bin", info={"why": why})
        self._put_back_tried = True
        self.last = {"to": "back", "x": grasp.x, "y": grasp.y}
        info = {"to": "back", "why": why, "goal_taken": goal_taken}
        return Action("place", grasp.x, grasp.y, normalize_grasp_yaw(grasp.yaw), info=info)

    def _goal_view(self, obs: Observation):
        """(colour, height, unseen) of the goal image on the heightmap grid; ``unseen``: the
        cells it does not see (behind the goal objects), None unless ``buffers_in_view``."""
        if self._goal is None or self._goal[0] is not obs.goal_depth:
            color, height = project_heightmap(
                obs.goal_rgb,
                obs.goal_depth,
                obs.intrinsics,
                obs.extrinsics,
                self.policy.workspace,
                unseen_height=np.nan,
            )
            unseen = np.isnan(height)
            self._goal = (
                obs.goal_depth,
                color,
                np.where(unseen, np.float32(0.0), height),
                unseen if self.buffers_in_view else None,
            )
        return self._goal[1:]

    def _from_last_buffer(self, centre) -> bool:
        """Whether this object (its ``centre``, world x, y) was picked up where the last buffer
        move left one: buffering it again would loop, so it goes to the best free pose near
        its goal instead."""
        b = self._last_buffer
        return b is not None and centre is not None and math.dist(centre, b) < BUFFER_LOOP_RADIUS

    def _table_after_lift(self, obs: Observation) -> tuple[np.ndarray, np.ndarray]:
        """(gone, seen): heightmap cells the grasp emptied, and the cells that can tell (one
        projection, ~35 ms). The hand holds the object over the grasp point now, and the arm
        hides cells from the camera: neither tells anything (the arm hid a screwdriver 30 cm
        from the grasp). Nor does a cell that stood no higher than ``LIFTED_DROP_M`` before:
        it cannot be emptied. An instance's mask reaches onto the table around it, and those
        cells made a lying soup can that came up whole read as 72 % emptied, not lifted, and
        the piece of it that was grasped went to the bin (rot-sel episode 87)."""
        view, _ = self._grasp
        ws = self.policy.workspace
        _, now = project_heightmap(obs.rgb, obs.depth, obs.intrinsics, obs.extrinsics, ws, unseen_height=np.nan)
        seen = np.isfinite(now) & (now < view.height + HAND_ABOVE_M) & (view.height > LIFTED_DROP_M)
        return view.height - now > LIFTED_DROP_M, seen

    def _adopt_lifted(self, obs: Observation) -> None:
        """For an unpaired object, compare the table before and after the grasp: if a paired
        instance came up with it, the segmentation had cut one object in two and the held
        object is that target (a screwdriver's handle cut off its shaft went to the bin), and
        both pieces make its template."""
        self._lift_checked = True
        view, grasp = self._grasp
        ws = self.policy.workspace
        gone, seen = self._table_after_lift(obs)
        lifted = self._note_lifted(obs, gone, seen)
        for j in lifted:
            region = self.masks.goal_region(obs, j, ws)
            if region is None:
                continue
            mask = view.mask | self.masks.view(obs, j, ws).mask
            if self._too_unlike_goal(obs, view.height, mask, region):
                self.last_unadopted.append(j)
                continue
            self._region, self._matched, self._maybe = region, True, False
            self._turn_prior = self.masks.goal_turn(obs, j)
            self._grasp = (TargetView(view.color, view.height, mask), grasp)
            return
        if not self._maybe:  # the bin cannot be undone: a buffer on weaker evidence
            suspects = self.masks.lifted_with(
                obs, self._obj, gone, seen, LIFTED_SHARE, (grasp.x, grasp.y), judge_cells=SUSPECT_JUDGE_CELLS
            )
            self._maybe = any(self.masks.goal_region(obs, j, ws) is not None for j in suspects)

    def _claim_goal(self, obs: Observation) -> bool:
        """Whether the held object, unpaired, took a goal it looks more like than what holds it
        (``MaskSource.claim_goal``): the bin cannot be undone."""
        region = self.masks.claim_goal(obs, self._obj, self.policy.workspace)
        if region is None or not region.any():
            return False
        self._region, self._matched = region, True
        self._turn_prior = self.masks.goal_turn(obs, self._obj)
        self.last_claimed = True
        return True

    def _too_unlike_goal(self, obs: Observation, height: np.ndarray, mask: np.ndarray, region: np.ndarray) -> bool:
        """Whether the held object with a lifted piece (``mask`` on the grasp-time ``height``)
        differs in volume from the piece's goal object (``region``) by more than
        ``MaskSource.adopt_volume_ratio`` times; a smaller volume is no fault (pieces)."""
        ratio = self.masks.adopt_volume_ratio()
        if ratio is None:
            return False
        _, goal_height, _ = self._goal_view(obs)
        m = volume_mismatch(volume_under(height, mask), volume_under(goal_height, region), piece_may_hold_less=True)
        return m is not None and m > math.log(ratio)

    def _note_lifted(self, obs: Observation, gone: np.ndarray, seen: np.ndarray) -> list:
        """The other instances that came up with the grasped one (``lifted_with``), and their
        cells: none of them stands on the table now, so none takes the held object's goal (a
        piece of the held object lying on its goal would send it to a buffer)."""
        _, grasp = self._grasp
        lifted = self.masks.lifted_with(obs, self._obj, gone, seen, LIFTED_SHARE, (grasp.x, grasp.y))
        self.last_lifted = lifted
        if lifted:
            ws = self.policy.workspace
            self._lifted_cells = np.any([self.masks.view(obs, j, ws).mask for j in lifted], axis=0)
        return lifted

    def _same_goal(self, obs: Observation, j) -> bool:
        """Whether instance ``j`` is paired with the goal the held object is paired with: lifted
        with it, it is a piece of it the segmenter cut off. A spoon cut in two was placed by the
        piece it was grasped by, and the rest of it reached over the bin wall and fell in
        (rot-swap episode 84, session 33)."""
        region = self.masks.goal_region(obs, j, self.policy.workspace)
        if region is None or self._region is None:
            return False
        return bool((region & self._region).sum() >= SAME_GOAL_SHARE * max(int(region.sum()), 1))

    def _drop_left_behind(self, obs: Observation) -> None:
        """For a paired object, instances paired with its goal that came up with it are pieces of
        it, and join its template (``_same_goal``). The part of its instance that stayed on the table is another
        object the segmentation merged with it: the template and its centre are the part that
        came up, and it goes to a buffer, to be paired on its own at the next look. A soup can
        merged with the Rubik's cube beside it was matched as the pair, centred 4 cm off the
        can, and set down 7 cm off its goal, off the workspace; the cube then took the can's
        goal and the can went to the bin (rot-sel episode 57). The pairing was the merged
        instance's: a spoon and the cube beside it were paired with the spoon's goal, the
        grasp took the cube, and set on the spoon's goal it knocked the can over (rot 79)."""
        self._lift_checked = True
        view, grasp = self._grasp
        gone, seen = self._table_after_lift(obs)
        lifted = self._note_lifted(obs, gone, seen)
        pieces = [j for j in lifted if self._same_goal(obs, j)]
        if pieces:
            ws = self.policy.workspace
            mask = view.mask | np.any([self.masks.view(obs, j, ws).mask for j in pieces], axis=0)
            view = TargetView(view.color, view.height, mask)
            self._grasp = (view, grasp)
        stayed = view.mask & seen & ~gone & (view.height > OCCUPIED_HEIGHT)
        total = int(view.mask.sum())
        if stayed.sum() < max(LEFT_MIN_CELLS, LEFT_MIN_SHARE * total) or (view.mask & gone).sum() < LEFT_MIN_CELLS:
            return
        held = view.mask & ~binary_dilation(stayed, iterations=LEFT_GROW_CELLS)
        self.last_left_behind = total - int(held.sum())
        self._grasp = (TargetView(view.color, view.height, held), grasp)
        self._region, self._matched, self._turn_prior, self._maybe = None, False, None, True

    def plan(self, obs: Observation) -> Action:
        if self._grasp is None or obs.rgb is None:
            return Action("place_in_bin", info={"why": "no grasp view"})
        if not self._lift_checked and self.use_matching:
            if self._matched:
                self._drop_left_behind(obs)
            else:
                self._adopt_lifted(obs)
        view, grasp = self._grasp
        if self._stray is None and not self._matched and not self._maybe and not self._claim_goal(obs):
            return Action("place_in_bin", info={"why": "matched to no goal object"})
        if self._tries and obs.last_outcome == "ik_failed" and self.last.get("to") == "buffer":
            self._failed_buffers.append((self.last["x"], self.last["y"]))  # the arm could not reach it
        self._tries += 1
        if self._tries > 3:  # three places could not be executed: give up on this object
            return self._put_back(grasp, "place failed three times")
        if self._stray is not None:
            return self._bring_back(obs, view, grasp)
        # The wrist yaw the grasp primitive really turned to (it folds yaws outside the window).
        grasp_yaw = normalize_grasp_yaw(grasp.yaw)
        goal_color, goal_height, goal_unseen = self._goal_view(obs)
        # What stands on the table now: the grasp-time view without the grasped object, what
        # came up with it and their rims (``HELD_RIM_CELLS``). The live
        # view shows the hand and the held object over the grasp point, on what may be its goal.
        held = view.mask if self._lifted_cells is None else view.mask | self._lifted_cells
        rim = binary_dilation(held, np.ones((3, 3), bool), iterations=HELD_RIM_CELLS)
        now_height = np.where(rim, 0.0, view.height)
        # The template is centred on the object, as in training, wherever it was grasped.
        anchor = grasp_point(view.mask, self.policy.workspace) if view.mask.any() else None
        avoid = self._failed_buffers
        # ``PlacePolicy.decide`` buffers (or, with no free buffer, bins) a matched object only
        # when its goal is taken; the sequencer hears it (``Action.info["goal_taken"]``).
        goal_taken = False

        def buffer():  # the place off every goal, as the unpaired object and the last try take it
            out_of_reach = list(avoid)
            for _ in range(REACH_TRIES):
                d = self.policy.decide_buffer(
                    view,
                    (grasp.x, grasp.y),
                    grasp_yaw,
                    now_height,
                    goal_height,
                    anchor,
                    out_of_reach,
                    goal_unseen=goal_unseen,
                    fingertip_z=release_fingertip_z(grasp.z),
                )
                if self._reachable(d, grasp):
                    break
                out_of_reach.append((d.x, d.y))
            return d

        def goal(turns_out_of_reach):
            return self.policy.decide(
                goal_color,
                goal_height,
                view.color,
                view.height,
                view.mask,
                (grasp.x, grasp.y),
                grasp_yaw,
                now_height,
                goal_region=self._region,
                allow_buffer=not self._from_last_buffer(anchor),
                fingertip_z=release_fingertip_z(grasp.z),
                anchor_xy=anchor,
                turn_prior=self._turn_prior,
                avoid_turns=self._failed_turns + turns_out_of_reach,
                avoid_buffers=avoid,
                goal_unseen=goal_unseen,
            )

        if not self._matched:  # a buffer until the end, when it may pair with the unfilled goal
            d = buffer()
        else:
            d, out_of_reach = goal([]), []
            reached = self._reachable(d, grasp)
            while d.to == "goal" and not reached and len(out_of_reach) < REACH_TRIES:
                out_of_reach.append(d.turn)  # the next best turn, as after a place that failed
                d = goal(out_of_reach)
                reached = self._reachable(d, grasp)
            goal_taken = d.to != "goal"
            # Out of reach (at every turn the arm model tried), or the goal failed twice: a buffer.
            if not reached or (d.to == "goal" and self._tries == 3):
                d = buffer()
            if d.to == "goal":  # should this one fail too (out of reach), the next try turns otherwise
                self._failed_turns.append(d.turn)
        self.last = d.to_dict()
        if d.to == "buffer":  # the hand keeps the grasp's offset from the centre (the anchor)
            self._last_buffer = (d.x, d.y) if anchor is None else (d.x - grasp.x + anchor[0], d.y - grasp.y + anchor[1])
        why = {} if self._matched else {"why": "unpaired while a goal is unfilled"}
        if self.last_claimed:
            why["claimed"] = True
        if d.to == "bin" and self._matched:  # a target with no free buffer
            return self._put_back(grasp, "no free buffer", goal_taken)
        if d.to == "bin":
            return Action("place_in_bin", info={"score": d.score, "none_logit": d.none_logit, **why})
        info = {"to": d.to, "turn": d.turn, "score": d.score, "goal_taken": goal_taken, **why}
        return Action("place", d.x, d.y, d.yaw, z=d.lift, info=info)
