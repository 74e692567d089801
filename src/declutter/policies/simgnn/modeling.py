"""SimGNN in PyTorch: GCN node embeddings, attention pooling, a neural tensor network and a
histogram of pairwise node similarities, regressing exp(-normalised GED).

Vertex labels are goal identities, whose numbers mean nothing by themselves; what matters is
which vertices of the two graphs share one. :func:`encode_pair` therefore gives each pair its
own one-hot slots: robot, non-target, then the goal objects in the goal graph's vertex order
(a random permutation of the slots in training, so no slot is special).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from declutter.graphs.scene_graph import NON_TARGET, ROBOT, SceneGraph
from declutter.policies.pretrained import Pretrained
from declutter.policies.simgnn.alignment import Alignment, align, align_all, star_features
from declutter.policies.simgnn.configuration import SimGNNConfig


def encode_pair(
    g1: SceneGraph,
    g2: SceneGraph,
    cfg: SimGNNConfig,
    rng: np.random.Generator | None = None,
    alignment: Alignment | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One-hot features (n1, F) and (n2, F) for a pair; slots shared by equal labels.
    ``alignment``: the pair's :func:`align`, if already computed."""
    if cfg.alignment_features and alignment is None:
        alignment = align(g1, g2)
    others = [x for x in list(g2.labels) + list(g1.labels) if x not in (ROBOT, NON_TARGET)]
    distinct = list(dict.fromkeys(others))
    if len(distinct) > cfg.max_identities:
        raise ValueError(
            f"graph pair names {len(distinct)} distinct objects; this SimGNN was built for at most "
            f"{cfg.max_identities} (retrain with a larger max_identities)"
        )
    slots = rng.permutation(cfg.max_identities)[: len(distinct)] if rng is not None else np.arange(len(distinct))
    slot = {ROBOT: 0, NON_TARGET: 1, **{x: 2 + int(s) for x, s in zip(distinct, slots)}}

    def feats(g: SceneGraph, other: SceneGraph, aligned: np.ndarray | None) -> np.ndarray:
        x = np.zeros((len(g), cfg.in_features), dtype=np.float32)
        x[np.arange(len(g)), [slot[lab] for lab in g.labels]] = 1.0
        k = cfg.max_identities + 2
        if cfg.structure_features:
            other_labels = set(other.labels)
            deg = g.adjacency.sum(1)
            x[:, k] = [lab in other_labels and lab != NON_TARGET for lab in g.labels]
            x[:, k + 1] = deg / 5.0
            x[:, k + 2] = deg == 0
        if cfg.alignment_features:
            x[:, k + cfg.structure_dim :] = aligned
        return x

    nodes1, nodes2 = (alignment.nodes1, alignment.nodes2) if alignment is not None else (None, None)
    return feats(g1, g2, nodes1), feats(g2, g1, nodes2)


def graph_features(
    g1: SceneGraph, g2: SceneGraph, cfg: SimGNNConfig | None = None, alignment: Alignment | None = None
) -> np.ndarray:
    """Sizes of the pair, which any edit distance starts from: vertices, edges, shared labels;
    with ``alignment_features``, the bounds of the pair's :func:`align`."""
    cfg = cfg or SimGNNConfig()
    parts = []
    if cfg.graph_features:
        shared = len(set(g1.labels) & set(g2.labels) - {NON_TARGET})
        e1, e2 = g1.adjacency.sum() / 2, g2.adjacency.sum() / 2
        parts += [len(g1) / 20, len(g2) / 20, e1 / 40, e2 / 40, shared / 20]
    if cfg.alignment_features:
        alignment = alignment or align(g1, g2)
        parts += alignment.pair_features(len(g1), len(g2)).tolist()
        if cfg.star_bound:
            parts += star_features(g1, g2).tolist()
    return np.array(parts, dtype=np.float32)


def batch_mappings(alignments: list[Alignment], n1: int, n2: int) -> torch.Tensor:
    """(B, n1, n2) 0/1: vertex i of the first graph maps onto vertex j of the second, padded
    to the batch's graph sizes."""
    p = torch.zeros(len(alignments), n1, n2)
    for b, al in enumerate(alignments):
        if al is None or al.image is None:
            raise ValueError("cross_messages need each pair's alignment mapping (Alignment.image)")
        rows = np.flatnonzero(al.image >= 0)
        p[b, torch.from_numpy(rows), torch.from_numpy(al.image[rows])] = 1.0
    return p


def batch_graphs(features: list[np.ndarray], adjacency: list[np.ndarray]):
    """Pad to one batch: X (B, N, F), normalised A-hat (B, N, N), node mask (B, N)."""
    b, n = len(features), max(len(x) for x in features)
    f = features[0].shape[1]
    x = torch.zeros(b, n, f)
    a = torch.zeros(b, n, n)
    mask = torch.zeros(b, n)
    for i, (xi, ai) in enumerate(zip(features, adjacency)):
        k = len(xi)
        x[i, :k] = torch.from_numpy(xi)
        a[i, :k, :k] = torch.from_numpy(np.asarray(ai, dtype=np.float32)) + torch.eye(k)
        mask[i, :k] = 1.0
    deg = a.sum(-1).clamp(min=1.0)
    inv = deg.pow(-0.5) * mask
    return x, inv[:, :, None] * a * inv[:, None, :], mask


class SimGNN(Pretrained, nn.Module):
    model_type = "simgnn"
    config_class = SimGNNConfig

    def __init__(self, config: SimGNNConfig | None = None):
        super().__init__()
        self.config = cfg = config or SimGNNConfig()
        dims = (cfg.in_features, *cfg.gcn_dims)
        self.gcn = nn.ModuleList(nn.Linear(a, b) for a, b in zip(dims[:-1], dims[1:]))
        if cfg.cross_messages:
            self.cross = nn.ModuleList(nn.Linear(a, b, bias=False) for a, b in zip(dims[:-1], dims[1:]))
        d = cfg.gcn_dims[-1]
        self.attention = nn.Linear(d, d, bias=False)
        self.ntn_w = nn.Parameter(torch.empty(cfg.tensor_neurons, d, d))
        self.ntn_v = nn.Linear(2 * d, cfg.tensor_neurons)
        nn.init.xavier_uniform_(self.ntn_w)
        self.head = nn.Sequential(
            nn.Linear(cfg.tensor_neurons + cfg.bins + cfg.graph_feature_dim, cfg.hidden),
            nn.ReLU(),
            nn.Linear(cfg.hidden, cfg.hidden // 2),
            nn.ReLU(),
            nn.Linear(cfg.hidden // 2, 1),
        )

    def embed(self, x, a, mask):
        for i, layer in enumerate(self.gcn):
            x = a @ layer(x)
            if i < len(self.gcn) - 1:
                x = torch.relu(x)
        return x * mask[..., None]

    def embed_pair(self, g1, g2, mapping):
        """Both graphs' GCN layers, each vertex also told its mapped partner's features."""
        (x1, a1, m1), (x2, a2, m2) = g1, g2
        for i, (layer, cross) in enumerate(zip(self.gcn, self.cross)):
            y1 = a1 @ layer(x1) + mapping @ cross(x2)
            y2 = a2 @ layer(x2) + mapping.transpose(1, 2) @ cross(x1)
            x1, x2 = (torch.relu(y1), torch.relu(y2)) if i < len(self.gcn) - 1 else (y1, y2)
        return x1 * m1[..., None], x2 * m2[..., None]

    def pool(self, u, mask):
        mean = u.sum(1) / mask.sum(1, keepdim=True).clamp(min=1.0)
        context = torch.tanh(self.attention(mean))  # (B, d)
        weights = torch.sigmoid((u * context[:, None, :]).sum(-1)) * mask  # (B, N)
        return (weights[..., None] * u).sum(1)

    def histogram(self, u1, m1, u2, m2):
        """Normalised histogram of the sigmoid node-pair similarities (no gradient, as in SimGNN)."""
        s = torch.sigmoid(u1 @ u2.transpose(1, 2)).detach()  # (B, N1, N2)
        valid = (m1[:, :, None] * m2[:, None, :]).flatten(1)
        bins = self.config.bins
        idx = (s.flatten(1) * bins).long().clamp(0, bins - 1)
        h = torch.zeros(len(s), bins).scatter_add_(1, idx, valid)
        return h / h.sum(1, keepdim=True).clamp(min=1.0)

    def forward(self, g1, g2, extra=None, mapping=None):
        """``g1``, ``g2``: (X, A-hat, mask) batches from :func:`batch_graphs`; ``extra``: (B, 5)
        :func:`graph_features` when the config uses them; ``mapping``: :func:`batch_mappings`,
        with ``cross_messages``. Returns logits (B,)."""
        if self.config.cross_messages:
            if mapping is None:
                raise ValueError("this SimGNN passes messages across the pair: pass mapping=batch_mappings(...)")
            u1, u2 = self.embed_pair(g1, g2, mapping)
        else:
            u1, u2 = self.embed(*g1), self.embed(*g2)
        h1, h2 = self.pool(u1, g1[2]), self.pool(u2, g2[2])
        bilinear = torch.einsum("bi,kij,bj->bk", h1, self.ntn_w, h2)
        ntn = torch.relu(bilinear + self.ntn_v(torch.cat([h1, h2], dim=1)))
        parts = [ntn, self.histogram(u1, g1[2], u2, g2[2])]
        if self.config.graph_feature_dim:
            if extra is None:
                raise ValueError("this SimGNN uses graph features: pass extra=graph_features(...) per pair")
            parts.append(extra)
        out = self.head(torch.cat(parts, dim=1)).squeeze(-1)
        if self.config.bound_skip:
            # The similarity of the alignment's upper bound, as a logit.
            s = extra[:, self.config.bound_similarity_column].clamp(1e-4, 1 - 1e-4)
            out = out + torch.log(s) - torch.log1p(-s)
        return out

    @torch.no_grad()
    def similarity(self, graphs: list[SceneGraph], goal: SceneGraph) -> np.ndarray:
        if not graphs:
            return np.zeros(0)
        cfg = self.config
        aligned = align_all(graphs, goal) if cfg.alignment_features else [None] * len(graphs)
        pairs = [encode_pair(g, goal, cfg, alignment=al) for g, al in zip(graphs, aligned)]
        g1 = batch_graphs([p[0] for p in pairs], [g.adjacency for g in graphs])
        g2 = batch_graphs([p[1] for p in pairs], [goal.adjacency] * len(graphs))
        extra = torch.from_numpy(np.stack([graph_features(g, goal, cfg, al) for g, al in zip(graphs, aligned)]))
        mapping = batch_mappings(aligned, g1[0].shape[1], g2[0].shape[1]) if cfg.cross_messages else None
        return torch.sigmoid(self(g1, g2, extra, mapping)).numpy().astype(float)
