"""``declutter eval-place``: PlaceNet's matches on rendered scenes of unseen objects.

Scenes are rendered like the training data (``declutter data segmentation`` with the test
objects and the benchmark seed) and kept in ``OUT/scenes``, so a re-run reuses them. Every
object seen in a start image is "grasped" at the cell of its mask nearest the centroid; the
template is matched against the goal image at the inference rotations. With ``matcher``
"learned" (the agent's way), the learned matcher pairs the start image's objects with the goal
image's (both simulator masks here); a non-target goes to the bin and a target's match is
searched on its matched goal object only. With "none", PlaceNet decides alone over the whole
goal image: best match against the learned none logit (that classification is recorded
either way, as ``placenet_target``). Reported, as the paper's place evaluation:
target/non-target classification, match success (a target whose best match puts it within 5 cm of its goal, the
completion threshold), position error (cm) of the object's centre as it would land, and
rotation error (degrees, modulo symmetry, continuous symmetry excluded). The occupancy term,
buffers and the wrist window act in the full agent (``declutter eval --placer learned``).
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from declutter.agents.base import Observation
from declutter.evaluation.perception import copy_aware_correct
from declutter.evaluation.runner import atomic_write, dumps
from declutter.perception.data import SceneRecord, generate, load_scene, scene_files
from declutter.policies.place.policy import PlacePolicy, carry, current_input, goal_input, grasp_point
from declutter.policies.push_grasp.inputs import cell_to_world
from declutter.simulation.heightmap import project_label_map
from declutter.tasks.metrics import yaw_error_deg
from declutter.training.place import project_scene

MATCH_CM = 5.0
MATCHERS = ("learned", "none")


def goal_pairs(r: SceneRecord, matcher, ws) -> dict[int, tuple[int, np.ndarray] | None]:
    """Start object index -> (the goal object ``matcher`` pairs it with, that object's heightmap
    footprint), None for a non-target; from the scene's images and simulator masks."""
    obs = Observation(r.start_rgb, r.start_depth, r.goal_rgb, r.goal_depth, r.intrinsics, r.extrinsics, holding=False)
    matcher.reset()
    match = matcher.match(obs, r.start_seg.astype(np.int32), r.goal_seg.astype(np.int32))
    goal = project_label_map(r.goal_seg.astype(np.int32), r.goal_depth, r.intrinsics, r.extrinsics, ws)
    return {int(k): (None if g is None else (int(g), goal == g)) for k, g in match.items()}


@torch.no_grad()
def score_scene(policy: PlacePolicy, path: Path, noise: bool, rng: np.random.Generator, matcher=None) -> list[dict]:
    """One record per object seen in the start image of one scene. Copies of one model are
    interchangeable (the goal image cannot tell them apart): an object placed on the goal of
    another copy of its model is judged against that goal."""
    ws, cfg = policy.workspace, policy.cfg
    record = load_scene(path)
    scene = project_scene(record, noise, rng, compact=False)
    pairs = goal_pairs(record, matcher, ws) if matcher is not None else None
    goal_feats = policy.net.goal_features(goal_input(scene.goal_color, scene.goal_height, cfg))
    angles = torch.tensor(cfg.angles(cfg.inference_rotations), dtype=torch.float32)
    goals = [g for g in range(len(scene.names)) if scene.is_target[g]]
    out = []
    for k, name in enumerate(scene.names):
        mask = scene.labels == k
        if not mask.any():
            continue
        t = time.time()
        g = grasp_point(mask, ws)
        row, col = policy.cell(*g)
        template = policy.net.template(current_input(scene.color, scene.height, mask, cfg), row, col)
        logits = policy.net.scores(goal_feats, template, angles).numpy()
        placenet_target = bool(logits.max() >= float(policy.net.none_logit))
        predicted, paired = placenet_target, None
        if pairs is not None:
            pair = pairs.get(k)
            predicted = pair is not None
            if predicted:
                paired = pair[0]
                logits = policy.within_region(logits, pair[1])
        rec = {
            "scene": path.stem,
            "object": name,
            "is_target": bool(scene.is_target[k]),
            "predicted_target": predicted,
            "placenet_target": placenet_target,
            "ms": 1000 * (time.time() - t),
        }
        if predicted:
            ri, i, j = np.unravel_index(int(logits.argmax()), logits.shape)
            turn = float(angles[ri])
            q = np.array(cell_to_world(int(i), int(j), ws, cfg.input_stride))
            centre = carry(scene.start_xy[k], g, q, turn)  # the object's centre as it would land
            same = [h for h in goals if scene.names[h] == name]
            if paired is None and same:  # PlaceNet alone: the nearest goal of a copy of this model
                paired = min(same, key=lambda h: float(np.linalg.norm(centre - scene.goal_xy[h])))
            if paired is not None and scene.names[paired] == name:
                err = 100 * float(np.linalg.norm(centre - scene.goal_xy[paired]))
                true_turn = float(scene.goal_yaw[paired] - scene.start_yaw[k])
                order = int(scene.symmetry_order[k])
                rec.update(
                    goal=paired,
                    position_error_cm=err,
                    rotation_error_deg=yaw_error_deg(turn, true_turn, order) if order else None,
                    matched=err < MATCH_CM,
                )
            elif paired is not None:
                rec.update(goal=paired, matched=False)  # paired with another model's goal
        out.append(rec)
    return out


def summarize_places(records: list[dict]) -> dict:
    """Classification pairs labels within each model of a scene (copies are interchangeable);
    match success is the share of target goals that an object of their model lands within 5 cm
    of; errors are over the objects placed on a goal of their model."""
    targets = [r for r in records if r["is_target"]]
    placed = [r for r in records if r.get("position_error_cm") is not None]
    rot = [r["rotation_error_deg"] for r in placed if r["rotation_error_deg"] is not None]
    filled = {(r["scene"], r["goal"]) for r in placed if r["matched"]}
    by_scene: dict[str, list[dict]] = {}
    for r in records:
        by_scene.setdefault(r["scene"], []).append(r)

    def classified(key: str) -> float:
        right = sum(
            copy_aware_correct([r["object"] for r in rs], [r["is_target"] for r in rs], [r[key] for r in rs])
            for rs in by_scene.values()
        )
        return right / len(records) if records else math.nan

    pos = [r["position_error_cm"] for r in placed]
    return {
        "objects": len(records),
        "targets": len(targets),
        "classification": classified("predicted_target"),
        "classification_placenet_threshold": classified("placenet_target"),
        "match_success": len(filled) / len(targets) if targets else math.nan,
        "position_error_cm": statistics.fmean(pos) if pos else math.nan,
        "position_error_cm_median": statistics.median(pos) if pos else math.nan,
        "rotation_error_deg": statistics.fmean(rot) if rot else math.nan,
        "rotation_error_deg_median": statistics.median(rot) if rot else math.nan,
        "ms_per_object": statistics.fmean(r["ms"] for r in records) if records else math.nan,
    }


def eval_place(
    scenes: int,
    out: Path,
    objects: str = "test",
    seed: int = 0,
    weights: str | Path | None = None,
    noise: bool = False,
    workers: int = 1,
    progress: bool = True,
    matcher: str = "learned",
) -> dict:
    from declutter.agents.placers.learned import DEFAULT_WEIGHTS
    from declutter.perception.matching.matcher import LearnedMatcher

    if matcher not in MATCHERS:
        raise ValueError(f"unknown matcher {matcher!r}; choose from {', '.join(MATCHERS)}")

    out.mkdir(parents=True, exist_ok=True)
    generate(out / "scenes", scenes, seed=seed, objects=objects, workers=workers)
    files = [f for f in scene_files(out / "scenes") if int(f.stem.split("_")[1]) < scenes]
    policy = PlacePolicy.from_pretrained(Path(weights) if weights else DEFAULT_WEIGHTS)
    pairing = LearnedMatcher() if matcher == "learned" else None
    records = []
    for i, f in enumerate(tqdm(files, desc="eval-place", disable=not progress)):
        records += score_scene(policy, f, noise, np.random.default_rng([seed, i]), pairing)
    atomic_write(out / "objects.jsonl", "".join(dumps(r) + "\n" for r in records))
    summary = summarize_places(records)
    summary.update(
        scenes=len(files),
        objects_set=objects,
        seed=seed,
        noise=noise,
        weights=str(weights or DEFAULT_WEIGHTS),
        parts={
            "placer": "learned (PlaceNet)",
            "bin_decision": "learned matcher" if matcher == "learned" else "PlaceNet none logit",
            "object_masks": "oracle (simulator masks, both images)",
        },
        written=time.strftime("%Y-%m-%dT%H:%M:%S"),
    )
    atomic_write(out / "summary.json", dumps(summary, indent=2) + "\n")
    return summary
