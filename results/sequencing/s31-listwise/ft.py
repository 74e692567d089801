"""Fine-tune the shipped SimGNN with the listwise term (session 31 experiment)."""
import sys, json
from pathlib import Path
import torch
from declutter.training.sequencer import SequencerTrainConfig, train_sequencer
torch.set_num_threads(int(sys.argv[6]) if len(sys.argv) > 6 else 2)
out = Path(sys.argv[1]); lr = float(sys.argv[2]); w = float(sys.argv[3]); tau = float(sys.argv[4]); ep = int(sys.argv[5])
cfg = SequencerTrainConfig(epochs=ep, lr=lr, rank_loss="listwise", rank_weight=w, rank_temperature=tau,
                           init_from="src/declutter/assets/weights/simgnn")
print(train_sequencer(Path("runs/seq30/data/pairs.jsonl"), out, cfg, progress=False))
