"""Milliseconds per learned push/grasp decision, split into its parts, on one dense pile.

Usage: python tools/time_grasp_decision.py [WEIGHTS]. Run it with nothing else on the CPU.
"""

import sys
import time

import torch

sys.path.insert(0, "src")
from declutter.agents.base import Observation
from declutter.agents.graspers.masks import target_view
from declutter.policies.push_grasp.policy import PushGraspPolicy
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.picking import PickTask, get_pile

torch.set_num_threads(2)
weights = sys.argv[1] if len(sys.argv) > 1 else "src/declutter/assets/weights/push_grasp"
w = World()
task = PickTask(w, get_pile("dense"), resolve_objects("test"))
task.reset(0, 3)
im = w.render()
obs = Observation(im.rgb, im.depth, im.rgb, im.depth, im.intrinsics, im.extrinsics, False)
pol = PushGraspPolicy.from_pretrained(weights)
for _ in range(5):
    t0 = time.time()
    v = target_view(obs, im.segmentation == task.target, pol.workspace)
    t1 = time.time()
    q = pol.q_maps(v.color, v.height, v.mask)
    t2 = time.time()
    pol.decide(v.color, v.height, v.mask, q=q)
    t3 = time.time()
    pol.decide(v.color, v.height, v.mask, q=q, keep_clear=True, centre=True)  # as LearnedGrasper does
    t4 = time.time()
    print(
        f"heightmap {1000 * (t1 - t0):.0f} ms, Q-maps {1000 * (t2 - t1):.0f} ms, masks {1000 * (t3 - t2):.0f} ms, "
        f"clearance + centring {1000 * (t4 - t3):.0f} ms; agent's decision {1000 * (t2 - t0 + t4 - t3):.0f} ms"
    )
