"""How an off-centre or deeper top-down grasp tilts an object in the hand, and whether the place
that follows tips it over: one object alone on the table, grasped and placed again and again.

For failure analysis (a standing soup can tipped over in most failed clutter episodes): the
simulator's poses are read for the figures only. Grasps use the agent's height rule
(``grasp_height_for_top``), ``--deeper`` metres lower; the grasp point is ``--offset`` metres
from the object's centre in a random direction; the place goes to a random free spot and turn.

    python tools/tilt_in_hand.py --object 005_tomato_soup_can --offsets 0 0.015 0.025 \
        --deeper 0 0.02 --trials 12 [--centring none|along] --out runs/tilt-in-hand.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path

import numpy as np

from declutter.evaluation.runner import atomic_write
from declutter.policies.push_grasp.policy import centred_grasp
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives, grasp_height_for_top
from declutter.simulation.world import World

TIPPED_DEG = 30.0  # an object this far off its resting tilt lies otherwise than it stood


def centre_from_image(world: World, x: float, y: float, yaw: float) -> tuple[float, float]:
    """The agent's grasp centring (``centred_grasp``) on what the camera shows: the cells of the
    rendered heightmap more than 1 cm above the table (the object is alone)."""
    ws = world.cfg.workspace
    _, height = world.heightmap(world.render())
    return centred_grasp(ws.mask_xy(height > 0.01), x, y, yaw)


def trial(world: World, model, rng: np.random.Generator, offset: float, deeper: float, centring: str) -> dict:
    world.reset_scene()
    x0, y0 = rng.uniform(0.35, 0.65), rng.uniform(-0.15, 0.15)
    body = world.add_object(model, x0, y0, rng.uniform(0, 2 * math.pi))
    world.settle()
    rest_tilt = world.tilt_deg(body)
    prim = Primitives(world)
    top = float(world.surface_points(body)[:, 2].max())
    centre = world.pose(body)[0]
    a, yaw = rng.uniform(0, 2 * math.pi), rng.uniform(0, math.pi)
    gx, gy = centre[0] + offset * math.cos(a), centre[1] + offset * math.sin(a)
    if centring == "along":
        gx, gy = centre_from_image(world, gx, gy, yaw)
    grasp = prim.grasp(gx, gy, yaw, grasp_height_for_top(top) - deeper)
    out = {"grasp": grasp.reason, "rest_tilt_deg": rest_tilt}
    if not grasp.success:
        out["tilt_after_miss_deg"] = world.tilt_deg(body)
        return out
    out["in_hand_tilt_deg"] = abs(world.tilt_deg(body) - rest_tilt)
    place = prim.place(rng.uniform(0.35, 0.65), rng.uniform(-0.15, 0.15), yaw + rng.uniform(-1.5, 1.5))
    world.settle()
    out.update(place=place.reason, final_tilt_deg=world.tilt_deg(body))
    out["tipped"] = bool(place.success and abs(out["final_tilt_deg"] - rest_tilt) > TIPPED_DEG)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="005_tomato_soup_can")
    ap.add_argument("--objects", default="test", help="object set or folder the object is taken from")
    ap.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.015, 0.025])
    ap.add_argument("--deeper", type=float, nargs="+", default=[0.0, 0.02])
    ap.add_argument("--trials", type=int, default=12)
    ap.add_argument(
        "--centring",
        choices=("none", "along"),
        default="none",
        help="along: slide the grasp along its closing axis to the middle of the object, as the learned grasper does",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="JSON file for the figures")
    args = ap.parse_args()
    models = {m.name: m for m in resolve_objects(args.objects)}
    if args.object not in models:
        raise SystemExit(f"no object {args.object!r} in {args.objects!r}; there are {sorted(models)}")
    world = World()
    rows = []
    for k, (deeper, offset) in enumerate(itertools.product(args.deeper, args.offsets)):
        rng = np.random.default_rng([args.seed, k])
        trials = [trial(world, models[args.object], rng, offset, deeper, args.centring) for _ in range(args.trials)]
        held = [t for t in trials if t["grasp"] == "ok"]
        placed = [t for t in held if t.get("place") == "ok"]
        row = {
            "offset_m": offset,
            "deeper_m": deeper,
            "centring": args.centring,
            "trials": len(trials),
            "grasped": len(held),
            "placed": len(placed),
            "tipped_after_place": sum(t["tipped"] for t in placed),
            "tipped_by_missed_grasp": sum(
                abs(t.get("tilt_after_miss_deg", t["rest_tilt_deg"]) - t["rest_tilt_deg"]) > TIPPED_DEG
                for t in trials
                if t["grasp"] != "ok"
            ),
            "in_hand_tilt_deg_median": float(np.median([t["in_hand_tilt_deg"] for t in held])) if held else None,
            "in_hand_tilt_deg_max": float(max(t["in_hand_tilt_deg"] for t in held)) if held else None,
        }
        rows.append(row)
        print(row, flush=True)
    world.close()
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(args.out, json.dumps({"object": args.object, "seed": args.seed, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
