"""Where the non-targets that failed episodes left on the workspace lie, against the goals.

For each failed episode of a run, the scene is sampled again from its seed (the same scene the
run saw) and each non-target left on the workspace is set against the goals: the nearest goal
and its object, and the nearest goal of its own model (a copy's goal). The targets that ended in
the bin are listed too. A non-target a centimetre from another target's goal, with that target
in the bin, was put there as that target (README, "Learned agent figures", session 47).

    python tools/left_on_goals.py results/learned-experiments/s44-snug/rot-clutter-sel
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from declutter.evaluation.runner import read_episodes
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.scene import SceneSampler
from declutter.tasks.settings import get_setting


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a folder with episodes.jsonl")
    ap.add_argument("--objects", default="test")
    args = ap.parse_args()
    records = read_episodes(args.run / "episodes.jsonl")
    if not records:
        ap.error(f"no episode records in {args.run / 'episodes.jsonl'}")
    world, pool = World(), resolve_objects(args.objects)
    near_goal = 0
    for r in sorted(records, key=lambda r: r["episode"]):
        left = [u for u in r["unfinished"] if not u["target"] and u["in_workspace"]]
        if r["completed"] or not left:
            continue
        ep = SceneSampler(world, get_setting(r["setting"]), pool).sample(r["seed"], r["episode"])
        goals = [(ep.model_of(b).name, g) for b, g in ep.goal_poses.items()]
        rows = []
        for u in left:
            x, y = u["xy_m"]
            d, name = min((math.hypot(g.x - x, g.y - y), n) for n, g in goals)
            own = [math.hypot(g.x - x, g.y - y) for n, g in goals if n == u["object"]]
            near_goal += d < 0.05 and name != u["object"]
            rows.append(
                {
                    "object": u["object"],
                    "nearest_goal": name,
                    "cm": round(100 * d, 1),
                    "own_model_goal_cm": round(100 * min(own), 1) if own else None,
                }
            )
        binned = [
            u["object"] + (" (tipped)" if u["tipped"] else "") for u in r["unfinished"] if u["target"] and u["in_bin"]
        ]
        print(json.dumps({"episode": r["episode"], "failure": r["failure"], "targets_in_bin": binned, "left": rows}))
    print(json.dumps({"left_within_5_cm_of_another_models_goal": near_goal}))
    world.close()


if __name__ == "__main__":
    main()
