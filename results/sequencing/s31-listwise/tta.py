"""Pick agreement when logits are averaged over K random slot permutations (test-time)."""
import sys, collections
import numpy as np, torch
from declutter.policies.simgnn import SimGNN
from declutter.training.graph_pairs import load_pairs
from declutter.training.sequencer import _batch
torch.set_num_threads(2)
model = SimGNN.from_pretrained(sys.argv[1]); model.eval()
pairs = [p for p in load_pairs(sys.argv[2]) if p.test]
K = int(sys.argv[3])
ged = np.array([p.ged for p in pairs])
dec = collections.defaultdict(list)
for k, p in enumerate(pairs):
    if p.removed is not None: dec[(p.scene, p.state)].append(k)
def agree(score):
    ok=[]
    for ks in dec.values():
        if len(ks)<2: continue
        ks=np.array(ks); ok.append(ged[ks[np.argmax(score[ks])]]==ged[ks].min())
    return np.mean(ok)
al = {}
runs = []
with torch.no_grad():
    for r in range(K):
        rng = np.random.default_rng([7, r]) if r else None
        out=[]
        for i in range(0, len(pairs), 256):
            g1, g2, extra, y = _batch(pairs[i:i+256], model.config, rng, al)
            out.append(model(g1, g2, extra).numpy())
        runs.append(np.concatenate(out))
        print(r, 'single', agree(runs[-1]), 'avg', agree(np.mean(runs, 0)), flush=True)
