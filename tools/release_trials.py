"""Grasp one test object alone on the table with the learned grasper, place it, and count how
the places end (ok / stuck / dropped, and after a stuck release gripped again, how the next
places end): the measurement behind ``Primitives._lift_free`` and ``_grip_again`` (README,
"Robot model").

    python tools/release_trials.py --object 061_foam_brick --trials 30 [--widths]

``--widths`` also prints each trial's width of the object across the closing axis, as the
grasper's ``WIDE_TARGET`` check measures it from the mask, with how that trial ended.
"""

from __future__ import annotations

import argparse
import collections
import math

import numpy as np

from declutter.agents.graspers.learned import DEFAULT_WEIGHTS
from declutter.policies.push_grasp.policy import PushGraspPolicy, strip_width
from declutter.simulation.heightmap import project_heightmap, project_label_map
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import World


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--object", required=True)
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--objects", default="test")
    ap.add_argument("--widths", action="store_true", help="print each trial's width across the fingers")
    args = ap.parse_args()
    models = [m for m in resolve_objects(args.objects) if m.name == args.object]
    if not models:
        raise SystemExit(f"no object {args.object!r} in the {args.objects} set")
    policy = PushGraspPolicy.from_pretrained(DEFAULT_WEIGHTS)
    world = World()
    ws = world.cfg.workspace
    rng = np.random.default_rng(args.seed)
    ends = collections.Counter()
    for _ in range(args.trials):
        world.reset_scene()
        x, y, yaw = rng.uniform(0.4, 0.6), rng.uniform(-0.1, 0.1), rng.uniform(0, 2 * math.pi)
        body = world.add_object(models[0], float(x), float(y), float(yaw))
        world.settle()
        img = world.render()
        color, height = project_heightmap(img.rgb, img.depth, img.intrinsics, img.extrinsics, ws)
        own = (img.segmentation == body).astype(np.int32) - 1
        mask = project_label_map(own, img.depth, img.intrinsics, img.extrinsics, ws) == 0
        d = policy.decide(color, height, mask, keep_clear=True, centre=True)
        width = strip_width(ws.mask_xy(mask), d.x, d.y, d.yaw)
        prim = Primitives(world)
        grasp = prim.grasp(d.x, d.y, d.yaw, d.z)
        if not grasp.success:
            ends["not held"] += 1
            if args.widths:
                print(f"width {width * 100:.1f} cm: not held")
            continue
        # A stuck release grips the object again (``Primitives._grip_again``): place it again,
        # a little further on and turned, until it is let go of.
        path = []
        for k in range(4):
            path.append(prim.place(0.45 + 0.05 * k, 0.1, d.yaw % math.pi + k * math.pi / 4).reason)
            if not prim.holding():
                break
            path[-1] += " (gripped again)"
        ends[" > ".join(path)] += 1
        if args.widths:
            print(f"width {width * 100:.1f} cm: {' > '.join(path)}")
    print(args.object, dict(ends))
    world.close()


if __name__ == "__main__":
    main()
