import numpy as np
import pytest

from declutter.graphs.scene_graph import NON_TARGET, ROBOT, SceneGraph
from declutter.policies.simgnn import SimGNN, SimGNNConfig, encode_pair

TINY = SimGNNConfig(max_identities=6, gcn_dims=(8, 8, 4), tensor_neurons=4, bins=4, hidden=4)


def _graph(labels, edges):
    n = len(labels)
    a = np.zeros((n, n), bool)
    for i, j in edges:
        a[i, j] = a[j, i] = True
    return SceneGraph(list(range(-1, n - 1)), list(labels), a, np.zeros((n, 2)))


G1 = _graph([ROBOT, 7, 8, NON_TARGET], [(0, 1), (1, 2), (0, 3)])
GOAL = _graph([ROBOT, 7, 8], [(0, 1), (0, 2)])


def test_similarity_is_a_probability_and_invariant_to_vertex_order():
    model = SimGNN(TINY).eval()
    s = model.similarity([G1], GOAL)
    assert s.shape == (1,) and 0.0 < s[0] < 1.0
    perm = [0, 3, 2, 1]
    shuffled = _graph([G1.labels[p] for p in perm], [(perm.index(i), perm.index(j)) for i, j in G1.edges])
    assert np.allclose(model.similarity([shuffled], GOAL), s, atol=1e-6)


def test_equal_labels_share_one_slot():
    x1, x2 = encode_pair(G1, GOAL, TINY)
    assert (x1.argmax(1)[:3] == x2.argmax(1)).all()  # robot, 7, 8 line up
    assert x1[3].argmax() == 1  # the non-target slot


def test_too_many_identities_is_a_clear_error():
    big = _graph([ROBOT, *range(10)], [])
    with pytest.raises(ValueError, match="at most 6"):
        encode_pair(big, GOAL, TINY)


def test_checkpoint_round_trip_and_bad_files(tmp_path):
    model = SimGNN(TINY).eval()
    model.save_pretrained(tmp_path / "m")
    again = SimGNN.from_pretrained(tmp_path / "m")
    assert np.allclose(again.similarity([G1], GOAL), model.similarity([G1], GOAL))
    (tmp_path / "m" / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="corrupted"):
        SimGNN.from_pretrained(tmp_path / "m")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        SimGNN.from_pretrained(tmp_path / "missing")


def test_weights_of_another_architecture_are_refused(tmp_path):
    SimGNN(TINY).save_pretrained(tmp_path / "m")
    cfg = (tmp_path / "m" / "config.json").read_text().replace('"hidden": 4', '"hidden": 5')
    (tmp_path / "m" / "config.json").write_text(cfg)
    with pytest.raises(ValueError, match="do not fit"):
        SimGNN.from_pretrained(tmp_path / "m")
