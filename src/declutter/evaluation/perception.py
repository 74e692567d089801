"""``declutter eval-perception``: segmentation, matching and classification on benchmark scenes.

Scene ``i`` is the start and goal image of benchmark episode ``i`` of ``seed`` (test objects
by default), with D415-like depth noise on both images unless ``noise=False``. Every
segmenter named runs on the same images; the learned matcher pairs its instances. Scores:

* UOIS overlap and boundary P/R/F, object-level P/R/F at IoU >= 0.5 (both images);
* matching accuracy: goal objects whose goal instance was paired with the current instance of
  the same object (or of another copy of the same model); a missed or merged object counts wrong;
* target/non-target accuracy over the current objects (an object no instance covers is wrong);
  copies of one model are interchangeable (the 8 test objects repeat in 16-20-object scenes, and
  no image can tell which copy is the target), so labels are paired within each model;
* planar rotation error of correctly matched targets, symmetry-aware, for non-symmetric
  objects and for all with a defined rotation;
* milliseconds: segmentation per image, matching per image pair (goal descriptors included).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from declutter.agents.base import Observation
from declutter.perception.data import body_index_labels
from declutter.perception.depth_noise import add_depth_noise
from declutter.perception.metrics import pool_scores, segmentation_scores
from declutter.tasks.metrics import yaw_error_deg


def _cover(pred: np.ndarray, true: np.ndarray) -> dict[int, int]:
    """True object index -> the predicted instance overlapping it with IoU >= 0.5."""
    out = {}
    for j in np.unique(true):
        if j < 0:
            continue
        t = true == j
        cand, counts = np.unique(pred[t & (pred >= 0)], return_counts=True)
        for c, n in zip(cand, counts):
            if n / (t.sum() + (pred == c).sum() - n) >= 0.5:
                out[int(j)] = int(c)
    return out


def copy_aware_correct(names: list[str], truth: list[bool], predicted: list[bool | None]) -> int:
    """Objects classified right when copies of one model are interchangeable (the goal image
    cannot tell them apart): per model, the best pairing of predicted with true labels.
    ``predicted`` is None for an object no instance covers (always wrong)."""
    right = 0
    for name in set(names):
        idx = [k for k, n in enumerate(names) if n == name]
        t = sum(truth[k] for k in idx)
        p_t = sum(predicted[k] is True for k in idx)
        p_n = sum(predicted[k] is False for k in idx)
        right += min(p_t, t) + min(p_n, len(idx) - t)
    return right


def score_matching(match, rotations, pred_c, pred_g, true_c, true_g, names, is_target, start_yaw, goal_yaw, orders):
    cover_c, cover_g = _cover(pred_c, true_c), _cover(pred_g, true_g)
    owner_c = {c: j for j, c in cover_c.items()}
    inverse = {g: c for c, g in match.items() if g is not None}
    right = total = 0
    rot_errors = []
    for j in (int(j) for j in np.unique(true_g) if j >= 0):
        total += 1
        c = inverse.get(cover_g.get(j, -2))
        jc = owner_c.get(c)
        if jc is None or names[jc] != names[j]:
            continue
        right += 1  # the same object, or another copy of the same model
        if c in rotations and orders[j] != 0:
            rot_errors.append(
                (yaw_error_deg(rotations[c], goal_yaw[j] - start_yaw[jc], int(orders[j])), int(orders[j]))
            )
    present = [int(j) for j in np.unique(true_c) if j >= 0]
    predicted = [(match.get(cover_c[j]) is not None) if j in cover_c else None for j in present]
    cls_right = copy_aware_correct([names[j] for j in present], [bool(is_target[j]) for j in present], predicted)
    return {"right": right, "total": total, "cls_right": cls_right, "cls_total": len(present), "rot": rot_errors}


def eval_perception(
    setting,
    scenes: int,
    objects: str,
    segmenters: list[str],
    out: Path,
    seed: int = 0,
    noise: bool = True,
    matcher_weights=None,
    segnet_weights=None,
    progress: bool = True,
    matcher_name: str = "learned",
) -> dict:
    from declutter.evaluation.runner import atomic_write, dumps
    from declutter.perception.registry import LEARNED_MATCHERS, make_matcher, make_segmenter
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World
    from declutter.tasks.scene import SceneSampler

    parts = {
        s: (None if s == "oracle" else make_segmenter(s, segnet_weights if s.startswith("learned") else None))
        for s in segmenters
    }
    if matcher_name not in LEARNED_MATCHERS:
        raise ValueError(f"eval-perception scores a learned matcher, not {matcher_name!r}")
    matcher = make_matcher(matcher_name, matcher_weights)
    acc = {s: {"scores": [], "seg_s": [], "match_s": [], "m": []} for s in segmenters}
    world = World()
    warm: set[str] = set()
    try:
        sampler = SceneSampler(world, setting, resolve_objects(objects))
        for index in tqdm(range(scenes), desc=f"eval-perception {setting.name}", disable=not progress):
            ep = sampler.sample(seed, index)
            start, goal = world.render(), ep.goal_image
            rng = np.random.default_rng([seed, index, 101])
            d_c = add_depth_noise(start.depth, rng) if noise else start.depth
            d_g = add_depth_noise(goal.depth, rng) if noise else goal.depth
            true_c = body_index_labels(start.segmentation, ep.bodies)
            true_g = body_index_labels(goal.segmentation, ep.bodies)
            obs = Observation(start.rgb, d_c, goal.rgb, d_g, start.intrinsics, start.extrinsics, holding=False)
            names = [m.name for m in ep.models]
            orders = [m.symmetry_order for m in ep.models]
            start_yaw = [world.planar_pose(b).yaw for b in ep.bodies]
            goal_yaw = [ep.goal_poses[b].yaw if b in ep.goal_poses else math.nan for b in ep.bodies]
            for name, seg in parts.items():
                a = acc[name]
                if name not in warm:  # the first calls set up torch's kernels: not timed
                    warm.add(name)
                    warm_c = true_c if seg is None else seg.segment(start.rgb, d_c, start.intrinsics, start.extrinsics)
                    matcher.reset()
                    matcher.match(obs, warm_c, true_g)
                t0 = time.perf_counter()
                if seg is None:
                    pred_c, pred_g = true_c, true_g
                else:
                    pred_c = seg.segment(start.rgb, d_c, start.intrinsics, start.extrinsics)
                    t1 = time.perf_counter()
                    pred_g = seg.segment(goal.rgb, d_g, goal.intrinsics, goal.extrinsics)
                    a["seg_s"] += [t1 - t0, time.perf_counter() - t1]
                a["scores"] += [segmentation_scores(pred_c, true_c), segmentation_scores(pred_g, true_g)]
                matcher.reset()
                t0 = time.perf_counter()
                match = matcher.match(obs, pred_c, pred_g)
                a["match_s"].append(time.perf_counter() - t0)
                rotations = matcher.rotations(match)
                a["m"].append(
                    score_matching(
                        match,
                        rotations,
                        pred_c,
                        pred_g,
                        true_c,
                        true_g,
                        names,
                        ep.is_target,
                        start_yaw,
                        goal_yaw,
                        orders,
                    )
                )
    finally:
        world.close()
    results = {}
    for name, a in acc.items():
        m = a["m"]
        rot = [e for x in m for e in x["rot"]]
        rot_ns = [e for e, o in rot if o == 1]
        seg_ms = 1000 * float(np.mean(a["seg_s"])) if a["seg_s"] else 0.0
        match_ms = 1000 * float(np.mean(a["match_s"]))
        r = {
            "setting": setting.name,
            "segmenter": name,
            "matcher": matcher_name,
            "scenes": scenes,
            "seed": seed,
            "objects": objects,
            "depth_noise": noise,
            "segmentation": pool_scores(a["scores"]),
            "matching_accuracy": sum(x["right"] for x in m) / max(1, sum(x["total"] for x in m)),
            "classification_accuracy": sum(x["cls_right"] for x in m) / max(1, sum(x["cls_total"] for x in m)),
            "rotation_error_deg_nonsymmetric": {
                "mean": float(np.mean(rot_ns)) if rot_ns else math.nan,
                "median": float(np.median(rot_ns)) if rot_ns else math.nan,
                "objects": len(rot_ns),
            },
            "rotation_error_deg_all": {
                "mean": float(np.mean([e for e, _ in rot])) if rot else math.nan,
                "objects": len(rot),
            },
            # Means over the scenes, after one untimed warm-up call of each part.
            "ms_segmentation_per_image": seg_ms,
            "ms_matching_per_pair": match_ms,
            "ms_per_image": seg_ms + match_ms,
            "ms_segmentation_per_image_median": 1000 * float(np.median(a["seg_s"])) if a["seg_s"] else 0.0,
            "ms_matching_per_pair_median": 1000 * float(np.median(a["match_s"])),
        }
        results[name] = r
        out.mkdir(parents=True, exist_ok=True)
        stem = name if matcher_name == "learned" else f"{name}+{matcher_name}"
        atomic_write(out / f"{stem}.json", dumps(r, indent=2) + "\n")
    return results


def perception_markdown(folder: Path) -> str:
    """One table over every ``<setting>/<segmenter>[+<matcher>].json`` under ``folder``."""
    rows = [
        "| setting | segmenter | matcher | object F@0.5 | overlap F | boundary F | matching % | target/non-target % | rot err ° (non-sym, mean / median) | ms / image |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for path in sorted(folder.glob("*/*.json")):
        r = json.loads(path.read_text())
        if "segmentation" not in r:
            continue
        s, rot = r["segmentation"], r["rotation_error_deg_nonsymmetric"]
        rows.append(
            f"| {r['setting']} | {r['segmenter']} | {r.get('matcher', 'learned')} | {s['object_f']:.3f} | {s['overlap_f']:.3f} | {s['boundary_f']:.3f} | "
            f"{100 * r['matching_accuracy']:.1f} | {100 * r['classification_accuracy']:.1f} | "
            f"{rot['mean']:.1f} / {rot['median']:.1f} | {r['ms_per_image']:.0f} |"
        )
    return "\n".join(rows) + "\n"
