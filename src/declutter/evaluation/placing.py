"""``declutter eval-place``: PlaceNet's matches on rendered scenes of unseen objects.

Scenes are rendered like the training data (``declutter data segmentation`` with the test
objects and the benchmark seed) and kept in ``OUT/scenes``, so a re-run reuses them. Every
object seen in a start image is "grasped" at the cell of its mask nearest the centroid; the
template is matched against the goal image at the inference rotations. Reported, as the
paper's place evaluation: target/non-target classification (best match against the learned
none logit), match success (a target whose best match puts it within 5 cm of its goal, the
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

from declutter.evaluation.runner import atomic_write, dumps
from declutter.perception.data import generate, scene_files
from declutter.policies.place.policy import PlacePolicy, current_input, goal_input
from declutter.policies.push_grasp.inputs import cell_to_world
from declutter.tasks.metrics import yaw_error_deg
from declutter.training.place import carry, grasp_point, project_scene

MATCH_CM = 5.0


@torch.no_grad()
def score_scene(policy: PlacePolicy, path: Path, noise: bool, rng: np.random.Generator) -> list[dict]:
    """One record per object seen in the start image of one scene."""
    ws, cfg = policy.workspace, policy.cfg
    scene = project_scene(path, noise, rng, compact=False)
    goal_feats = policy.net.goal_features(goal_input(scene.goal_color, scene.goal_height, cfg))
    angles = torch.tensor(cfg.angles(cfg.inference_rotations), dtype=torch.float32)
    out = []
    for k, name in enumerate(scene.names):
        mask = scene.labels == k
        if not mask.any():
            continue
        t = time.time()
        g = grasp_point(mask, ws)
        row, col = policy.cell(*g)
        template = policy.net.template(current_input(scene.color, scene.height, mask, cfg), row, col)
        logits = policy.net.scores(goal_feats, template, angles)
        best = float(logits.max())
        none = float(policy.net.none_logit)
        rec = {
            "scene": path.stem,
            "object": name,
            "is_target": bool(scene.is_target[k]),
            "predicted_target": best >= none,
            "ms": 1000 * (time.time() - t),
        }
        if scene.is_target[k]:
            ri, i, j = np.unravel_index(int(logits.argmax()), logits.shape)
            turn = float(angles[ri])
            q = np.array(cell_to_world(int(i), int(j), ws, cfg.input_stride))
            centre = carry(scene.start_xy[k], g, q, turn)  # the object's centre as it would land
            err = 100 * float(np.linalg.norm(centre - scene.goal_xy[k]))
            true_turn = float(scene.goal_yaw[k] - scene.start_yaw[k])
            order = int(scene.symmetry_order[k])
            rec.update(
                position_error_cm=err,
                rotation_error_deg=yaw_error_deg(turn, true_turn, order) if order else None,
                matched=err < MATCH_CM,
            )
        out.append(rec)
    return out


def summarize_places(records: list[dict]) -> dict:
    targets = [r for r in records if r["is_target"]]
    rot = [r["rotation_error_deg"] for r in targets if r.get("rotation_error_deg") is not None]
    return {
        "objects": len(records),
        "targets": len(targets),
        "classification": statistics.fmean(r["predicted_target"] == r["is_target"] for r in records),
        "match_success": statistics.fmean(r["matched"] for r in targets) if targets else math.nan,
        "position_error_cm": statistics.fmean(r["position_error_cm"] for r in targets) if targets else math.nan,
        "position_error_cm_median": statistics.median(r["position_error_cm"] for r in targets) if targets else math.nan,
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
) -> dict:
    from declutter.agents.placers.learned import DEFAULT_WEIGHTS

    out.mkdir(parents=True, exist_ok=True)
    generate(out / "scenes", scenes, seed=seed, objects=objects, workers=workers)
    files = [f for f in scene_files(out / "scenes") if int(f.stem.split("_")[1]) < scenes]
    policy = PlacePolicy.from_pretrained(Path(weights) if weights else DEFAULT_WEIGHTS)
    records = []
    for i, f in enumerate(tqdm(files, desc="eval-place", disable=not progress)):
        records += score_scene(policy, f, noise, np.random.default_rng([seed, i]))
    atomic_write(out / "objects.jsonl", "".join(dumps(r) + "\n" for r in records))
    summary = summarize_places(records)
    summary.update(
        scenes=len(files),
        objects_set=objects,
        seed=seed,
        noise=noise,
        weights=str(weights or DEFAULT_WEIGHTS),
        parts={"placer": "learned (PlaceNet)", "object_masks": "oracle (simulator mask)"},
        written=time.strftime("%Y-%m-%dT%H:%M:%S"),
    )
    atomic_write(out / "summary.json", dumps(summary, indent=2) + "\n")
    return summary
