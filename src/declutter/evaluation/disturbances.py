"""Which primitive undid what, for failure analysis: per episode and primitive, the goals it
left unfilled, the objects it tipped over and those it sent beyond the arm's reach, and the
primitives' outcomes.

The census of where failed episodes ended (``failures.py``) says what went wrong, not when:
a target in the bin may have been knocked onto its side by a neighbour's grasp, a carried
spoon that slipped out of the hand, or a push. Traced, rot-clutter-sel episode 30 (session
46) lost its soup can so: placed on its goal, it was hit by a spoon dropped on the way to the
bin, lay on its side, was no longer recognised and went to the bin. Read from the
simulator after each primitive, for the record only: the agent never sees it.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull, Delaunay, QhullError

from declutter.agents.base import PRIMITIVES as AGENT_PRIMITIVES
from declutter.evaluation.failures import HAND_HEIGHT_M
from declutter.perception.inputs import within_stray_reach
from declutter.simulation.objects import ObjectModel
from declutter.simulation.world import World
from declutter.tasks.metrics import COMPLETION_RADIUS, TIPPED_DEG, goal_fillers
from declutter.tasks.scene import Episode

# An object whose extents differ by less than this ratio (a ball, a plum, a cube) looks the
# same on any face: its tilt is no harm and is not counted.
COMPACT_RATIO = 1.25
# ``binned`` is no harm: objects newly in the bin, so that a ``place_in_bin`` reported "ok"
# whose object fell on the way (onto the table, perhaps onto a placed target) shows.
EVENTS = ("unfilled", "tipped", "out_of_reach", "lost", "binned")
HARMS = EVENTS[:-1]
PRIMITIVES = tuple(p for p in AGENT_PRIMITIVES if p != "done")
# m: the object whose collision surface comes this near a grasp or push point (in the table's
# plane) is the primitive's own, the nearest such one if several: by its surface, not its
# centre, as a grasp at a long screwdriver's end lies far from its centre.
OWN_RADIUS = 0.02


@dataclass(frozen=True)
class SceneState:
    """What ``Disturbances`` compares before and after a primitive."""

    filled: dict[int, int]  # goal owner -> what fills its goal within the completion radius
    in_hand: frozenset[int]
    tipped: frozenset[int]
    out_of_reach: frozenset[int]
    lost: frozenset[int]
    in_bin: frozenset[int]


def scene_state(world: World, ep: Episode) -> SceneState:
    """The goals filled and the objects tipped, beyond reach or off the table, leaving out what
    hangs in the hand (it left its place on purpose) and what is in the bin."""
    height = {b: float(world.pose(b)[0][2]) for b in ep.bodies}
    in_bin = {b for b in ep.bodies if world.in_bin(b)}
    in_hand = {b for b in ep.bodies if height[b] > HAND_HEIGHT_M and b not in in_bin}
    on_table = {b for b in ep.bodies if b not in in_hand and b not in in_bin}
    filled = {}
    for owner, body in goal_fillers(world, ep).items():
        pose, goal = world.planar_pose(body), ep.goal_poses[owner]
        if body in on_table and math.hypot(pose.x - goal.x, pose.y - goal.y) < COMPLETION_RADIUS:
            filled[owner] = body
    tipped, beyond, lost = set(), set(), set()
    for b in on_table:
        size = sorted(ep.model_of(b).size)
        if size[2] > COMPACT_RATIO * size[0] and world.tilt_deg(b) > TIPPED_DEG:
            tipped.add(b)
        if world.lost(b):
            lost.add(b)
        elif not world.in_workspace(b):
            x, y = world.pose(b)[0][:2]
            if not within_stray_reach(float(x), float(y)):
                beyond.add(b)
    return SceneState(
        filled, frozenset(in_hand), frozenset(tipped), frozenset(beyond), frozenset(lost), frozenset(in_bin)
    )


@lru_cache(maxsize=256)
def _reach(model: ObjectModel) -> float:
    """The farthest the object's collision surface lies from its origin (m): a screwdriver's
    tip 16 cm, more than half its bounding box's diagonal (11 cm)."""
    return float(np.linalg.norm(model.collision_points(), axis=1).max())


def _plane_distance(points: np.ndarray, xy) -> float:
    """Distance (m) in the table's plane from ``xy`` to the footprint of ``points`` (the convex
    hull of their shadow): 0 inside it, else to the nearest point (close enough for 2 cm)."""
    d = float(np.hypot(*(points - np.asarray(xy)).T).min())
    if d > 0.1 or len(points) < 4:
        return d
    try:
        hull = points[ConvexHull(points).vertices]
        inside = Delaunay(hull).find_simplex(np.asarray(xy, dtype=float)[None])[0] >= 0
    except QhullError:  # the points lie on a line
        return d
    return 0.0 if inside else d


@dataclass
class Disturbances:
    """Counts by event and primitive, and each primitive's outcomes (``PrimitiveResult.reason``).

    ``before`` then ``after`` around every executed primitive; ``to_dict`` for the record."""

    events: dict[str, Counter] = field(default_factory=lambda: {e: Counter() for e in EVENTS})
    outcomes: dict[str, Counter] = field(default_factory=dict)
    # One entry per harm (not ``binned``): the index of the executed primitive in the episode,
    # the primitive, its outcome, the event, the object and whether it was the primitive's own
    # (held, or the one whose footprint a grasp or push point lands on). An object newly in the
    # bin that leaves its model fewer copies out of it than goals is logged too (event
    # ``target_binned``, with the agent's ``why`` for the primitive), though not counted in
    # ``events``: what sent targets there, a bin drop the agent chose or one that hit a target
    # on the way.
    log: list[dict] = field(default_factory=list)
    _last: SceneState | None = None
    _own: int | None = None
    _calls: int = 0
    # Bodies tipped / beyond reach / lost when last seen out of the hand: an object lying on
    # its side when picked up and set down so is no harm of the place.
    _marked: dict[str, set] = field(default_factory=lambda: {e: set() for e in ("tipped", "out_of_reach", "lost")})

    def _remember(self, state: SceneState, ep: Episode) -> None:
        seen = set(ep.bodies) - state.in_hand
        for e, marked in self._marked.items():
            marked.difference_update(seen)
            marked.update(getattr(state, e))

    def before(self, world: World, ep: Episode, xy: tuple[float, float] | None = None) -> None:
        """``xy``: where a grasp or push acts; the object whose surface comes nearest to it
        (within ``OWN_RADIUS``) is its own. What is in the hand is a place's own."""
        self._last = scene_state(world, ep)
        self._remember(self._last, ep)
        self._own = next(iter(self._last.in_hand), None)
        if xy is not None:
            # Only objects whose surface, lying any way, could reach that far from their origin
            # are measured (0.3 s a call for the 20 of a cluttered scene otherwise).
            near = [
                (_plane_distance(world.surface_points(b)[:, :2], xy), b)
                for b in ep.bodies
                if b not in self._last.in_hand
                and b not in self._last.in_bin
                and math.dist(world.pose(b)[0][:2], xy) <= _reach(ep.model_of(b)) + OWN_RADIUS
            ]
            d, b = min(near, default=(math.inf, None))
            self._own = b if d < OWN_RADIUS else None

    def after(self, world: World, ep: Episode, primitive: str, reason: str, why: str | None = None) -> None:
        """``why``: the agent's reason for the primitive (``Action.info["why"]``), if it gave one."""
        if self._last is None:
            raise RuntimeError("Disturbances.after() without before()")
        now, was = scene_state(world, ep), self._last
        # A placed object picked up again left its goal on purpose.
        harmed = {"unfilled": {b for o, b in was.filled.items() if o not in now.filled and b not in now.in_hand}}
        harmed.update({e: getattr(now, e) - marked for e, marked in self._marked.items()})
        newly_binned = now.in_bin - was.in_bin

        def entry(event: str, b: int) -> dict:
            head = {"action": self._calls, "primitive": primitive, "reason": reason, "event": event}
            return {**head, "object": ep.model_of(b).name, "own": b == self._own}

        for e, bodies in harmed.items():
            self.events[e][primitive] += len(bodies)
            self.log.extend(entry(e, b) for b in sorted(bodies))
        self.log.extend(
            {**entry("target_binned", b), "why": why}
            for b in sorted(newly_binned)
            if self._short_of_copies(ep, b, now.in_bin)
        )
        self._remember(now, ep)
        self._calls += 1
        self.events["binned"][primitive] += len(newly_binned)
        self.outcomes.setdefault(primitive, Counter())[reason] += 1
        self._last = None

    @staticmethod
    def _short_of_copies(ep: Episode, body: int, in_bin: frozenset[int]) -> bool:
        """Whether, with ``body`` in the bin, fewer copies of its model are left out of it than
        the model has goals: copies are interchangeable, so a target's copy (a non-target)
        binned while the target itself can fill the goal is no loss."""
        name = ep.model_of(body).name
        goals = sum(ep.model_of(t).name == name for t in ep.goal_poses)
        left = sum(ep.model_of(b).name == name and b not in in_bin for b in ep.bodies)
        return goals > 0 and left < goals

    def to_dict(self) -> dict:
        return {
            "disturbances": {e: dict(sorted(c.items())) for e, c in self.events.items()},
            "outcomes": {p: dict(sorted(c.items())) for p, c in sorted(self.outcomes.items())},
            "disturbance_log": list(self.log),
            # What the log lists. Records before session 48 have no ``target_binned``; those of
            # 405dfe6-14e55e4 have it for any target body binned, copies left or not, and no key.
            "logged_events": [*HARMS, "target_binned"],
        }


def disturbance_markdown(rows: list[tuple[str, list[dict]]]) -> str:
    """The table ``declutter report`` adds to ``failures.md``: one line per (setting, records),
    each harm (``HARMS``) summed by primitive over the episodes that recorded it (session 47
    on), all of them and the failed ones."""
    head = " / ".join(PRIMITIVES)
    out = [
        f"What each primitive undid ({head}; `disturbances` of the records that have it): goals "
        "filled before it and not after (what was picked up again not counted), objects it tipped "
        "over (not balls, plums or cubes), objects it sent beyond the arm's reach or off the table.",
        "",
        "| setting | episodes recorded (failed) | "
        + " | ".join(f"{e.replace('_', ' ')}: all (failed)" for e in HARMS)
        + " |",
        "|---|---|" + "---|" * len(HARMS),
    ]
    for name, records in rows:
        have = [r for r in records if "disturbances" in r]
        if not have:
            continue
        failed = [r for r in have if not r.get("completed")]
        cells = []
        for e in HARMS:
            sums = [
                [sum(r["disturbances"].get(e, {}).get(p, 0) for r in rs) for p in PRIMITIVES] for rs in (have, failed)
            ]
            cells.append(" / ".join(f"{a} ({b})" for a, b in zip(*sums)))
        out.append(f"| {name} | {len(have)} ({len(failed)}) | " + " | ".join(cells) + " |")
    table = "\n".join(out) + "\n" if len(out) > 4 else ""
    return table + _target_bin_markdown(rows)


def _target_bin_markdown(rows: list[tuple[str, list[dict]]]) -> str:
    """Targets newly in the bin, by the primitive that put them there, whether they were its
    own (held) and the agent's reason, over the records whose log lists them (session 48 on)."""
    lines = []
    for name, records in rows:
        have = [r for r in records if "target_binned" in r.get("logged_events", ())]
        if not have:
            continue
        counts = Counter()
        for r in have:
            for e in r["disturbance_log"]:
                if e["event"] == "target_binned":
                    who = "held" if e["own"] else "another's"
                    counts[(e["primitive"], who, e.get("why") or "-")] += 1
        failed = sum(not r.get("completed") for r in have)
        for (primitive, who, why), n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])):
            lines.append(f"| {name} | {len(have)} ({failed}) | {primitive} | {who} | {why} | {n} |")
    if not lines:
        return ""
    head = [
        "",
        "Targets sent to the bin (`disturbance_log` events `target_binned`): by the primitive, "
        "whether the target was the one in the hand, and the reason the agent gave.",
        "",
        "| setting | episodes recorded (failed) | primitive | target | agent's reason | targets |",
        "|---|---|---|---|---|---|",
    ]
    return "\n".join(head + lines) + "\n"
