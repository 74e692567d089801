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


def test_cross_messages_follow_the_mapping_and_keep_vertex_order_invariance(tmp_path):
    from dataclasses import replace

    import torch

    from declutter.policies.simgnn.alignment import align
    from declutter.policies.simgnn.modeling import batch_graphs, batch_mappings, graph_features

    cfg = replace(TINY, cross_messages=True)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        model = SimGNN(cfg).eval()
    s = model.similarity([G1], GOAL)
    perm = [0, 3, 2, 1]
    shuffled = _graph([G1.labels[p] for p in perm], [(perm.index(i), perm.index(j)) for i, j in G1.edges])
    assert np.allclose(model.similarity([shuffled], GOAL), s, atol=1e-6)
    # The messages reach the embeddings: without them the pair embeds otherwise.
    al = align(G1, GOAL)
    x1, x2 = encode_pair(G1, GOAL, cfg, alignment=al)
    g1, g2 = batch_graphs([x1], [G1.adjacency]), batch_graphs([x2], [GOAL.adjacency])
    mapping = batch_mappings([al], len(G1), len(GOAL))
    assert mapping.sum() == 3  # robot, 7 and 8 onto theirs; the non-target onto nothing
    with torch.no_grad():
        u1, _ = model.embed_pair(g1, g2, mapping)
        u1_alone, _ = model.embed_pair(g1, g2, torch.zeros_like(mapping))
    assert not torch.allclose(u1, u1_alone)
    model.save_pretrained(tmp_path / "m")
    assert SimGNN.from_pretrained(tmp_path / "m").config.cross_messages
    with pytest.raises(ValueError, match="mapping"):  # forgotten: a clear error, not a shape error
        model(g1, g2, torch.from_numpy(graph_features(G1, GOAL, cfg, al)[None]))
    with pytest.raises(ValueError, match="alignment_features"):
        replace(TINY, cross_messages=True, alignment_features=False, bound_skip=False)


def test_the_star_bound_joins_the_head_features():
    from dataclasses import replace

    from declutter.graphs.ged import star_lower_bound
    from declutter.policies.simgnn.modeling import graph_features

    cfg = replace(TINY, star_bound=True)
    f, plain = graph_features(G1, GOAL, cfg), graph_features(G1, GOAL, TINY)
    assert len(f) == cfg.graph_feature_dim == len(plain) + 2 and np.allclose(f[: len(plain)], plain)
    lb = star_lower_bound(G1.labels, G1.adjacency, GOAL.labels, GOAL.adjacency)
    assert f[-2] == pytest.approx(lb / 3.5) and f[-1] == pytest.approx(np.exp(-lb / 3.5))
    assert SimGNN(cfg).eval().similarity([G1], GOAL).shape == (1,)
