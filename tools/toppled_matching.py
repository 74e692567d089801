"""How often the learned matcher pairs a goal with the wrong object when some objects lie on
their side: the measurement behind ``MatcherConfig.extent_*`` (the sorted-extent penalty).

Scenes are sampled like the benchmark's; in the start scene each object is knocked onto its
side with probability ``--topple`` and settles there. Both images are segmented by the learned
segmenter and matched by the learned matcher, once per ``--extent-weight``. The simulator's
masks only score the result: an instance is the object holding 60 % of its top-down cells (a
piece of an object counts as that object, unlike ``eval-perception``'s IoU >= 0.5 cover):

* ``own_object``: share of goal instances paired with an instance of their own model;
* ``wrong_object``: pairings of a goal with an instance of another model (a non-target plum
  on a soup can's goal);
* ``toppled_own``: the same share over goals whose object lies tilted by more than 45 degrees.

    python tools/toppled_matching.py --setting rot-sel --scenes 60 --topple 0.3 --objects train
    python tools/toppled_matching.py --setting rot-clutter-sel --scenes 20 --topple 0.2 --objects train

Rendered scenes are cached under ``--cache`` (default ``runs/toppled_matching``), so another
weight costs only the matching. Writes ``summary.json`` there.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from declutter.agents.base import Observation
from declutter.perception.matching.crops import TopDownScene, top_down
from declutter.perception.matching.matcher import LearnedMatcher, MatcherConfig
from declutter.perception.registry import make_segmenter
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import PhysicsBlowUp, World
from declutter.tasks.scene import SceneRejected, SceneSampler, knock_over
from declutter.tasks.settings import SETTINGS


def render_scenes(setting: str, n: int, topple: float, objects: str, seed: int, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    world, pool, seg = World(), resolve_objects(objects), make_segmenter("learned")
    sampler = SceneSampler(world, SETTINGS[setting], pool)
    files = []
    for idx in tqdm(range(n), desc=f"{setting} scenes"):
        path = out / f"{idx:04d}.npz"
        if path.is_file():
            files.append(path)
            continue
        rng = np.random.default_rng([seed, idx, 1])  # the topples; the scene draws its own
        try:
            ep = sampler.sample(seed, idx)
            knock_over(world, list(ep.bodies), rng, topple)
        except (SceneRejected, PhysicsBlowUp) as exc:
            tqdm.write(f"scene {idx} skipped: {exc}")
            continue
        now, goal = world.render(), ep.goal_image
        obs = Observation(now.rgb, now.depth, goal.rgb, goal.depth, now.intrinsics, now.extrinsics, holding=False)
        arrays = dict(
            rgb=now.rgb, depth=now.depth, seg=now.segmentation, grgb=goal.rgb, gdepth=goal.depth,
            gseg=goal.segmentation, cl=seg.segment_current(obs), gl=seg.segment_goal(obs),
            K=now.intrinsics, E=now.extrinsics, bodies=np.array(ep.bodies),
            names=np.array([m.name for m in ep.models]), tilt=np.array([world.tilt_deg(b) for b in ep.bodies]),
        )  # fmt: skip
        fd, tmp = tempfile.mkstemp(dir=out, suffix=".npz")
        os.close(fd)
        np.savez_compressed(tmp, **arrays)
        os.replace(tmp, path)
        files.append(path)
    world.close()
    return files


def owners(truth: TopDownScene, scene: TopDownScene, purity: float = 0.6) -> dict[int, int]:
    """{instance: body} where one body holds ``purity`` of the instance's cells."""
    out = {}
    for i in scene.ids:
        cells = scene.instance_cells(i)
        bodies = truth.labels[cells[:, 0], cells[:, 1]]
        bodies = bodies[bodies >= 0]
        if len(bodies):
            vals, counts = np.unique(bodies, return_counts=True)
            if counts.max() >= purity * len(cells):
                out[int(i)] = int(vals[counts.argmax()])
    return out


@dataclass
class MatchedScene:
    """One cached scene matched by the learned matcher, with the simulator's owners of its
    instances (for scoring only)."""

    data: np.lib.npyio.NpzFile
    names: dict[int, str]  # body -> model
    pairing: dict[int, int | None]  # current instance -> goal instance
    current: TopDownScene
    goal: TopDownScene
    who_now: dict[int, int]  # current instance -> body
    who_goal: dict[int, int]  # goal instance -> body


def matched_scene(path: Path, matcher: LearnedMatcher) -> MatchedScene:
    z = np.load(path)
    names = {int(b): str(m) for b, m in zip(z["bodies"], z["names"])}
    obs = Observation(z["rgb"], z["depth"], z["grgb"], z["gdepth"], z["K"], z["E"], holding=False)
    matcher.reset()
    pairing = matcher.match(obs, z["cl"], z["gl"])
    cur, goal = matcher.last["current"], matcher.last["goal"]
    who_now = owners(top_down(z["rgb"], z["depth"], z["seg"], z["K"], z["E"]), cur)
    who_goal = owners(top_down(z["grgb"], z["gdepth"], z["gseg"], z["K"], z["E"]), goal)
    return MatchedScene(z, names, pairing, cur, goal, who_now, who_goal)


def score(files: list[Path], matcher: LearnedMatcher) -> dict:
    goals = own = wrong = toppled = toppled_own = 0
    for f in files:
        m = matched_scene(f, matcher)
        names, pairing, who_now, who_goal = m.names, m.pairing, m.who_now, m.who_goal
        tilt = {int(b): float(t) for b, t in zip(m.data["bodies"], m.data["tilt"])}
        paired: dict[int, list[str]] = {}
        for i, g in pairing.items():
            if g is not None and i in who_now:
                paired.setdefault(g, []).append(names[who_now[i]])
        for g, body in who_goal.items():
            got = paired.get(g, [])
            goals += 1
            own += names[body] in got
            wrong += sum(n != names[body] for n in got)
            if tilt[body] > 45:
                toppled += 1
                toppled_own += names[body] in got
    return {
        "goals": goals,
        "own_object": own / max(1, goals),
        "wrong_object": wrong,
        "toppled_goals": toppled,
        "toppled_own": toppled_own / max(1, toppled),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--setting", default="rot-sel", choices=sorted(SETTINGS))
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--topple", type=float, default=0.3)
    ap.add_argument("--objects", default="train")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--extent-weight", type=float, nargs="+", default=[0.0, 2.0])
    ap.add_argument(
        "--weights",
        nargs="+",
        default=[None],
        help='MatchNet weight folders to compare ("" is the shipped ones, the default)',
    )
    ap.add_argument("--cache", type=Path, default=Path("runs/toppled_matching"))
    args = ap.parse_args()
    if not 0.0 <= args.topple <= 1.0:
        raise SystemExit(f"--topple must be a probability, got {args.topple}")
    out = args.cache / f"{args.setting}-{args.objects}-p{args.topple}-s{args.seed}"
    files = render_scenes(args.setting, args.scenes, args.topple, args.objects, args.seed, out)
    rows: dict = {}
    for weights in args.weights:
        key = weights or "shipped"
        for w in args.extent_weight:
            matcher = LearnedMatcher(weights, config=MatcherConfig(extent_weight=w))
            rows.setdefault(key, {})[str(w)] = score(files, matcher)
            print(f"MatchNet {key}, extent_weight {w}: {rows[key][str(w)]}")
    summary = {
        "setting": args.setting,
        "objects": args.objects,
        "topple": args.topple,
        "scenes": len(files),
        "by_weights_and_extent_weight": rows,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main()
