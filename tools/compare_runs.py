"""Compare two `declutter eval` runs of one setting episode by episode.

Runs of two commits (or two metrics over the same final states) differ in a few episodes
only; the means hide which. This prints the episodes one run completed and the other did not,
the exact sign test over those (paired: the same seed gives both the same scenes), the
completed episodes whose step count changed, and, over the episodes both runs hold, the
completion, steps and mean rotation error (both the shadow's Procrustes turn and the x-axis
yaw, each the mean over completed episodes of the episode's mean over its placements).

    python tools/compare_runs.py OLD_DIR NEW_DIR [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from declutter.evaluation.intervals import sign_test_p
from declutter.evaluation.runner import atomic_write, read_episodes


def load(run: Path) -> dict[int, dict]:
    path = run / "episodes.jsonl" if run.is_dir() else run
    if not path.is_file():
        raise SystemExit(f"no episodes.jsonl at {path}")
    return {r["episode"]: r for r in read_episodes(path)}


def placement_mean(record: dict, key: str) -> float | None:
    """Mean of ``key`` over the episode's placements that have it (symmetric objects have none)."""
    values = [p[key] for p in record.get("placements", []) if p.get(key) is not None]
    return sum(values) / len(values) if values else None


def summary(records: list[dict]) -> dict:
    done = [r for r in records if r["completed"]]

    def mean(values):
        values = [v for v in values if v is not None and not math.isnan(v)]
        return round(sum(values) / len(values), 3) if values else None

    return {
        "episodes": len(records),
        "completed": len(done),
        "planning_steps": mean([r["planning_steps"] for r in done]),
        "steps_over_lower_bound": mean([r["planning_steps"] / r["lower_bound"] for r in done if r["lower_bound"]]),
        "rotation_error_deg": mean([placement_mean(r, "rotation_error_deg") for r in done]),
        "x_axis_yaw_error_deg": mean([placement_mean(r, "x_axis_yaw_error_deg") for r in done]),
    }


def compare(old: dict[int, dict], new: dict[int, dict]) -> dict:
    shared = sorted(set(old) & set(new))
    gained = [e for e in shared if new[e]["completed"] and not old[e]["completed"]]
    lost = [e for e in shared if old[e]["completed"] and not new[e]["completed"]]
    steps = {
        e: (old[e]["planning_steps"], new[e]["planning_steps"])
        for e in shared
        if old[e]["completed"] and new[e]["completed"] and old[e]["planning_steps"] != new[e]["planning_steps"]
    }
    return {
        "shared_episodes": len(shared),
        "old": summary([old[e] for e in shared]),
        "new": summary([new[e] for e in shared]),
        "gained": gained,
        "lost": lost,
        "sign_test_p": round(sign_test_p(len(gained), len(lost)), 4),
        "step_changes": steps,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--json", type=Path, help="also write the comparison here")
    args = ap.parse_args()
    result = compare(load(args.old), load(args.new))
    print(f"{result['shared_episodes']} episodes in both runs")
    for side in ("old", "new"):
        print(f"  {side}: {result[side]}")
    print(f"  gained: {result['gained']}\n  lost: {result['lost']}")
    print(f"  sign test over the episodes that differ: p = {result['sign_test_p']}")
    for e, (a, b) in result["step_changes"].items():
        print(f"  episode {e}: {a} -> {b} steps")
    if args.json:
        atomic_write(args.json, json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
