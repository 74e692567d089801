"""``declutter eval``: many episodes in parallel, one JSON line each, resumable, summarised."""

from __future__ import annotations

import json
import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from tqdm import tqdm

from declutter.agents.registry import LEARNED_PARTS_BEFORE_S41, agent_label, describe_parts, make_agent
from declutter.evaluation.episode import EpisodeJob, run_episode
from declutter.evaluation.executor import make_executor
from declutter.evaluation.intervals import completion_interval
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World

_WORKER: dict = {}  # per-process simulator cache of a worker (never shared across processes)


def _run_job(job: EpisodeJob) -> dict:
    if "world" not in _WORKER:
        _WORKER["world"] = World()
    key = (job.agent, job.sequencer, job.segmenter, job.matcher, job.grasper, job.placer, job.objects)
    if _WORKER.get("key") != key:
        agent = make_agent(job.agent, job.sequencer, job.segmenter, job.matcher, job.grasper, job.placer)
        _WORKER.update(key=key, agent=agent, pool=resolve_objects(job.objects))
    # A label such as ``learned`` names other parts once the defaults change: records say which ran.
    parts = describe_parts(job.agent, job.sequencer, job.segmenter, job.matcher, job.grasper, job.placer)
    try:
        record = run_episode(_WORKER["world"], _WORKER["agent"], job.setting, _WORKER["pool"], job.seed, job.index)
    except Exception as exc:  # a broken episode is recorded; the run goes on
        _WORKER.pop("world").close()
        record = {
            "setting": job.setting.name,
            "seed": job.seed,
            "episode": job.index,
            "agent": agent_label(job.agent, job.sequencer, job.segmenter, job.matcher, job.grasper, job.placer),
            "completed": False,
            "failure": "error",
            "detail": f"{type(exc).__name__}: {exc}",
        }
    return {**record, "parts": parts}


def run_filter(setting: str, seed: int, agent: str, flags: tuple) -> Callable[[dict], bool]:
    """Whether a record in a results file belongs to the run of ``agent`` with part ``flags``
    (sequencer, segmenter, matcher, grasper, placer) that resumes it: the same setting, seed,
    label and parts. A record written before records carried their parts ran what its label
    meant then (``LEARNED_PARTS_BEFORE_S41``)."""
    name = agent_label(agent, *flags)
    wanted = describe_parts(agent, *flags)
    before = describe_parts(agent, *flags, defaults=LEARNED_PARTS_BEFORE_S41)

    def belongs(r: dict) -> bool:
        same_run = r.get("seed") == seed and r.get("setting") == setting and r.get("agent", name) == name
        return same_run and r.get("parts", before) == wanted

    return belongs


def read_episodes(path: Path) -> list[dict]:
    """Finished records; a line cut short by a kill is ignored (and rewritten)."""
    if not path.is_file():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def dumps(record: dict, **kw) -> str:
    """JSON with numpy scalars turned into Python numbers."""
    return json.dumps(record, default=lambda o: o.item() if hasattr(o, "item") else str(o), **kw)


def atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def resume_jsonl(path: Path, belongs) -> list[dict]:
    """The finished records in ``path`` that ``belongs`` to this run; the file is rewritten
    without any torn last line, so appending can go on."""
    records = read_episodes(path)
    atomic_write(path, "".join(dumps(r) + "\n" for r in records))
    return [r for r in records if belongs(r)]


def append_results(path: Path, fn, jobs: list, workers: int, bar, postfix) -> list[dict]:
    """Run ``fn`` over ``jobs`` in ``workers`` processes, appending each result to ``path`` as
    one synced JSON line as it finishes; ``bar`` (tqdm) advances and shows ``postfix(new)``."""
    executor = make_executor(min(workers, max(1, len(jobs))))
    new: list[dict] = []
    try:
        with open(path, "a") as fh:
            for rec in executor.imap_unordered(fn, jobs):
                fh.write(dumps(rec) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
                new.append(rec)
                bar.update(1)
                bar.set_postfix(**postfix(new))
    finally:
        executor.close()
    return new


def _mean(values) -> float:
    vals = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(statistics.fmean(vals)) if vals else math.nan


def summarize(records: list[dict], setting: str, agent: str, parts: dict) -> dict:
    done = [r for r in records if r.get("completed")]
    ran = [r for r in records if "planning_steps" in r]
    attempts = sum(r.get("grasp_attempts", 0) for r in ran)
    steps_total = sum(r.get("planning_steps", 0) for r in ran)
    # Perception + decision time per planning step, per episode (places and bin drops included
    # in the time, as they are part of moving an object).
    per_step = [r["decision_s"] / r["planning_steps"] for r in ran if r.get("planning_steps")]
    failures: dict[str, int] = {}
    for r in records:
        if not r.get("completed"):
            failures[r.get("failure") or "incomplete"] = failures.get(r.get("failure") or "incomplete", 0) + 1
    return {
        "setting": setting,
        "agent": agent,
        "parts": parts,
        "episodes": len(records),
        "completion_rate": len(done) / len(records) if records else math.nan,
        "position_error_cm": _mean(r["position_error_cm"] for r in done),
        "rotation_error_deg": _mean(r["rotation_error_deg"] for r in done),
        "planning_steps": _mean(r["planning_steps"] for r in done),
        "lower_bound": _mean(r["lower_bound"] for r in done),
        "steps_over_lower_bound": _mean(r["planning_steps"] / r["lower_bound"] for r in done if r["lower_bound"]),
        "grasp_success_rate": sum(r.get("grasp_successes", 0) for r in ran) / attempts if attempts else math.nan,
        "pushes_per_episode": _mean(r["primitives"]["push"] for r in ran),
        "objects_lost_per_episode": _mean(r["objects_lost"] for r in ran),
        "seconds_per_step": sum(r["wall_time_s"] for r in ran) / steps_total if steps_total else math.nan,
        "decision_seconds_per_step": sum(r["decision_s"] for r in ran) / steps_total if steps_total else math.nan,
        "decision_seconds_per_step_median": statistics.median(per_step) if per_step else math.nan,
        "failures": failures,
    }


def evaluate(
    setting,
    agent: str,
    episodes: int,
    seed: int,
    workers: int,
    out: Path,
    objects: str,
    progress=True,
    sequencer: str | None = None,
    segmenter: str | None = None,
    matcher: str | None = None,
    grasper: str | None = None,
    placer: str | None = None,
    only: list[int] | None = None,
) -> dict:
    """Run (or finish) ``episodes`` episodes of one setting into ``out``; returns the summary.

    ``only``: of those, run just these indices (re-running a few episodes of a long run at
    other code); the summary covers what the file holds below ``episodes``."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "episodes.jsonl"
    name = agent_label(agent, sequencer, segmenter, matcher, grasper, placer)
    flags = (sequencer, segmenter, matcher, grasper, placer)
    wanted = describe_parts(agent, *flags)
    existing = resume_jsonl(path, run_filter(setting.name, seed, agent, flags))
    done = {r["episode"] for r in existing}
    indices = range(episodes) if only is None else sorted({i for i in only if 0 <= i < episodes})
    jobs = [EpisodeJob(setting, seed, i, agent, objects, *flags) for i in indices if i not in done]
    records = existing[:]

    def postfix(new):
        finished = records + new
        return {"done": f"{sum(r.get('completed', False) for r in finished)}/{len(finished)}"}

    total = len(indices)
    with tqdm(total=total, initial=total - len(jobs), desc=setting.name, disable=not progress) as bar:
        records += append_results(path, _run_job, jobs, workers, bar, postfix)
    records = sorted((r for r in records if r["episode"] < episodes), key=lambda r: r["episode"])
    summary = summarize(records, setting.name, name, {"agent": agent, "objects": objects, **wanted})
    summary.update(seed=seed, objects=objects, written=time.strftime("%Y-%m-%dT%H:%M:%S"))
    atomic_write(out / "summary.json", dumps(summary, indent=2) + "\n")
    return summary


PAPER_TABLE2 = {  # Tang & Sukhatme 2022, Table 2: completion % of their full system
    "rot": 96.7,
    "rot-swap": 90.0,
    "rot-sel": 97.3,
    "rot-swap-sel": 97.0,
    "rot-clutter-sel": 85.7,
    "rot-swap-clutter-sel": 82.3,
}


def table2_markdown(summaries: list[dict]) -> str:
    """Table 2's rows beside the paper's, with each completion rate's 95 % Wilson interval (100
    episodes leave several points either way) and the median decision time per step (perception
    and decision, the issue's timing figure) beside the wall time per step."""
    rows = [
        "| setting | agent | episodes | completion % (paper) | 95 % interval | position error cm "
        "| rotation error deg | planning steps | steps / lower bound | grasp success % | s / step "
        "| decision s / step (median) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        low, high = completion_interval(s)
        rows.append(
            f"| {s['setting']} | {s['agent']} | {s['episodes']} | {100 * s['completion_rate']:.1f} "
            f"({PAPER_TABLE2.get(s['setting'], math.nan):.1f}) | {100 * low:.1f}-{100 * high:.1f} | "
            f"{s['position_error_cm']:.2f} | "
            f"{s['rotation_error_deg']:.1f} | {s['planning_steps']:.2f} | {s['steps_over_lower_bound']:.3f} | "
            f"{100 * s['grasp_success_rate']:.1f} | {s['seconds_per_step']:.2f} | "
            f"{s.get('decision_seconds_per_step_median', math.nan):.2f} |"
        )
    return "\n".join(rows) + "\n"
