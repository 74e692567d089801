"""Train SimGNN (the shipped recipe) on a pairs file with config overrides: key=value ..."""
import sys
from pathlib import Path
import torch
from declutter.policies.simgnn import SimGNNConfig
from declutter.training.sequencer import SequencerTrainConfig, train_sequencer
torch.set_num_threads(1)
data, out, epochs = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3])
kw = {k: v == "1" for k, v in (a.split("=") for a in sys.argv[4:])}
print(train_sequencer(data, out, SequencerTrainConfig(epochs=epochs), SimGNNConfig(**kw), progress=False))
