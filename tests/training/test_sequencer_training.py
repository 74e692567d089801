import json

import numpy as np

from declutter.graphs.ged import graph_edit_distance
from declutter.policies.simgnn import SimGNN, SimGNNConfig
from declutter.training.sequencer import SequencerTrainConfig, train_sequencer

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
