"""For the shipped model's misses: how loose the bound is on the best and on the picked candidate."""
import sys, collections
import numpy as np, torch
from declutter.policies.simgnn import SimGNN
from declutter.training.graph_pairs import load_pairs
from declutter.training.sequencer import _batch
torch.set_num_threads(1)
model = SimGNN.from_pretrained(sys.argv[1]); model.eval()
pairs = [p for p in load_pairs(sys.argv[2]) if p.test]
al = {}
pred = []
with torch.no_grad():
    for i in range(0, len(pairs), 256):
        g1, g2, extra, y, m = _batch(pairs[i:i+256], model.config, None, al)
        pred.append(model(g1, g2, extra, m).numpy())
pred = np.concatenate(pred)
ub = np.array([al[id(p)].upper for p in pairs]); lb = np.array([al[id(p)].lower for p in pairs])
ged = np.array([p.ged for p in pairs])
dec = collections.defaultdict(list)
for k, p in enumerate(pairs):
    if p.removed is not None: dec[(p.scene, p.state)].append(k)
c = collections.Counter()
for ks in dec.values():
    if len(ks) < 2: continue
    ks = np.array(ks); best = ged[ks].min(); pick = ks[np.argmax(pred[ks])]
    bests = ks[ged[ks] == best]
    loose_best = all(ub[b] > ged[b] for b in bests)
    key = ("ok" if ged[pick] == best else "miss", "best-bound-loose" if loose_best else "best-bound-exact", "pick-bound-loose" if ub[pick] > ged[pick] else "pick-bound-exact")
    c[key] += 1
    c[("all", "ub-exact")] += int((ub[ks] == ged[ks]).all())
for k, v in sorted(c.items()): print(k, v)
