"""Log every grasp of learned-agent episodes, and every object a primitive tipped over, for
failure analysis (JSON lines, one per episode).

For each grasp: the robot's outcome, the body nearest the grasp point, the grasp's offset from
that body's centre of mass along and across the closing axis, its tilt, and its true top near
the grasp point against its top overall. For each tip (an object standing within
``UPRIGHT_DEG`` before a primitive and tilted past ``TIPPED_DEG`` after it, not in the bin): the primitive,
its outcome, the object, whether it was the object the primitive acted on (the one nearest a
grasp or push point, or the one a place carried), and how far it lay from the action point. For
each exit (an object on the workspace before a primitive and off it after, not in the bin): the
same, and where it came to rest. The simulator's poses are read for the log only; the
agent sees what it always sees. Session 32 found with it that most screwdriver misses closed on
the shaft, far from the handle's weight (``THIN_SHARE`` in ``policies/push_grasp/policy.py``).

    python tools/grasp_census.py --setting rot --episodes 0-39 --out runs/census.jsonl
    python tools/grasp_census.py --summary runs/census.jsonl [runs/other.jsonl ...]
"""

from __future__ import annotations

import argparse
import collections
import json
import math
from pathlib import Path

import numpy as np

LOCAL_TOP_RADIUS = 0.012  # m, as the grasper's own GRASP_TOP_RADIUS
UPRIGHT_DEG, TIPPED_DEG = 30.0, 45.0


def _episodes(spec: str) -> list[int]:
    out: list[int] = []
    for part in spec.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def run(setting: str, episodes: list[int], out: Path, seed: int = 0, objects: str = "test") -> None:
    from declutter.agents.registry import make_agent
    from declutter.evaluation import episode as episode_module
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World
    from declutter.tasks import scene as scene_module
    from declutter.tasks.settings import get_setting

    world = World()
    agent = make_agent("learned", None, None, None, None, None)
    state: dict = {"grasps": [], "tips": [], "exits": [], "held": None}
    sample, execute = scene_module.SceneSampler.sample, episode_module.execute

    def traced_sample(self, seed, index):
        state["episode"] = sample(self, seed, index)
        return state["episode"]

    def traced_execute(prim, action):
        ep = state["episode"]
        before = {b: (np.array(world.pose(b)[0]), world.tilt_deg(b), world.surface_points(b)) for b in ep.bodies}
        inside = [b for b in ep.bodies if world.in_workspace(b) and not world.in_bin(b)]
        result = execute(prim, action)
        gap = {b: float(np.min(np.hypot(p[:, 0] - action.x, p[:, 1] - action.y))) for b, (_, _, p) in before.items()}
        body = min(gap, key=gap.get)
        acted = state["held"] if action.primitive.startswith("place") else body
        state["held"] = body if action.primitive == "grasp" else None

        def moved(b) -> dict:  # what a tip and an exit both log of the object the primitive moved
            return {
                "primitive": action.primitive,
                "reason": getattr(result, "reason", ""),
                "name": ep.model_of(b).name,
                "acted_on": b == acted,
                "gap_cm": round(100 * gap[b], 1),
            }

        for b, (_, tilt, _) in before.items():
            if tilt < UPRIGHT_DEG and world.tilt_deg(b) > TIPPED_DEG and not world.in_bin(b):
                state["tips"].append(moved(b))
        for b in inside:
            if not world.in_workspace(b) and not world.in_bin(b):
                rest = [round(float(v), 3) for v in world.pose(b)[0]]
                state["exits"].append({**moved(b), "rest": rest, "lost": world.lost(b)})
        if action.primitive != "grasp":
            return result
        com, tilt, points = before[body]
        u = np.array([math.cos(action.yaw), math.sin(action.yaw)])
        offset = np.array([action.x, action.y]) - com[:2]
        near = np.hypot(points[:, 0] - action.x, points[:, 1] - action.y) < LOCAL_TOP_RADIUS
        state["grasps"].append(
            {
                "reason": result.reason,
                "name": ep.model_of(body).name,
                "thin": action.info.get("thin"),  # the grasper took it on a thin part, nothing thick left
                "surface_gap_cm": round(100 * gap[body], 1),
                "along_cm": round(100 * float(offset @ u), 1),
                "across_cm": round(100 * float(offset @ np.array([-u[1], u[0]])), 1),
                "tilt": round(tilt),
                "top_cm": round(100 * float(points[:, 2].max()), 1),
                "local_top_cm": round(100 * float(points[near, 2].max()), 1) if near.any() else None,
            }
        )
        return result

    scene_module.SceneSampler.sample = traced_sample
    episode_module.SceneSampler = scene_module.SceneSampler
    episode_module.execute = traced_execute
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w") as f:
        for i in episodes:
            state["grasps"], state["tips"], state["exits"], state["held"] = [], [], [], None
            rec = episode_module.run_episode(world, agent, get_setting(setting), resolve_objects(objects), seed, i)
            row = {"episode": i, "completed": rec["completed"], "steps": rec["planning_steps"]}
            f.write(
                json.dumps(
                    {
                        **row,
                        "lower_bound": rec["lower_bound"],
                        "grasps": state["grasps"],
                        "tips": state["tips"],
                        "exits": state["exits"],
                    }
                )
                + "\n"
            )
            f.flush()


def summary(paths: list[Path]) -> None:
    """Per file, over the episodes all files hold: completed, steps over the lower bound of the
    completed ones, and grasp outcomes per object."""
    runs = [{r["episode"]: r for r in map(json.loads, open(p))} for p in paths]
    common = sorted(set.intersection(*(set(r) for r in runs)))
    for path, rows in zip(paths, runs):
        done = [rows[e] for e in common if rows[e]["completed"]]
        steps, bound = sum(r["steps"] for r in done), sum(r["lower_bound"] for r in done)
        tally = collections.Counter((g["name"], g["reason"]) for e in common for g in rows[e]["grasps"])
        ratio = f"{steps / bound:.3f}" if bound else "n/a"
        print(f"{path}: {len(common)} episodes, {len(done)} completed, {ratio} x the lower bound")
        for name in sorted({n for n, _ in tally}):
            print(f"  {name}: " + ", ".join(f"{r} {c}" for (n, r), c in sorted(tally.items()) if n == name))
        for key, title in (("tips", "tipped over"), ("exits", "left the workspace")):
            moves = collections.Counter(
                (t["name"], t["primitive"], "itself" if t["acted_on"] else "beside")
                for e in common
                for t in rows[e].get(key, [])
            )
            print(f"  {title}: {sum(moves.values())}")
            for (name, prim, whose), c in sorted(moves.items()):
                print(f"    {name} by {prim} ({whose}): {c}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--setting", default="rot")
    ap.add_argument("--episodes", default="0-39", help="e.g. 0-39 or 3,8,12-15")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", default="test")
    ap.add_argument("--out", type=Path)
    ap.add_argument("--summary", type=Path, nargs="+", help="census files to tally instead of running")
    args = ap.parse_args()
    if args.summary:
        summary(args.summary)
    elif args.out is None:
        ap.error("--out is required to run a census")
    else:
        run(args.setting, _episodes(args.episodes), args.out, args.seed, args.objects)


if __name__ == "__main__":
    main()
