import numpy as np

from declutter.graphs.ged import graph_edit_distance
from declutter.graphs.scene_graph import NON_TARGET, ROBOT, SceneGraph
from declutter.policies.simgnn.alignment import NODE_FEATURES, align


def _random_graph(rng, n, labels):
    a = np.triu(rng.random((n, n)) < 0.3, 1)
    a = a | a.T
    return SceneGraph(list(range(-1, n - 1)), [ROBOT, *rng.choice(labels, n - 1).tolist()], a, np.zeros((n, 2)))


def test_bounds_bracket_the_exact_distance():
    rng = np.random.default_rng(0)
    tight = 0
    for _ in range(40):
        g1 = _random_graph(rng, int(rng.integers(2, 8)), [NON_TARGET, 1, 2, 3])
        g2 = _random_graph(rng, int(rng.integers(2, 8)), [1, 2, 3, 4])
        al = align(g1, g2)
        exact = graph_edit_distance(g1.labels, g1.adjacency, g2.labels, g2.adjacency).distance
        assert al.lower <= exact <= al.upper
        tight += al.upper == exact
    assert tight > 10  # the local search often finds the optimum itself


def test_node_features_say_what_the_mapping_does():
    a = np.zeros((3, 3), bool)
    a[0, 1] = a[1, 0] = True
    g1 = SceneGraph([-1, 0, 1], [ROBOT, 7, NON_TARGET], a, np.zeros((3, 2)))
    g2 = SceneGraph([-1, 0], [ROBOT, 7], a[:2, :2], np.zeros((2, 2)))
    al = align(g1, g2)
    assert al.upper == 1 and al.lower == 1  # delete the non-target
    assert al.nodes1.shape == (3, NODE_FEATURES) and al.nodes2.shape == (2, NODE_FEATURES)
    assert al.nodes1[2, 1] == 1 and al.nodes1[:2, 1].sum() == 0  # only the non-target is unmapped
    assert np.allclose(al.nodes1[:2, 2], 0.2) and np.allclose(al.nodes2[:, 2], 0.2)  # the kept edge
    assert np.allclose(al.pair_features(3, 2)[:2], 1 / 2.5)


def test_scorer_scores_interchangeable_removals_once(tmp_path):
    from declutter.agents.sequencers.simgnn import SimGNNScorer
    from declutter.policies.simgnn import SimGNN, SimGNNConfig

    SimGNN(SimGNNConfig(max_identities=6, gcn_dims=(8, 8, 4), tensor_neurons=4, bins=4, hidden=4)).save_pretrained(
        tmp_path / "m"
    )
    scorer = SimGNNScorer(tmp_path / "m")
    rng = np.random.default_rng(1)
    goal = _random_graph(rng, 5, [1, 2, 3, 4])
    graphs = [_random_graph(rng, 6, [NON_TARGET, 1, 2]) for _ in range(3)]
    graphs = [graphs[0], graphs[1], graphs[0], graphs[2], graphs[1]]
    s = scorer.similarity(graphs, goal)
    assert s[0] == s[2] and s[1] == s[4]
    assert np.allclose(s, scorer.model.similarity(graphs, goal), atol=1e-6)


def test_batched_alignment_equals_one_by_one():
    from declutter.policies.simgnn.alignment import align_all

    rng = np.random.default_rng(2)
    goal = _random_graph(rng, 6, [1, 2, 3, 4])
    graphs = [_random_graph(rng, 7, [NON_TARGET, 1, 2, 3]) for _ in range(6)] + [_random_graph(rng, 4, [1, 2])]
    for one, many in zip((align(g, goal) for g in graphs), align_all(graphs, goal)):
        assert (one.upper, one.lower) == (many.upper, many.lower)
        assert np.array_equal(one.nodes1, many.nodes1) and np.array_equal(one.nodes2, many.nodes2)


def test_configs_saved_before_the_alignment_features_load_without_them():
    from declutter.policies.simgnn import SimGNNConfig

    old = {"max_identities": 24, "gcn_dims": [64, 64, 32], "tensor_neurons": 16, "bins": 16, "hidden": 32}
    cfg = SimGNNConfig.from_dict(old)
    assert not cfg.alignment_features and not cfg.bound_skip
    assert SimGNNConfig.from_dict(SimGNNConfig().to_dict()) == SimGNNConfig()


def test_scorer_runs_on_one_thread_and_leaves_the_process_its_threads(tmp_path, monkeypatch):
    import torch

    from declutter.agents.sequencers.simgnn import SimGNNScorer
    from declutter.policies.simgnn import SimGNN, SimGNNConfig

    SimGNN(SimGNNConfig(max_identities=6, gcn_dims=(8, 8, 4), tensor_neurons=4, bins=4, hidden=4)).save_pretrained(
        tmp_path / "m"
    )
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        scorer = SimGNNScorer(tmp_path / "m")
        seen = []
        original = scorer.model.similarity
        monkeypatch.setattr(scorer.model, "similarity", lambda *a: seen.append(torch.get_num_threads()) or original(*a))
        rng = np.random.default_rng(3)
        scorer.similarity([_random_graph(rng, 5, [1, 2])], _random_graph(rng, 4, [1, 2]))
        assert seen == [1] and torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
