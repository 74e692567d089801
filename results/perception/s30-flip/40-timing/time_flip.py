"""Milliseconds of LearnedMatcher.rotations() with and without the half-turn check, interleaved
on the same matches (N scenes of one setting, learned-v2 masks, test objects)."""
import json, sys, time
from dataclasses import replace
import numpy as np
from declutter.agents.base import Observation
from declutter.evaluation.perception import add_depth_noise
from declutter.perception.registry import make_matcher, make_segmenter
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.scene import SceneSampler
from declutter.tasks.settings import get_setting

setting, n = sys.argv[1], int(sys.argv[2])
world = World(); seg = make_segmenter("learned-v2"); m = make_matcher("learned")
sampler = SceneSampler(world, get_setting(setting), resolve_objects("test"))
plain_cfg = m.cfg; flip_cfg = replace(m.cfg, half_turn_shift_cells=15)
t_plain, t_flip, t_match = [], [], []
for i in range(n):
    ep = sampler.sample(0, i); start, goal = world.render(), ep.goal_image
    rng = np.random.default_rng([0, i, 101])
    dc, dg = add_depth_noise(start.depth, rng), add_depth_noise(goal.depth, rng)
    obs = Observation(start.rgb, dc, goal.rgb, dg, start.intrinsics, start.extrinsics, holding=False)
    pc = seg.segment(start.rgb, dc, start.intrinsics, start.extrinsics); pg = seg.segment(goal.rgb, dg, goal.intrinsics, goal.extrinsics)
    m.reset(); t0 = time.perf_counter(); match = m.match(obs, pc, pg); t_match.append(time.perf_counter() - t0)
    for rep in range(3):
        for cfg, acc in ((plain_cfg, t_plain), (flip_cfg, t_flip)) if rep % 2 == 0 else ((flip_cfg, t_flip), (plain_cfg, t_plain)):
            m.cfg = cfg; t0 = time.perf_counter(); m.rotations(match); acc.append(time.perf_counter() - t0)
    m.cfg = plain_cfg
world.close()
ms = lambda a: 1000 * float(np.median(a))
print(json.dumps({"setting": setting, "scenes": n, "match_ms_median": ms(t_match), "rotations_ms_median_plain": ms(t_plain),
                  "rotations_ms_median_flip": ms(t_flip), "ratio_total": float(np.sum(t_flip) / np.sum(t_plain))}, indent=1))
