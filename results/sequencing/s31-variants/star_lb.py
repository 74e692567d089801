"""How tight a star (Hungarian) lower bound is where the alignment's upper bound is loose."""
import sys, collections
import numpy as np
from scipy.optimize import linear_sum_assignment
from declutter.graphs.ged import _Problem, _as_arrays
from declutter.training.graph_pairs import load_pairs
from declutter.policies.simgnn.alignment import align

def star_lb(g1, g2):
    l1, a1 = _as_arrays(g1.labels, g1.adjacency); l2, a2 = _as_arrays(g2.labels, g2.adjacency)
    if len(l1) > len(l2): l1, a1, l2, a2 = l2, a2, l1, a1
    p = _Problem(l1, a1, l2, a2)
    d1, d2 = p.a1.sum(1), p.a2.sum(1)
    sub = p.relabel + np.abs(d1[:, None] - d2[None, :]) / 2.0
    ins = 1.0 + d2 / 2.0
    r, c = linear_sum_assignment(sub - ins[None, :])
    return (sub - ins[None, :])[r, c].sum() + ins.sum()

pairs = [p for p in load_pairs(sys.argv[1]) if p.test][: int(sys.argv[2])]
c = collections.Counter()
for p in pairs:
    g1, g2 = p.graphs()
    al = align(g1, g2); lb = np.ceil(star_lb(g1, g2) - 1e-9)
    assert lb <= p.ged + 1e-9, (lb, p.ged)
    loose = al.upper > p.ged
    c[("loose" if loose else "exact", "lb=ged" if lb == p.ged else f"ged-lb={int(p.ged-lb)}" if p.ged - lb < 3 else "ged-lb>=3")] += 1
    c[("old_lb_gap", int(min(p.ged - al.lower, 5)))] += 1
for k, v in sorted(c.items(), key=str): print(k, v)
