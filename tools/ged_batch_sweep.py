"""Time the exact GED solver at several ``BATCH`` sizes on every decision pair of cluttered scenes.

Speeds on these machines drift by a third within an afternoon, so the sizes are interleaved
pair by pair (alternating their order) and compared within one run. Every pair must give the
same distance at every size; the search stays exact.

    python tools/ged_batch_sweep.py --batches 8,64 --scenes 20 --out results/sequencing/ged_batch_s30.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import declutter.graphs.ged as ged
from declutter.evaluation.ged_benchmark import clutter_decision_pairs
from declutter.evaluation.runner import atomic_write, dumps


def sweep(pairs: list[tuple], batches: list[int]) -> dict:
    times = {b: [] for b in batches}
    nodes = dict.fromkeys(batches, 0)
    mismatches = 0
    default = ged.BATCH
    try:
        for k, p in enumerate(tqdm(pairs, desc="pairs")):
            distances = set()
            for b in batches if k % 2 == 0 else batches[::-1]:
                ged.BATCH = b
                t = time.perf_counter()
                r = ged.graph_edit_distance(*p)
                times[b].append(time.perf_counter() - t)
                nodes[b] += r.nodes
                distances.add(r.distance)
            mismatches += len(distances) > 1
    finally:
        ged.BATCH = default
    out: dict = {"pairs": len(pairs), "max_vertices": max(max(len(p[0]), len(p[2])) for p in pairs)}
    out["distance_mismatches"] = mismatches
    for b in batches:
        a = np.array(times[b])
        out[f"batch_{b}"] = {
            "total_s": float(a.sum()),
            "median_ms": 1000 * float(np.median(a)),
            "max_ms": 1000 * float(a.max()),
            "pairs_over_1s": int((a > 1.0).sum()),
            "nodes": nodes[b],
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="8,64")
    ap.add_argument("--scenes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--objects", default="test")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    batches = [int(b) for b in args.batches.split(",")]
    if not batches or min(batches) < 1:
        raise SystemExit(f"--batches must be positive integers, got {args.batches!r}")
    result = {"scenes": args.scenes, "seed": args.seed, "objects": args.objects}
    pairs = [
        (g.labels, g.adjacency, goal.labels, goal.adjacency)
        for g, goal in clutter_decision_pairs(args.scenes, args.seed, args.objects)
    ]
    result |= sweep(pairs, batches)
    atomic_write(args.out, dumps(result, indent=2) + "\n")
    print(dumps(result, indent=2))


if __name__ == "__main__":
    main()
