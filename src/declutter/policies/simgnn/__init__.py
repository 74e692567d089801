"""SimGNN (Bai et al., WSDM 2019): learned graph similarity for the sequencer."""

from declutter.policies.simgnn.configuration import SimGNNConfig
from declutter.policies.simgnn.modeling import SimGNN, encode_pair

__all__ = ["SimGNN", "SimGNNConfig", "encode_pair"]
