"""Drop test objects into the side bin one after another, as a cluttered episode does, and
count how many stay in: the measurement behind ``Primitives.place_in_bin``'s drop spots
(README, "Robot model").

Each trial puts one object at a time alone on the table, grasps it with the scripted
(oracle) grasp, and puts it in the bin; at the end it counts the objects in the bin and where
the others went. A rot-clutter-sel episode puts up to 15 objects in the bin.

    python tools/bin_fill_trials.py --trials 6 --objects-per-trial 15
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math

import numpy as np

from declutter.agents.oracle.grasp_planner import plan_grasps
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import BinConfig, World, WorldConfig


def one_trial(world: World, pool, n: int, rng: np.random.Generator) -> dict:
    world.reset_scene()
    prim = Primitives(world)
    binned: list[tuple[int, str]] = []
    not_held = 0
    for _ in range(n):
        model = pool[int(rng.integers(len(pool)))]
        x, y, yaw = rng.uniform(0.45, 0.55), rng.uniform(-0.05, 0.05), rng.uniform(0, 2 * math.pi)
        body = world.add_object(model, float(x), float(y), float(yaw))
        world.settle()
        pts = world.surface_points(body)
        centre = np.array(world.pose(body)[0][:2])
        held = False
        for g in plan_grasps(pts, np.zeros((0, 3)), centre)[:3]:
            if prim.grasp(g.x, g.y, g.yaw, g.z).success:
                held = True
                break
        if not held:
            not_held += 1
            world.remove_object(body)
            continue
        prim.place_in_bin()
        binned.append((body, model.name))
    world.settle()
    out = collections.Counter()
    escaped = []
    for body, name in binned:
        if world.in_bin(body):
            out["in bin"] += 1
        else:
            pos = world.pose(body)[0]
            out["lost" if world.lost(body) else "out"] += 1
            escaped.append({"object": name, "at": [round(float(v), 3) for v in pos]})
    return {"binned": len(binned), "not_held": not_held, **out, "escaped": escaped}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--objects-per-trial", type=int, default=15)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", default="test")
    ap.add_argument("--bin-size", type=float, nargs=2, help="inner size (x, y) in metres; default BinConfig's")
    ap.add_argument("--bin-wall", type=float, help="wall height in metres; default BinConfig's")
    args = ap.parse_args()
    pool = resolve_objects(args.objects)
    bin_cfg = BinConfig()
    if args.bin_size:
        bin_cfg = dataclasses.replace(bin_cfg, inner_size=tuple(args.bin_size))
    if args.bin_wall:
        bin_cfg = dataclasses.replace(bin_cfg, wall_height=args.bin_wall)
    print(json.dumps({"bin": dataclasses.asdict(bin_cfg)}))
    world = World(WorldConfig(bin=bin_cfg))
    total = collections.Counter()
    for t in range(args.trials):
        r = one_trial(world, pool, args.objects_per_trial, np.random.default_rng([args.seed, t]))
        print(json.dumps({"trial": t, **r}), flush=True)
        total.update({k: v for k, v in r.items() if isinstance(v, int)})
    print(json.dumps({"total": dict(total)}))
    world.close()


if __name__ == "__main__":
    main()
