"""``declutter eval-sequencing``: the paper's Table 3, planning steps per sequencer.

Episodes with 10 targets among 10 objects and among 20 (cluttered) objects, run with every
sequencer; segmentation, matching, grasping and placing are the oracle parts for all of them,
so the sequencer is the only thing that changes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from declutter.evaluation.runner import atomic_write, dumps, evaluate
from declutter.tasks.settings import SEQUENCING_SETTINGS

SEQUENCER_ORDER = ("none", "position-graph", "exact-ged", "simgnn")
PAPER_TABLE3 = {"seq-10": 15.61, "seq-20": 25.45}  # planning steps of the paper's accessibility-graph sequencer


def eval_sequencing(
    out: Path,
    episodes: int,
    seed: int,
    workers: int,
    objects: str,
    sequencers=SEQUENCER_ORDER,
    progress=True,
    sizes=tuple(SEQUENCING_SETTINGS),
) -> dict:
    """Run the requested cells, then tabulate every cell found under ``out`` (so cells run by
    separate calls, say with fewer 20-object episodes, end up in one table)."""
    for name in sizes:
        for seq in sequencers:
            evaluate(
                SEQUENCING_SETTINGS[name], "oracle", episodes, seed, workers, out / name / seq, objects, progress, seq
            )
    results: dict = {}
    for name in SEQUENCING_SETTINGS:
        for seq in SEQUENCER_ORDER:
            path = out / name / seq / "summary.json"
            if path.exists():
                results.setdefault(name, {})[seq] = json.loads(path.read_text())
    keys = ("episodes", "completion_rate", "planning_steps", "lower_bound", "steps_over_lower_bound")
    report = {
        "fixed_parts": {"segmenter": "oracle", "matcher": "oracle", "grasper": "oracle", "placer": "oracle"},
        "seed": seed,
        "objects": objects,
        "results": {
            n: {s: {k: r[k] for k in keys} | {"failures": r["failures"]} for s, r in per.items()}
            for n, per in results.items()
        },
    }
    atomic_write(out / "table3.json", dumps(report, indent=2) + "\n")
    atomic_write(out / "table3.md", table3_markdown(report))
    return report


def _fmt(x: float, digits: int = 2) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def table3_markdown(report: dict) -> str:
    res = report["results"]
    sizes = list(res)
    head = "| sequencer | " + " | ".join(f"{n}: episodes | steps | steps / LB | completion %" for n in sizes) + " |"
    lines = [head, "|" + "---|" * (1 + 4 * len(sizes))]
    seqs = list(dict.fromkeys(s for per in res.values() for s in per))
    for s in seqs:
        cells = []
        for n in sizes:
            r = res[n].get(s, {})
            cells += [
                str(r.get("episodes", "–")),
                _fmt(r.get("planning_steps")),
                _fmt(r.get("steps_over_lower_bound"), 3),
                _fmt(100 * r.get("completion_rate", math.nan), 1),
            ]
        lines.append(f"| {s} | " + " | ".join(cells) + " |")
    paper = [f"– | {PAPER_TABLE3.get(n, math.nan):.2f} | – | –" for n in sizes]
    lines.append("| paper (accessibility graph) | " + " | ".join(paper) + " |")
    note = (
        f"\nSeed {report['seed']}, {report['objects']} objects; planning steps "
        "and steps / lower bound over completed episodes. Fixed parts: " + json.dumps(report["fixed_parts"]) + ".\n"
    )
    return "\n".join(lines) + "\n" + note


def time_decisions(setting: str, scenes: int, seed: int, objects: str, sequencers, progress=True) -> dict:
    """Milliseconds per sequencing decision at the start of ``scenes`` episodes, split into
    perception (oracle masks onto the heightmap grid) and the decision itself (graphs of every
    removal + scoring). Each sequencer sees the same scenes."""
    import statistics
    import time

    from tqdm import tqdm

    from declutter.agents.sequencers.registry import make_sequencer
    from declutter.graphs.perceived import perceive
    from declutter.graphs.scene_sample import observe_start
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World
    from declutter.tasks.scene import SceneRejected, SceneSampler
    from declutter.tasks.settings import get_setting

    world, pool = World(), resolve_objects(objects)
    parts = {name: make_sequencer(name) for name in sequencers}
    times: dict = {name: {"perception_ms": [], "decision_ms": []} for name in sequencers}
    objects_seen = []
    try:
        for i in tqdm(range(scenes), desc="sequencing decisions", disable=not progress):
            try:
                ep = SceneSampler(world, get_setting(setting), pool).sample(seed, i)
            except SceneRejected:
                continue
            obs, gt = observe_start(world, ep)
            objects_seen.append(len(ep.bodies))
            for name, seq in parts.items():
                seq.reset(gt)
                t0 = time.perf_counter()
                scene = perceive(obs, seq.segmenter, seq.matcher, seq.cfg.workspace)
                t1 = time.perf_counter()
                seq.rank(scene)
                t2 = time.perf_counter()
                times[name]["perception_ms"].append(1000 * (t1 - t0))
                times[name]["decision_ms"].append(1000 * (t2 - t1))
    finally:
        world.close()

    def stats(v):
        return {"median": statistics.median(v), "mean": statistics.fmean(v), "max": max(v)} if v else {}

    return {
        "setting": setting,
        "scenes": len(objects_seen),
        "objects_per_scene": statistics.fmean(objects_seen) if objects_seen else 0,
        "segmenter": "oracle",
        "sequencers": {n: {k: stats(v) for k, v in t.items()} for n, t in times.items()},
    }
