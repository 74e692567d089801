"""``declutter eval-grasp``: pick a named target out of a pile within a budget of actions.

Each scene is a pile of the test objects (sparse: 3-7, dense: 16-20) with one target. The
grasper sees the camera's RGB-D and the target's mask (the simulator's mask: this benchmark
measures grasping, not segmentation) and pushes or grasps until the target is held or the
budget is spent. A grasp that lifts another object counts as a wrong pick; that object goes
to the bin and the robot carries on. One JSON line per scene, resumable like ``eval``.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from declutter.agents.oracle.ground_truth import GroundTruth
from declutter.evaluation.episode import execute, observe
from declutter.evaluation.runner import append_results, atomic_write, dumps, resume_jsonl
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import PhysicsBlowUp, World
from declutter.tasks.picking import PickTask, get_pile
from declutter.tasks.scene import SceneRejected

MAX_ACTIONS = 10
_WORKER: dict = {}


@dataclass
class GraspJob:
    clutter: str
    seed: int
    index: int
    grasper: str
    objects: str
    max_actions: int = MAX_ACTIONS
    weights: str | None = None  # learned grasper: a ``model`` folder other than the shipped one


def _grasper(name: str, weights: str | None = None):
    from declutter.agents.registry import make_grasper

    return make_grasper(name, weights=weights)


def run_pick(world: World, grasper, task: PickTask, job: GraspJob) -> dict:
    """Play one pile; the record says whether and how the target was picked."""
    t0 = time.time()
    rec = {"clutter": job.clutter, "seed": job.seed, "scene": job.index, "grasper": job.grasper}
    try:
        ep = task.reset(job.seed, job.index)
    except SceneRejected as exc:
        return {**rec, "failure": "scene_rejected", "detail": str(exc), "picked": False}
    target = task.target
    gt = GroundTruth(world, ep)
    grasper.reset(gt)  # pixel graspers read only the target's mask from it
    prim = Primitives(world)
    counts = {"grasp": 0, "push": 0}
    successes, wrong, decide_ms, picked, failure = 0, 0, [], False, None
    try:
        for _ in range(job.max_actions):
            if not task.target_available():
                failure = "target_lost"
                break
            obs, image = observe(world, ep, prim, sum(counts.values()), render=True)
            gt.image = image
            t = time.time()
            action = grasper.plan(obs, target, allow_push=True)
            decide_ms.append(1000 * (time.time() - t))
            if action is None:
                failure = "no_action"
                break
            result = execute(prim, action)
            counts[action.primitive] += 1
            if action.primitive == "grasp" and result.success:
                successes += 1
                if task.held_body() == target:
                    picked = True
                    break
                wrong += 1
                prim.place_in_bin()
        else:
            failure = "action_budget"
    except PhysicsBlowUp as exc:
        failure, rec["detail"] = "physics_blow_up", str(exc)
    actions = sum(counts.values())
    return {
        **rec,
        "picked": picked,
        "failure": None if picked else failure,
        "objects": len(ep.bodies),
        "target": ep.model_of(target).name,
        "actions": actions,
        "grasp_attempts": counts["grasp"],
        "grasp_successes": successes,
        "pushes": counts["push"],
        "wrong_picks": wrong,
        "decision_ms": decide_ms,
        "wall_time_s": time.time() - t0,
    }


def _run_job(job: GraspJob) -> dict:
    if "world" not in _WORKER:
        _WORKER["world"] = World()
    key = (job.grasper, job.weights, job.objects, job.clutter)
    if _WORKER.get("key") != key:
        _WORKER.update(key=key, grasper=_grasper(job.grasper, job.weights), pool=resolve_objects(job.objects))
    world = _WORKER["world"]
    task = PickTask(world, get_pile(job.clutter), _WORKER["pool"])
    try:
        return run_pick(world, _WORKER["grasper"], task, job)
    except Exception as exc:  # a broken scene is recorded; the run goes on
        _WORKER.pop("world").close()
        return {
            "clutter": job.clutter,
            "seed": job.seed,
            "scene": job.index,
            "grasper": job.grasper,
            "picked": False,
            "failure": "error",
            "detail": f"{type(exc).__name__}: {exc}",
        }


def summarize_picks(records: list[dict], clutter: str, grasper: str) -> dict:
    played = [r for r in records if r.get("failure") not in ("scene_rejected", "error")]
    picked = [r for r in played if r["picked"]]
    attempts = sum(r["grasp_attempts"] for r in played)
    ms = [m for r in played for m in r["decision_ms"]]
    n = max(len(played), 1)
    return {
        "clutter": clutter,
        "grasper": grasper,
        "scenes": len(records),
        "scenes_played": len(played),
        "target_pick_success": len(picked) / n,
        "grasp_success_rate": sum(r["grasp_successes"] for r in played) / attempts if attempts else math.nan,
        "pushes_per_pick": sum(r["pushes"] for r in picked) / len(picked) if picked else math.nan,
        "actions_per_successful_pick": statistics.fmean(r["actions"] for r in picked) if picked else math.nan,
        "wrong_object_picks_per_scene": sum(r["wrong_picks"] for r in played) / n,
        "ms_per_decision_median": statistics.median(ms) if ms else math.nan,
        "ms_per_decision_mean": statistics.fmean(ms) if ms else math.nan,
        "failures": {
            k: sum(1 for r in records if r.get("failure") == k)
            for k in sorted({r.get("failure") for r in records if r.get("failure")})
        },
    }


def eval_grasp(
    clutter: str,
    scenes: int,
    grasper: str,
    out: Path,
    objects: str = "test",
    seed: int = 0,
    workers: int = 1,
    max_actions: int = MAX_ACTIONS,
    progress: bool = True,
    weights: str | None = None,
) -> dict:
    """Run (or finish) ``scenes`` piles into ``out``/scenes.jsonl; writes and returns summary.json."""
    from declutter.agents.registry import describe_parts

    get_pile(clutter)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "scenes.jsonl"
    keep = resume_jsonl(path, lambda r: (r.get("clutter"), r.get("seed"), r.get("grasper")) == (clutter, seed, grasper))
    done = {r["scene"] for r in keep}
    jobs = [GraspJob(clutter, seed, i, grasper, objects, max_actions, weights) for i in range(scenes) if i not in done]
    records = keep[:]

    def postfix(new):
        finished = records + new
        return {"picked": f"{sum(r['picked'] for r in finished)}/{len(finished)}"}

    with tqdm(total=scenes, initial=len(done), desc=f"grasp {clutter}", disable=not progress) as bar:
        records += append_results(path, _run_job, jobs, workers, bar, postfix)
    records = sorted((r for r in records if r["scene"] < scenes), key=lambda r: r["scene"])
    summary = summarize_picks(records, clutter, grasper)
    parts = describe_parts("oracle", grasper=grasper)
    summary.update(
        seed=seed,
        objects=objects,
        max_actions=max_actions,
        weights=weights,
        parts={"grasper": parts["grasper"], "object_masks": parts.get("object_masks", "oracle")},
        written=time.strftime("%Y-%m-%dT%H:%M:%S"),
    )
    atomic_write(out / "summary.json", dumps(summary, indent=2) + "\n")
    return summary
