"""What a quick vertex mapping says about a graph pair, as SimGNN input features.

The exact solver's first upper bound (equal labels onto each other, improved by swap local
search, no branching) takes well under a millisecond and equals the exact GED on more than
half of our held-out scene pairs (59 %). SimGNN sees its cost, a cheap lower bound, and per vertex what the
mapping does to it; the network learns how far the exact distance lies below the bound.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from declutter.graphs.ged import GEDResult, graph_edit_distance, star_lower_bound, upper_bounds
from declutter.graphs.scene_graph import SceneGraph

NODE_FEATURES = 4  # relabelled, unmapped, edges kept, edges lost
PAIR_FEATURES = 4  # upper and lower bound, as distances and as similarities
STAR_FEATURES = 2  # the star lower bound, as a distance and as a similarity


@dataclass(frozen=True)
class Alignment:
    upper: float  # the mapping's edit cost: an upper bound on the GED
    lower: float  # label multisets and edge counts: no mapping does better
    nodes1: np.ndarray  # (n1, NODE_FEATURES)
    nodes2: np.ndarray  # (n2, NODE_FEATURES)
    image: np.ndarray | None = None  # (n1,) the mapping: the vertex of g2 each of g1's goes to, -1 none

    def pair_features(self, n1: int, n2: int) -> np.ndarray:
        half = max((n1 + n2) / 2.0, 1.0)
        u, lo = self.upper / half, self.lower / half
        return np.array([u, lo, np.exp(-u), np.exp(-lo)], dtype=np.float32)


def _vertex_features(a: np.ndarray, b: np.ndarray, labels_a, labels_b, image: np.ndarray) -> np.ndarray:
    """Per vertex of ``a``: relabelled, unmapped, kept and lost edges under ``image`` (-1: none)."""
    p = np.zeros((len(a), len(b)), dtype=np.float32)
    mapped = image >= 0
    p[np.flatnonzero(mapped), image[mapped]] = 1.0
    kept = (a * (p @ b @ p.T)).sum(1)
    relabelled = np.array(
        [m >= 0 and labels_a[v] != labels_b[m] for v, m in enumerate(image)], dtype=np.float32
    ).reshape(-1)
    out = np.zeros((len(a), NODE_FEATURES), dtype=np.float32)
    out[:, 0] = relabelled
    out[:, 1] = ~mapped
    out[:, 2] = kept / 5.0
    out[:, 3] = (a.sum(1) - kept) / 5.0
    return out


def star_features(g1: SceneGraph, g2: SceneGraph) -> np.ndarray:
    """The star lower bound (``graphs.ged.star_lower_bound``, one assignment), as a distance
    and as a similarity: tighter than :attr:`Alignment.lower`."""
    half = max((len(g1) + len(g2)) / 2.0, 1.0)
    s = star_lower_bound(g1.labels, g1.adjacency, g2.labels, g2.adjacency) / half
    return np.array([s, np.exp(-s)], dtype=np.float32)


def align(g1: SceneGraph, g2: SceneGraph) -> Alignment:
    """The pair's quick mapping (``graph_edit_distance(..., max_nodes=0)``) and its features."""
    r = graph_edit_distance(g1.labels, g1.adjacency, g2.labels, g2.adjacency, max_nodes=0)
    return _alignment(g1, g2, r)


def align_all(graphs: list[SceneGraph], goal: SceneGraph) -> list[Alignment]:
    """:func:`align` of each graph against ``goal``; the removals of one scene share one
    vectorised local search (``graphs.ged.upper_bounds``), three times faster than one by one."""
    results = upper_bounds([(g.labels, g.adjacency, goal.labels, goal.adjacency) for g in graphs])
    return [_alignment(g, goal, r) for g, r in zip(graphs, results)]


def _alignment(g1: SceneGraph, g2: SceneGraph, r: GEDResult) -> Alignment:
    a1 = np.asarray(g1.adjacency, dtype=np.float32)
    a2 = np.asarray(g2.adjacency, dtype=np.float32)
    image = np.array(r.mapping, dtype=np.int64).reshape(-1)
    inverse = np.full(len(g2), -1, dtype=np.int64)
    inverse[image[image >= 0]] = np.flatnonzero(image >= 0)
    c1, c2 = Counter(map(str, g1.labels)), Counter(map(str, g2.labels))
    lower = max(len(g1), len(g2)) - sum((c1 & c2).values()) + abs(a1.sum() - a2.sum()) / 2
    return Alignment(
        float(r.distance),
        float(lower),
        _vertex_features(a1, a2, g1.labels, g2.labels, image),
        _vertex_features(a2, a1, g2.labels, g1.labels, inverse),
        image,
    )
