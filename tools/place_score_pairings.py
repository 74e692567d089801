"""Can PlaceNet's score veto the matcher's wrong pairings? Measured on the scenes that
``tools/toppled_matching.py`` cached (run it first with the same arguments).

For every pairing the learned matcher makes in a scene's start image, PlaceNet scores the
current instance's template on the goal: its best logit with the anchor on the paired goal
footprint (``region``) and over the whole goal image (``full``). A wrong pairing (a goal given
an instance of another model; the simulator's masks only score the result, 60 % purity as in
``toppled_matching``) would be vetoed by ``region`` below a threshold, or by ``region - full``
below one (the template fits elsewhere much better). Prints, per rule and threshold, the right
pairings a veto would lose and the wrong ones it would catch; writes ``place_scores.json``.

    python tools/place_score_pairings.py --setting rot-clutter-sel --scenes 20 --topple 0.2 --objects test
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch
from toppled_matching import matched_scene

from declutter.agents.placers.learned import DEFAULT_WEIGHTS
from declutter.perception.matching.crops import TopDownScene
from declutter.perception.matching.matcher import LearnedMatcher
from declutter.policies.place.policy import NEAR_CELLS, PlacePolicy, bounding_box, current_input, grasp_point


@torch.no_grad()
def place_scores(policy: PlacePolicy, goal: TopDownScene, cur: TopDownScene, i: int, g: int) -> tuple[float, float]:
    """(best logit with the anchor on goal instance ``g``, best logit anywhere) for instance ``i``."""
    cfg = policy.cfg
    feats, _ = policy._goal(goal.colour, goal.height)
    mask = cur.labels == i
    row, col = policy.cell(*grasp_point(mask, policy.workspace))
    template = policy.net.template(current_input(cur.colour, cur.height, mask, cfg), row, col)
    angles = torch.tensor(cfg.angles(cfg.inference_rotations), dtype=torch.float32)
    region = policy.region_cells(goal.labels == g)
    window = bounding_box(region, NEAR_CELLS, cfg.grid)
    logits = policy._full(policy.net.scores(feats, template, angles, window).numpy(), window, -np.inf)
    full = policy.net.scores(feats, template, angles, None).numpy()
    return float(np.where(region[None], logits, -np.inf).max()), float(full.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--setting", default="rot-clutter-sel")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--topple", type=float, default=0.2)
    ap.add_argument("--objects", default="test")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=Path("runs/toppled_matching"))
    args = ap.parse_args()
    folder = args.cache / f"{args.setting}-{args.objects}-p{args.topple}-s{args.seed}"
    files = sorted(folder.glob("*.npz"))[: args.scenes]
    if not files:
        raise SystemExit(f"no cached scenes in {folder}: run tools/toppled_matching.py with the same arguments")
    policy, matcher = PlacePolicy.from_pretrained(DEFAULT_WEIGHTS), LearnedMatcher()
    rows = []
    for f in files:
        m = matched_scene(f, matcher)
        names, cur, goal, who_now, who_goal = m.names, m.current, m.goal, m.who_now, m.who_goal
        for i, g in m.pairing.items():
            if g is None or i not in who_now or g not in who_goal:
                continue
            region, full = place_scores(policy, goal, cur, i, g)
            rows.append(
                {"scene": f.name, "object": names[who_now[i]], "goal_object": names[who_goal[g]],
                 "right": names[who_now[i]] == names[who_goal[g]], "region": region, "full": full}
            )  # fmt: skip
    right = np.array([r["right"] for r in rows])
    rules = {
        "region": np.array([r["region"] for r in rows]),
        "region_minus_full": np.array([r["region"] - r["full"] for r in rows]),
    }
    vetoes = {}
    print(f"{len(rows)} pairings, {int((~right).sum())} wrong")
    for name, v in rules.items():
        for t in (-1.0, -2.0, -3.0, -5.0):
            lost, caught = int((v[right] < t).sum()), int((v[~right] < t).sum())
            vetoes[f"{name} < {t}"] = {"right_lost": lost, "wrong_caught": caught}
            print(f"{name} < {t}: right lost {lost}, wrong caught {caught}")
    out = {"setting": args.setting, "objects": args.objects, "topple": args.topple, "scenes": len(files)}
    out |= {"pairings": len(rows), "wrong": int((~right).sum()), "vetoes": vetoes, "rows": rows}
    fd, tmp = tempfile.mkstemp(dir=folder, suffix=".json")
    with os.fdopen(fd, "w") as fh:
        json.dump(out, fh, indent=1)
    os.replace(tmp, folder / "place_scores.json")


if __name__ == "__main__":
    main()
