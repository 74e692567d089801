"""Volume ratio (current instance / goal instance, heightmap volume) of true pairs and of the
matcher's wrong pairs, over eval-perception scenes (a session-36 script, kept as run). The
simulator's masks only score the pairs, as in eval-perception.

    PYTHONPATH=src python results/learned-experiments/s36-volume/volume_ratios.py rot-clutter-sel 60 learned
"""

import sys

import numpy as np

import declutter.evaluation.perception as P
import declutter.perception.registry as R
from declutter.perception.matching.extents import volume_under as heightmap_volume
from declutter.tasks.settings import get_setting

holder = {}
orig_mm = R.make_matcher


def mm(*a, **k):
    m = orig_mm(*a, **k)
    holder["m"] = m
    return m


R.make_matcher = mm
orig_sm = P.score_matching
true_r, wrong_r = [], []


def sm(match, rotations, pred_c, pred_g, true_c, true_g, names, *rest):
    L = holder["m"].last
    cur, gs = L["current"], L["goal"]
    cover_c, cover_g = P._cover(pred_c, true_c), P._cover(pred_g, true_g)
    owner_c = {c: j for j, c in cover_c.items()}
    vol = lambda s, i: heightmap_volume(s.height, s.labels == i)
    for j, g in cover_g.items():
        if j in cover_c:
            true_r.append((names[j], vol(cur, cover_c[j]) / max(vol(gs, g), 1e-9)))
    owner_g = {g: j for j, g in cover_g.items()}
    for c, g in match.items():
        if g is None or g not in owner_g:
            continue
        jg, jc = owner_g[g], owner_c.get(c)
        if jc is None or names[jc] != names[jg]:
            wrong_r.append((names[jg], None if jc is None else names[jc], vol(cur, c) / max(vol(gs, g), 1e-9)))
    return orig_sm(match, rotations, pred_c, pred_g, true_c, true_g, names, *rest)


P.score_matching = sm
setting, n = sys.argv[1], int(sys.argv[2])
from pathlib import Path

P.eval_perception(
    get_setting(setting),
    n,
    "test",
    ["learned"],
    Path("/tmp/an/s36/ep-" + setting + "-" + sys.argv[3]),
    progress=False,
    matcher_name=sys.argv[3],
)
t = np.array([r for _, r in true_r])
w = np.array([r for *_, r in wrong_r])
print(
    "true pairs",
    len(t),
    "quantiles",
    np.round(np.quantile(t, [0, 0.01, 0.02, 0.05, 0.1, 0.5, 0.9, 0.95, 0.98, 0.99, 1]), 2),
)
for lo in (0.25, 0.33, 0.4, 0.5):
    print(f" true below {lo}: {[(nm, round(r, 2)) for nm, r in true_r if r < lo]}")
print("wrong pairs", len(w), sorted((round(r, 2), a, b) for a, b, r in wrong_r))
