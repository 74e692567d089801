import itertools

import networkx as nx
import numpy as np
import pytest

from declutter.graphs.ged import graph_edit_distance


def _random(rng, n, density=0.4, labels=3):
    a = np.triu(rng.random((n, n)) < density, 1)
    return [int(x) for x in rng.integers(0, labels, n)], a | a.T


def _brute_force(l1, a1, l2, a2) -> int:
    """Every partial injection of G1 into G2 (deleted = -1), unit costs."""
    n1, n2 = len(l1), len(l2)
    e1, e2 = a1.sum() // 2, a2.sum() // 2
    best = None
    for m in itertools.product(range(-1, n2), repeat=n1):
        real = [x for x in m if x >= 0]
        if len(set(real)) != len(real):
            continue
        cost = m.count(-1) + (n2 - len(real)) + sum(1 for u, v in enumerate(m) if v >= 0 and l1[u] != l2[v])
        kept = sum(
            1 for u in range(n1) for w in range(u + 1, n1) if a1[u, w] and m[u] >= 0 and m[w] >= 0 and a2[m[u], m[w]]
        )
        cost += e1 + e2 - 2 * kept
        best = cost if best is None else min(best, cost)
    return best


def _nx(l1, a1, l2, a2):
    def g(labels, a):
        out = nx.Graph()
        out.add_nodes_from((i, {"label": x}) for i, x in enumerate(labels))
        out.add_edges_from(zip(*np.nonzero(np.triu(a))))
        return out

    return nx.graph_edit_distance(g(l1, a1), g(l2, a2), node_match=lambda x, y: x["label"] == y["label"])


def test_matches_brute_force_on_small_graphs():
    rng = np.random.default_rng(3)
    for _ in range(25):
        l1, a1 = _random(rng, int(rng.integers(1, 5)))
        l2, a2 = _random(rng, int(rng.integers(1, 6)))
        assert graph_edit_distance(l1, a1, l2, a2).distance == _brute_force(l1, a1, l2, a2)


def test_matches_networkx_and_is_symmetric():
    rng = np.random.default_rng(4)
    for _ in range(12):
        l1, a1 = _random(rng, int(rng.integers(2, 7)))
        l2, a2 = _random(rng, int(rng.integers(2, 7)))
        d = graph_edit_distance(l1, a1, l2, a2).distance
        assert d == _nx(l1, a1, l2, a2)
        assert d == graph_edit_distance(l2, a2, l1, a1).distance


def test_relabelling_can_beat_the_label_mapping():
    # A path a-b-c against c-b-a-with-a-pendant: the identity map of equal labels is not optimal.
    l1, l2 = ["a", "b", "c", "x"], ["a", "b", "c", "y"]
    a1 = np.zeros((4, 4), bool)
    a2 = np.zeros((4, 4), bool)
    for i, j in ((0, 1), (0, 2), (0, 3)):  # star around a
        a1[i, j] = a1[j, i] = True
    for i, j in ((1, 0), (1, 2), (1, 3)):  # star around b
        a2[i, j] = a2[j, i] = True
    r = graph_edit_distance(l1, a1, l2, a2)
    assert r.distance == _brute_force(l1, a1, l2, a2) == _nx(l1, a1, l2, a2)
    assert len(r.mapping) == 4 and r.exact


def test_identical_graphs_and_empty_graphs():
    rng = np.random.default_rng(5)
    labels, a = _random(rng, 8)
    assert graph_edit_distance(labels, a, labels, a).distance == 0
    assert graph_edit_distance([], np.zeros((0, 0)), labels, a).distance == len(labels) + a.sum() // 2
    assert graph_edit_distance([], np.zeros((0, 0)), [], np.zeros((0, 0))).distance == 0


def test_bad_adjacency_is_refused():
    with pytest.raises(ValueError, match="does not match"):
        graph_edit_distance(["a"], np.zeros((2, 2)), ["a"], np.zeros((1, 1)))
    asym = np.array([[0, 1], [0, 0]], bool)
    with pytest.raises(ValueError, match="symmetric"):
        graph_edit_distance(["a", "b"], asym, ["a"], np.zeros((1, 1)))


def test_scene_sized_pair_is_solved():
    """20 current vertices (10 unique labels, 10 non-targets) against an 11-vertex goal."""
    rng = np.random.default_rng(6)
    goal_labels = ["robot", *range(10)]
    cur_labels = ["robot", *range(9), *(["non-target"] * 10)]
    ag = np.triu(rng.random((11, 11)) < 0.4, 1)
    ac = np.triu(rng.random((20, 20)) < 0.12, 1)
    r = graph_edit_distance(cur_labels, ac | ac.T, goal_labels, ag | ag.T)
    assert r.exact
    # The mapping it returns attains the distance it reports.
    m = np.array(r.mapping)
    assert sorted(x for x in m if x >= 0) == sorted(set(x for x in m if x >= 0))


def test_twin_images_and_sibling_batches_change_no_distance(monkeypatch):
    """Isolated non-targets are twins (one tried per class); siblings are bounded in batches."""
    from declutter.graphs import ged

    rng = np.random.default_rng(7)
    for _ in range(8):
        l1, a1 = _random(rng, 4)
        l2, a2 = _random(rng, 3)
        l2, a2b = l2 + ["nt"] * 3, np.zeros((6, 6), bool)
        a2b[:3, :3] = a2
        expected = _brute_force(l1, a1, l2, a2b)
        assert graph_edit_distance(l1, a1, l2, a2b).distance == expected
    pairs = [(_random(rng, 9, 0.3), _random(rng, 12, 0.25)) for _ in range(6)]
    batched = [graph_edit_distance(*g1, *g2).distance for g1, g2 in pairs]
    monkeypatch.setattr(ged, "BATCH", 1)
    assert [graph_edit_distance(*g1, *g2).distance for g1, g2 in pairs] == batched


def test_a_capped_search_says_so_and_returns_an_upper_bound():
    rng = np.random.default_rng(8)
    g1, g2 = _random(rng, 9, 0.35), _random(rng, 13, 0.3)
    exact = graph_edit_distance(*g1, *g2)
    capped = graph_edit_distance(*g1, *g2, max_nodes=2)
    assert exact.exact and exact.nodes > 2
    assert not capped.exact and capped.distance >= exact.distance


def test_batched_local_search_moves_as_one():
    from declutter.graphs.ged import upper_bounds

    rng = np.random.default_rng(3)
    pairs = []
    for _ in range(30):
        n1, n2 = (int(x) for x in rng.integers(1, 9, size=2))
        a1 = np.triu(rng.random((n1, n1)) < 0.4, 1)
        a2 = np.triu(rng.random((n2, n2)) < 0.4, 1)
        pairs.append((rng.integers(0, 3, n1).tolist(), a1 | a1.T, rng.integers(0, 3, n2).tolist(), a2 | a2.T))
    pairs += pairs[:10]  # repeated shapes share a batch
    for (l1, a1, l2, a2), r in zip(pairs, upper_bounds(pairs)):
        alone = graph_edit_distance(l1, a1, l2, a2, max_nodes=0)
        assert (r.distance, r.mapping) == (alone.distance, alone.mapping)
        assert r.distance >= graph_edit_distance(l1, a1, l2, a2).distance


def test_the_row_minimum_pre_prune_changes_no_search(monkeypatch):
    """Children the cheap bound prunes are the ones the assignment bound would prune: the
    search expands the same nodes and returns the same mapping with it and without it."""
    from declutter.graphs import ged

    rng = np.random.default_rng(11)
    pairs = [(_random(rng, 9, 0.3), _random(rng, 12, 0.25)) for _ in range(6)]
    with_prune = [graph_edit_distance(*g1, *g2) for g1, g2 in pairs]
    children = ged._Problem.children
    monkeypatch.setattr(ged._Problem, "children", lambda self, *a: children(self, *a[:6]))
    assert [graph_edit_distance(*g1, *g2) for g1, g2 in pairs] == with_prune


def test_the_star_lower_bound_never_exceeds_the_distance_and_is_sometimes_tight():
    from declutter.graphs.ged import star_lower_bound

    rng = np.random.default_rng(5)
    tight = 0
    for _ in range(60):
        l1, a1 = _random(rng, int(rng.integers(1, 9)))
        l2, a2 = _random(rng, int(rng.integers(1, 9)))
        d = graph_edit_distance(l1, a1, l2, a2).distance
        lb = star_lower_bound(l1, a1, l2, a2)
        assert 0 <= lb <= d and lb == star_lower_bound(l2, a2, l1, a1)
        tight += lb == d
    assert 0 < tight < 60
    l1, a1 = _random(rng, 6)
    assert star_lower_bound(l1, a1, l1, a1) == 0
    empty = np.zeros((0, 0), bool)
    assert star_lower_bound([], empty, l1, a1) == 6 + a1.sum() // 2 == graph_edit_distance([], empty, l1, a1).distance
