"""Measure the oracle top-down grasp on every object: 4 tries each, alone, random yaw.

Usage: python tools/grasp_trial.py [OBJECT ...]. The exclusions in
``declutter.simulation.objects.EXCLUDED_OBJECTS`` come from this.
"""

import sys
import time

import numpy as np

sys.path.insert(0, "src")
from declutter.agents.oracle.grasp_planner import plan_grasps
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives
from declutter.simulation.world import World

w = World()
prim = Primitives(w)
rng = np.random.default_rng(1)
names = sys.argv[1:]
objs = [m for m in resolve_objects("all") if not names or m.name in names]
for m in objs:
    ok = 0
    t = time.time()
    reasons = []
    for _ in range(4):
        w.reset_scene()
        prim = Primitives(w)
        b = w.add_object(m, rng.uniform(0.35, 0.65), rng.uniform(-0.15, 0.15), rng.uniform(-3, 3))
        w.settle()
        pts = w.surface_points(b)
        pos, _ = w.pose(b)
        c = plan_grasps(pts, np.zeros((0, 3)), pos[:2])
        if not c:
            reasons.append("noplan")
            continue
        g = c[0]
        r = prim.grasp(g.x, g.y, g.yaw, g.z)
        held = r.success and w.pose(b)[0][2] - m.origin_height > 0.08
        ok += held
        if not held:
            reasons.append(r.reason)
        prim.place_in_bin()
    print(f"{m.name:28s} {ok}/4 {time.time() - t:.1f}s {reasons}", flush=True)
