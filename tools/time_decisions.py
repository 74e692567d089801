"""Decision seconds per planning step (perception + decision, simulation excluded) of chosen
evaluation episodes of the learned agent, in one process with torch on every core, as a lone
``declutter eval --workers 1`` runs them. Run it with nothing else on the CPU.

    PYTHONPATH=src python tools/time_decisions.py SETTING EPISODES   # e.g. rot-clutter-sel 16,19,25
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
print("torch threads", torch.get_num_threads())
w = World()
agent = make_agent("learned")
pool = resolve_objects("test")
records = []
for e in eps:
    r = run_episode(w, agent, setting, pool, 0, e)
    records.append(r)
    per_step = r["decision_s"] / r["planning_steps"] if r["planning_steps"] else float("nan")
    print(
        json.dumps(
            {
                "episode": e,
                "completed": r["completed"],
                "steps": r["planning_steps"],
                "decision_s_per_step": round(per_step, 3),
            }
        )
    )
median = summarize(records, setting.name, "learned", {})["decision_seconds_per_step_median"]  # as Table 2 reports it
print("median", round(median, 3), "threads after", torch.get_num_threads())
