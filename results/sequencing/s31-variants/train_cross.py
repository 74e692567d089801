"""Train SimGNN (the shipped recipe) with or without cross messages on a pairs file."""
import sys
from pathlib import Path
import torch
from declutter.policies.simgnn import SimGNNConfig
from declutter.training.sequencer import SequencerTrainConfig, train_sequencer
torch.set_num_threads(1)
data, out, cross, epochs = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == "1", int(sys.argv[4])
print(train_sequencer(data, out, SequencerTrainConfig(epochs=epochs), SimGNNConfig(cross_messages=cross), progress=False))
