"""Pick agreement of a model on training scenes (fit) vs held-out ones."""
import sys
import torch
from declutter.policies.simgnn import SimGNN
from declutter.training.graph_pairs import load_pairs
from declutter.training.sequencer import evaluate_pairs
torch.set_num_threads(2)
m = SimGNN.from_pretrained(sys.argv[1])
pairs = load_pairs(sys.argv[2])
lo, hi = int(sys.argv[3]), int(sys.argv[4])
tr = [p for p in pairs if not p.test and lo <= p.scene < hi]
print('train scenes', lo, hi, evaluate_pairs(m, tr))
