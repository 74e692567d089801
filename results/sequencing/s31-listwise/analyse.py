"""Held-out decisions: ties, gaps of the shipped model's misses, and the bound-only pick."""
import sys, collections, json
import numpy as np, torch
from declutter.policies.simgnn import SimGNN
from declutter.training.graph_pairs import load_pairs
from declutter.training.sequencer import _batch
from declutter.agents.sequencers.graph import ged_similarity
torch.set_num_threads(2)
model = SimGNN.from_pretrained(sys.argv[1])
pairs = [p for p in load_pairs(sys.argv[2]) if p.test]
preds, bound = [], []
col = model.config.bound_similarity_column
with torch.no_grad():
    for i in range(0, len(pairs), 256):
        g1, g2, extra, y = _batch(pairs[i:i+256], model.config, None, None)
        preds.append(torch.sigmoid(model(g1, g2, extra)).numpy()); bound.append(extra[:, col].numpy())
pred = np.concatenate(preds); bnd = np.concatenate(bound)
ged = np.array([p.ged for p in pairs])
dec = collections.defaultdict(list)
for k, p in enumerate(pairs):
    if p.removed is not None: dec[(p.scene, p.state)].append(k)
stats = collections.Counter(); gaps = collections.Counter(); sizes=[]
for key, ks in dec.items():
    if len(ks) < 2: continue
    ks = np.array(ks); g = ged[ks]; best = g.min()
    nbest = int((g == best).sum()); sizes.append(len(ks))
    stats['decisions'] += 1; stats['all_tied'] += int(nbest == len(ks))
    pick = ks[np.argmax(pred[ks])]; bpick = ks[np.argmax(bnd[ks])]
    ok = ged[pick] == best; stats['model_ok'] += int(ok); stats['bound_ok'] += int(ged[bpick] == best)
    if not ok: gaps[int(ged[pick] - best)] += 1
    # oracle of "second best": is best in model's top 2?
    top2 = ks[np.argsort(-pred[ks])[:2]]; stats['top2_ok'] += int((ged[top2] == best).any())
print(dict(stats), 'gaps', dict(gaps), 'mean cands', np.mean(sizes))
