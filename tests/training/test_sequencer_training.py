import json

import numpy as np
import pytest
import torch

from declutter.graphs.ged import graph_edit_distance
from declutter.policies.simgnn import SimGNN, SimGNNConfig
from declutter.training.sequencer import SequencerTrainConfig, listwise_loss, train_sequencer

TINY = SimGNNConfig(max_identities=6, gcn_dims=(8, 8, 4), tensor_neurons=4, bins=4, hidden=4)


def _write_pairs(path, scenes=12, seed=0):
    """Random labelled graph pairs with exact GED labels, grouped like scene decisions."""
    rng = np.random.default_rng(seed)
    with path.open("w") as f:
        for scene in range(scenes):
            goal_n = int(rng.integers(2, 5))
            goal_labels = ["robot", *range(goal_n)]
            ag = np.triu(rng.random((goal_n + 1,) * 2) < 0.5, 1)
            ag = ag | ag.T
            pairs = []
            for removed in [None, 0, 1, 2]:
                n = int(rng.integers(2, 7))
                labels = [
                    "robot",
                    *[int(x) if x < goal_n else "non-target" for x in rng.integers(0, goal_n + 2, n - 1)],
                ]
                a = np.triu(rng.random((n, n)) < 0.4, 1)
                a = a | a.T
                d = graph_edit_distance(labels, a, goal_labels, ag).distance
                edges = [list(e) for e in zip(*np.nonzero(np.triu(a)))]
                goal_edges = [list(e) for e in zip(*np.nonzero(np.triu(ag)))]
                pairs.append(
                    {
                        "labels1": labels,
                        "edges1": [[int(i), int(j)] for i, j in edges],
                        "labels2": goal_labels,
                        "edges2": [[int(i), int(j)] for i, j in goal_edges],
                        "ged": d,
                        "scene": scene,
                        "state": 0,
                        "removed": removed,
                    }
                )
            f.write(json.dumps({"scene": scene, "pairs": pairs}) + "\n")


def test_train_resume_and_determinism(tmp_path):
    data = tmp_path / "pairs.jsonl"
    _write_pairs(data)
    cfg = SequencerTrainConfig(epochs=3, batch_size=8)
    r = train_sequencer(data, tmp_path / "a", cfg, TINY, progress=False, stop_after=2)  # "killed" after 2
    assert np.isfinite(r["mse"]) and r["pairs"] == 20  # scenes 0-4 are held out, 4 pairs each
    assert not (tmp_path / "a" / "model").exists()
    # Resume to epoch 3 from the checkpoint; a run straight to 3 must give the same weights.
    train_sequencer(data, tmp_path / "a", cfg, TINY, progress=False)
    train_sequencer(data, tmp_path / "b", cfg, TINY, progress=False)
    a = SimGNN.from_pretrained(tmp_path / "a" / "model").state_dict()
    b = SimGNN.from_pretrained(tmp_path / "b" / "model").state_dict()
    assert all(np.allclose(a[k].numpy(), b[k].numpy()) for k in a)
    log = (tmp_path / "a" / "log.csv").read_text().splitlines()
    assert log[0].startswith("epoch") and [row.split(",")[0] for row in log[1:]] == ["1", "2", "3"]


def _similarity_logit(ged, size):
    p = torch.exp(-ged / size)
    return torch.log(p) - torch.log1p(-p)


def test_listwise_loss_prefers_the_exact_best_candidate():
    ged = torch.tensor([3.0, 4.0, 5.0, 2.0, 2.0])
    size = torch.full((5,), 10.0)
    group = torch.tensor([0, 0, 0, 1, 1])
    right = _similarity_logit(ged, size)  # predicted distances equal the true ones
    wrong = _similarity_logit(torch.tensor([5.0, 4.0, 3.0, 2.0, 2.0]), size)  # group 0 reversed
    lr, lw = listwise_loss(right, ged, size, group, 0.5), listwise_loss(wrong, ged, size, group, 0.5)
    assert lr < lw
    # Group 1's two candidates tie: equal predictions are the best it can do, log 2.
    tie = listwise_loss(right[3:], ged[3:], size[3:], group[3:], 0.5)
    assert tie == pytest.approx(np.log(2), abs=1e-5)
    # A group of one candidate has nothing to rank.
    assert listwise_loss(right[:1], ged[:1], size[:1], group[:1], 0.5) == 0.0


def test_listwise_fine_tune_starts_from_given_weights(tmp_path):
    data = tmp_path / "pairs.jsonl"
    _write_pairs(data)
    train_sequencer(data, tmp_path / "a", SequencerTrainConfig(epochs=1, batch_size=8), TINY, progress=False)
    cfg = SequencerTrainConfig(
        epochs=1, batch_size=8, lr=1e-9, rank_loss="listwise", rank_weight=1.0, init_from=str(tmp_path / "a" / "model")
    )
    r = train_sequencer(data, tmp_path / "b", cfg, progress=False)
    assert np.isfinite(r["mse"])
    a = SimGNN.from_pretrained(tmp_path / "a" / "model").state_dict()
    b = SimGNN.from_pretrained(tmp_path / "b" / "model").state_dict()
    # A learning rate of 1e-9 leaves the starting weights (not a fresh initialisation) in place.
    assert all(np.allclose(a[k].numpy(), b[k].numpy(), atol=1e-6) for k in a)


def test_bad_rank_settings_are_refused():
    with pytest.raises(ValueError, match="rank_loss"):
        SequencerTrainConfig(rank_loss="hinge")
    with pytest.raises(ValueError, match="rank_temperature"):
        SequencerTrainConfig(rank_loss="listwise", rank_temperature=0.0)
