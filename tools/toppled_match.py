"""How much the learned matcher thinks a toppled object looks like its standing goal, beside
other objects: the measurement behind the soup can that went to the bin in most failed
rot-clutter-sel episodes (README, "Learned agent figures", session 20).

The goal image shows the object standing and a foam brick; the current image shows the object
lying on its side among four other test objects. Prints the similarity (MatchNet descriptor
plus template score) of every goal instance to every current one, and the pairing.

    python tools/toppled_match.py [--object 005_tomato_soup_can]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from declutter.agents.base import Observation
from declutter.perception.matching.matcher import LearnedMatcher
from declutter.perception.registry import make_segmenter
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World

OTHERS = {"018_plum": (0.55, 0.10), "043_phillips_screwdriver": (0.65, -0.05), "061_foam_brick": (0.35, 0.15)}


def owner(image, labels: np.ndarray, i: int, names: dict[int, str]) -> str:
    bodies, counts = np.unique(image.segmentation[labels == i], return_counts=True)
    body = int(bodies[counts.argmax()])
    return names.get(body, f"body {body}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", default="005_tomato_soup_can")
    args = ap.parse_args()
    pool = {m.name: m for m in resolve_objects("test")}
    if args.object not in pool:
        raise SystemExit(f"no object {args.object!r} in the test set")
    world = World()
    goal_names = {
        world.add_object(pool[args.object], 0.40, 0.10, 0.0): f"{args.object} (standing)",
        world.add_object(pool["061_foam_brick"], 0.60, -0.10, 0.5): "061_foam_brick",
    }
    world.settle()
    goal = world.render()
    world.reset_scene()
    lying = world.add_object(pool[args.object], 0.40, -0.10, 0.3)
    pos, _ = world.pose(lying)
    quat = world.p.getQuaternionFromEuler([math.pi / 2, 0.0, 0.4])
    world.p.resetBasePositionAndOrientation(lying, [pos[0], pos[1], 0.05], quat)
    names = {lying: f"{args.object} (lying)"}
    for name, (x, y) in OTHERS.items():
        if name != args.object:
            names[world.add_object(pool[name], x, y, 0.3)] = name
    world.settle()
    print(f"tilt of the lying object: {world.tilt_deg(lying):.0f} degrees")
    now = world.render()
    obs = Observation(now.rgb, now.depth, goal.rgb, goal.depth, now.intrinsics, now.extrinsics, holding=False)
    segmenter = make_segmenter("learned")
    current, goal_labels = segmenter.segment_current(obs), segmenter.segment_goal(obs)
    matcher = LearnedMatcher()
    pairing = matcher.match(obs, current, goal_labels)
    last = matcher.last
    cur_names = [owner(now, current, i, names) for i in last["ids"]]
    for r, g in enumerate(last["goal_ids"]):
        print(f"goal {owner(goal, goal_labels, g, goal_names)}:")
        for k, i in enumerate(last["ids"]):
            print(f"    {cur_names[k]:<36} {last['similarity'][r, k]:6.2f}  {'<- paired' if pairing[i] == g else ''}")
    world.close()


if __name__ == "__main__":
    main()
