"""Decision seconds per planning step (perception + decision, simulation excluded) of chosen
evaluation episodes of the learned agent, in one process with torch on every core, as a lone
``declutter eval --workers 1`` runs them. Run it with nothing else on the CPU.

    PYTHONPATH=src python tools/time_decisions.py SETTING EPISODES [MATCHERS]
    # e.g. rot-clutter-sel 16,19,25   or   rot 0,1,2,3 learned-claim,learned-claim-flip

With several matchers, each episode is run with each in turn (interleaved, so a machine whose
speed drifts slows both alike) and the ratio of their medians is printed against the first.
"""

import json
import sys

import torch

from declutter.agents.registry import make_agent
from declutter.evaluation.episode import run_episode
from declutter.evaluation.runner import summarize
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.settings import get_setting

setting = get_setting(sys.argv[1])
eps = [int(e) for e in sys.argv[2].split(",")]
matchers = sys.argv[3].split(",") if len(sys.argv) > 3 else [None]
print("torch threads", torch.get_num_threads())
w = World()
agents = {m: make_agent("learned", matcher=m) for m in matchers}
pool = resolve_objects("test")
records: dict = {m: [] for m in matchers}
for e in eps:
    for m, agent in agents.items():
        r = run_episode(w, agent, setting, pool, 0, e)
        records[m].append(r)
        per_step = r["decision_s"] / r["planning_steps"] if r["planning_steps"] else float("nan")
        print(
            json.dumps(
                {
                    "episode": e,
                    "matcher": m or "default",
                    "completed": r["completed"],
                    "steps": r["planning_steps"],
                    "decision_s_per_step": round(per_step, 3),
                }
            )
        )
medians = {
    m: summarize(rs, setting.name, "learned", {})["decision_seconds_per_step_median"] for m, rs in records.items()
}
first = medians[matchers[0]]
for m, median in medians.items():  # the median as Table 2 reports it
    print("median", m or "default", round(median, 3), "ratio", round(median / first, 3))
print("threads after", torch.get_num_threads())
