"""Exact graph edit distance with unit costs, by depth-first branch and bound.

Costs: inserting or deleting a vertex or an edge costs 1, relabelling a vertex costs 1, edges
carry no labels. ``networkx.graph_edit_distance`` computes the same quantity but is far too slow
for our 21-vertex scenes; mapping equal labels onto each other is only an upper bound.

The search assigns the vertices of the first graph one at a time to an unused vertex of the
second or to deletion. Every node is bounded from below by an optimal assignment (Hungarian,
``scipy.optimize.linear_sum_assignment``) of the remaining vertices whose costs count the edges
to already-mapped vertices exactly and the edges among the remaining ones by half their degree
difference (each such edge is seen from both ends), which is admissible. The same assignment
completed into a full mapping gives an upper bound at every node, so good solutions appear
early and most of the tree is pruned. Siblings at the top of the stack are expanded together
(``BATCH``): their children's bounds are one vectorised computation, which is where numpy's
per-call overhead went, and the search stays exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass(frozen=True)
class GEDResult:
    distance: int
    mapping: tuple[int, ...]  # vertex i of the first graph -> vertex of the second, or -1 (deleted)
    nodes: int  # search nodes expanded
    exact: bool  # False only when ``max_nodes`` stopped the search: distance is then an upper bound


def _as_arrays(labels, adjacency) -> tuple[list, np.ndarray]:
    a = np.asarray(adjacency, dtype=bool)
    n = len(labels)
    if a.shape != (n, n):
        raise ValueError(f"adjacency of shape {a.shape} does not match {n} vertex labels")
    if (a != a.T).any():
        raise ValueError("adjacency must be symmetric (undirected graph)")
    a = a.copy()
    np.fill_diagonal(a, False)
    return list(labels), a


class _Problem:
    """A pair oriented so that the first graph is the smaller: some optimal mapping then deletes
    none of its vertices (mapping a deleted vertex onto an inserted one never costs more), so
    the search only chooses images, never deletions."""

    def __init__(self, labels1, a1, labels2, a2):
        codes: dict = {}
        self.l1 = np.array([codes.setdefault(x, len(codes)) for x in labels1], dtype=np.int64)
        self.l2 = np.array([codes.setdefault(x, len(codes)) for x in labels2], dtype=np.int64)
        self.a1, self.a2 = a1.astype(np.float64), a2.astype(np.float64)
        self.n1, self.n2 = len(labels1), len(labels2)
        assert self.n1 <= self.n2
        self.relabel = (self.l1[:, None] != self.l2[None, :]).astype(np.float64)
        self.e1, self.e2 = int(a1.sum()) // 2, int(a2.sum()) // 2
        # Twins of the second graph (same label, same neighbours) are interchangeable images: the
        # search tries only the first unused one of each class. Isolated non-targets are the
        # common case.
        classes: dict = {}
        self.twin = np.array(
            [classes.setdefault((int(self.l2[v]), a2[v].tobytes()), len(classes)) for v in range(self.n2)]
        )

    def cost(self, mapping: np.ndarray) -> int:
        """Exact edit cost of a complete injective mapping of the first graph into the second."""
        return int(self.costs(np.asarray(mapping)[None])[0])

    def costs(self, mappings: np.ndarray) -> np.ndarray:
        """:meth:`cost` of each row of ``mappings`` (m, n1)."""
        vertex = (self.n2 - self.n1) + self.relabel[np.arange(self.n1)[None, :], mappings].sum(1)
        kept = (self.a1[None] * self.a2[mappings[:, :, None], mappings[:, None, :]]).sum((1, 2)) // 2
        return vertex + self.e1 + self.e2 - 2 * kept

    def children(self, u, mapped, images, rest, free, first, budget=None):
        """Every child of a batch of nodes at one depth: node ``b`` has mapped ``mapped`` (the
        same vertices for all) onto ``images[b]`` and leaves ``free[b]`` unused; its children
        give ``u`` the image ``free[b, j]`` for every ``j`` with ``first[b, j]``.

        Returns, per child: its node, the cost ``u``'s image adds, a lower bound on completing
        the rest after it, and the assignment of ``rest`` attaining that bound. The bound
        assigns the remaining vertices to the unused ones (rectangular Hungarian): edges to
        mapped vertices are counted exactly, edges among the remaining ones by half their
        degree difference; unused vertices left over are inserted with their edges. All its
        terms are halves of integers, so batching changes no value.

        ``budget[b]``: what a completion of node ``b`` must cost less than to improve on the best
        known. Children whose row-minimum bound (at most the assignment's) already spends it are
        left out before their assignment is solved: the search would prune them anyway.
        """
        a1, a2 = self.a1, self.a2
        s = free.shape[1]
        r = len(rest)
        to_img = a2[free[:, :, None], images[:, None, :]]  # (b, s, k) edges to the images
        step = self.relabel[u, free] + np.abs(a1[u, mapped][None, None, :] - to_img).sum(2)
        to_m = a1[rest][:, mapped]  # (r, k)
        ham = to_m @ (1 - to_img).transpose(0, 2, 1) + (1 - to_m) @ to_img.transpose(0, 2, 1)  # (b, r, s)
        e_rest = a1[rest, u]  # (r,) edges from the remaining vertices to u
        ff = a2[free[:, :, None], free[:, None, :]]  # (b, s, s)
        d_rest = a1[rest][:, rest].sum(1) / 2.0
        ins_base = 1.0 + to_img.sum(2)  # (b, s)
        sub_base = self.relabel[rest][:, free].transpose(1, 0, 2) + ham  # (b, r, s)
        node, j = np.nonzero(first)
        k = np.arange(s - 1)
        cols = k[None, :] + (k[None, :] >= j[:, None])  # (c, s-1): the unused vertices besides the image
        e_free = ff[node[:, None], cols, j[:, None]]  # edges from the other unused vertices to the image
        d_free = (ff.sum(2)[node[:, None], cols] - e_free) / 2.0
        ins = ins_base[node[:, None], cols] + e_free + d_free  # (c, s-1)
        total_ins = ins.sum(1)
        step = step[node, j]
        if r == 0:
            return node, free[node, j], step, total_ins, np.zeros((len(node), 0), dtype=np.int64)
        sub = sub_base[node[:, None, None], np.arange(r)[None, :, None], cols[:, None, :]]  # (c, r, s-1)
        sub = (
            sub
            + np.abs(e_rest[None, :, None] - e_free[:, None, :])
            + np.abs(d_rest[None, :, None] - d_free[:, None, :])
        )
        reduced = sub - ins[:, None, :]
        if budget is not None:
            weak = total_ins + reduced.min(2).sum(1)
            alive = np.nonzero(np.ceil(step + weak - 1e-9) < budget[node])[0]
            node, j, step, total_ins, reduced = node[alive], j[alive], step[alive], total_ins[alive], reduced[alive]
            cols = cols[alive]
            if not len(node):
                return node, free[node, j], step, total_ins, np.zeros((0, r), dtype=np.int64)
        # r <= s - 1, so every row is assigned and the rows come back in order.
        picked = np.stack([linear_sum_assignment(m)[1] for m in reduced])  # (c, r)
        n_idx = np.arange(len(node))[:, None]
        bounds = total_ins + reduced[n_idx, np.arange(r)[None, :], picked].sum(1)
        assigns = free[node[:, None], cols[n_idx, picked]]
        return node, free[node, j], step, bounds, assigns


def graph_edit_distance(labels1, adjacency1, labels2, adjacency2, max_nodes: int | None = None) -> GEDResult:
    """Exact unit-cost GED between two vertex-labelled undirected graphs.

    ``labels``: one hashable label per vertex; ``adjacency``: symmetric (n, n) booleans.
    ``max_nodes`` caps the search (the result then says ``exact=False``); by default it runs to
    the end.
    """
    labels1, a1 = _as_arrays(labels1, adjacency1)
    labels2, a2 = _as_arrays(labels2, adjacency2)
    if len(labels1) > len(labels2):  # branch over the smaller graph; GED is symmetric
        r = _solve(_Problem(labels2, a2, labels1, a1), max_nodes)
        back = np.full(len(labels1), -1, dtype=np.int64)
        for v, u in enumerate(r.mapping):
            back[u] = v
        return GEDResult(r.distance, tuple(int(x) for x in back), r.nodes, r.exact)
    return _solve(_Problem(labels1, a1, labels2, a2), max_nodes)


# Sibling nodes expanded together: their children share one vectorised bound. Session 30, every
# decision pair of 20 clutter scenes, interleaved pair by pair (tools/ged_batch_sweep.py,
# results/sequencing/ged_batch_s30.json): 64 against 8 took 8.8 s against 12.3 s in all, 0.44 s
# against 0.68 s on the slowest pair, the same distances; 32 and 128 were slower than 64.
BATCH = 64


def _solve(p: _Problem, max_nodes: int | None) -> GEDResult:
    if p.n1 == 0:
        return GEDResult(p.n2 + p.e2, (), 0, True)
    # Many edges first: their vertices constrain the edge costs most.
    order = np.array(sorted(range(p.n1), key=lambda u: (-int(p.a1[u].sum()), u)), dtype=np.int64)
    best_map = _local_search(p, _label_mapping(p))
    best = p.cost(best_map)
    nodes, exact = 0, True
    # Stack entries: (lower bound, depth, cost so far, images of order[:depth]).
    stack = [(0.0, 0, 0.0, np.zeros(0, np.int64))]
    while stack:
        # The top of the stack and the siblings under it at the same depth, most promising first.
        batch = []
        while stack and len(batch) < BATCH and (not batch or stack[-1][1] == batch[0][1]):
            entry = stack.pop()
            if math.ceil(entry[0] - 1e-9) < best:  # else pushed before ``best`` improved
                batch.append(entry)
        if not batch:
            continue
        if max_nodes is not None and nodes + len(batch) > max_nodes:
            exact = False
            break
        nodes += len(batch)
        depth = batch[0][1]
        u = int(order[depth])
        images = np.stack([e[3] for e in batch]) if depth else np.zeros((len(batch), 0), np.int64)
        used = np.zeros((len(batch), p.n2), dtype=bool)
        used[np.arange(len(batch))[:, None], images] = True
        free = np.nonzero(~used)[1].reshape(len(batch), p.n2 - depth)
        # Twins are interchangeable images: only the first unused one of each class.
        tw = p.twin[free]
        first = ~((tw[:, :, None] == tw[:, None, :]) & np.tri(p.n2 - depth, k=-1, dtype=bool)).any(2)
        rest = order[depth + 1 :]
        g_batch = np.array([e[2] for e in batch])
        node, image, step, h, assign = p.children(u, order[:depth], images, rest, free, first, best - g_batch)
        g_child = g_batch[node] + step
        keep = np.nonzero(np.ceil(g_child + h - 1e-9) < best)[0]
        if not len(keep):
            continue
        node, image, g_child, h, assign = node[keep], image[keep], g_child[keep], h[keep], assign[keep]
        img_child = np.concatenate([images[node], image[:, None]], axis=1)
        full = np.empty((len(keep), p.n1), dtype=np.int64)
        full[:, order[: depth + 1]] = img_child
        full[:, rest] = assign
        costs = p.costs(full)
        for c in np.nonzero(costs < best)[0]:
            if costs[c] < best:  # ``best`` may have improved on an earlier child
                improved = _local_search(p, full[c])
                cost = p.cost(improved)
                if cost < best:
                    best_map, best = improved, cost
        if depth + 1 == p.n1:
            continue  # a leaf is scored exactly by ``costs``
        f = g_child + h
        live = np.nonzero(np.ceil(f - 1e-9) < best)[0]
        # Pushed so that the first node's children come out first, each node's best child first.
        live = live[np.lexsort((-f[live], -node[live]))]
        stack.extend(zip(f[live].tolist(), [depth + 1] * len(live), g_child[live].tolist(), img_child[live]))
    return GEDResult(int(best), tuple(int(x) for x in best_map), nodes, exact)


def star_lower_bound(labels1, adjacency1, labels2, adjacency2) -> int:
    """A lower bound on the GED from one optimal assignment of vertices (the root of the
    search's bound, with no vertex mapped yet): a vertex mapped onto another costs the
    relabelling and half their degree difference, an unused vertex of the larger graph its
    insertion and half its degree. Tighter than label and edge counts; one assignment."""
    labels1, a1 = _as_arrays(labels1, adjacency1)
    labels2, a2 = _as_arrays(labels2, adjacency2)
    if len(labels1) > len(labels2):
        labels1, a1, labels2, a2 = labels2, a2, labels1, a1
    if not labels2:
        return 0
    p = _Problem(labels1, a1, labels2, a2)
    ins = 1.0 + p.a2.sum(1) / 2.0
    if p.n1 == 0:
        return int(math.ceil(ins.sum() - 1e-9))
    reduced = p.relabel + np.abs(p.a1.sum(1)[:, None] - p.a2.sum(1)[None, :]) / 2.0 - ins[None, :]
    rows, cols = linear_sum_assignment(reduced)
    return int(math.ceil(reduced[rows, cols].sum() + ins.sum() - 1e-9))


def upper_bounds(pairs) -> list[GEDResult]:
    """The search's first upper bound for each ``(labels1, adjacency1, labels2, adjacency2)``:
    equal labels mapped onto each other, then local search, no branching (``exact=False``;
    the same as ``graph_edit_distance(..., max_nodes=0)``). Pairs of one shape share one
    vectorised local search: a sequencing decision asks this of every removal of one scene."""
    out: list = [None] * len(pairs)
    groups: dict = {}
    for k, (l1, adj1, l2, adj2) in enumerate(pairs):
        l1, a1 = _as_arrays(l1, adj1)
        l2, a2 = _as_arrays(l2, adj2)
        flip = len(l1) > len(l2)
        p = _Problem(l2, a2, l1, a1) if flip else _Problem(l1, a1, l2, a2)
        if p.n1 == 0:
            out[k] = graph_edit_distance(l1, a1, l2, a2, max_nodes=0)
            continue
        groups.setdefault((p.n1, p.n2), []).append((k, p, flip))
    for members in groups.values():
        probs = [p for _, p, _ in members]
        start = np.stack([_label_mapping(p) for p in probs])
        found = _local_search_batch(
            np.stack([p.a1 for p in probs]),
            np.stack([p.a2 for p in probs]),
            np.stack([p.relabel for p in probs]),
            start,
        )
        for (k, p, flip), m in zip(members, found):
            mapping = m
            if flip:
                mapping = np.full(p.n2, -1, dtype=np.int64)
                mapping[m] = np.arange(p.n1)
            out[k] = GEDResult(p.cost(m), tuple(int(x) for x in mapping), 0, False)
    return out


def _local_search(p: _Problem, mapping: np.ndarray) -> np.ndarray:
    """Improve a complete mapping by swapping two images, or an image for an unused vertex,
    while that lowers the cost: a good upper bound early prunes most of the search.

    The moves of :func:`_local_search_batch` (which explains them) for one problem, written
    for one: the batched form costs 1.6x more per call, and the search calls this often.
    ``test_batched_local_search_moves_as_one`` keeps the two the same."""
    m = mapping.copy()
    a1, a2, rl = p.a1, p.a2, p.relabel
    rows = np.arange(p.n1)
    for _ in range(p.n1 * p.n2):  # each move gains at least 1 of a cost below n1 * n2
        inverse = np.full(p.n2, -1, dtype=np.int64)
        inverse[m] = rows
        s = a1 @ a2[:, m].T  # (n1, n2)
        own = s[rows, m]
        kept = s - own[:, None]
        relabel = rl - rl[rows, m][:, None]
        has = inverse >= 0
        w = inverse[has]  # the vertex that has each used image
        kept[:, has] += s[w][:, m].T - own[w][None, :] + 2 * a1[:, w] * a2[m][:, m[w]]
        relabel[:, has] += rl[w][:, m].T - rl[w, m[w]][None, :]
        gain = 2 * kept - relabel
        gain[rows, m] = 0.0
        u, v = divmod(int(np.argmax(gain)), p.n2)
        if gain[u, v] < 0.5:  # costs are integers
            break
        if inverse[v] >= 0:
            m[inverse[v]] = m[u]
        m[u] = v
    return m


def _local_search_batch(a1: np.ndarray, a2: np.ndarray, rl: np.ndarray, mappings: np.ndarray) -> np.ndarray:
    """:func:`_local_search` of B problems of one shape at once: ``a1`` (B, n1, n1), ``a2``
    (B, n2, n2), relabel costs ``rl`` (B, n1, n2), ``mappings`` (B, n1); each problem's moves
    are exactly those it would make alone.

    Best improvement: every move (u, v) is scored at once and the best is made, until none
    lowers the cost. With S[x, v] = sum_y a1[x, y] a2[v, m[y]] (kept edges of x were it mapped
    to v), moving u from m[u] to v keeps S[u, v] - S[u, m[u]] more edges; a swap with the
    vertex w that has v also changes w's term and keeps the edge (u, w) if there is one
    (counted twice in the two differences). Against first improvement (one vertex's moves at a
    time) it is 3x faster and finds the optimum on more of our scene pairs (55 against 45 %)."""
    m = mappings.copy()
    n_b, n1 = m.shape
    n2 = a2.shape[1]
    b, b3 = np.arange(n_b)[:, None], np.arange(n_b)[:, None, None]
    rows = np.arange(n1)[None, :]
    for _ in range(n1 * n2):  # each move gains at least 1 of a cost below n1 * n2
        inverse = np.full((n_b, n2), -1, dtype=np.int64)
        inverse[b, m] = rows
        s = a1 @ np.take_along_axis(a2, m[:, None, :], axis=2).transpose(0, 2, 1)  # (B, n1, n2)
        own = np.take_along_axis(s, m[:, :, None], axis=2)[..., 0]
        rl_own = np.take_along_axis(rl, m[:, :, None], axis=2)[..., 0]
        has = (inverse >= 0)[:, None, :]
        w = np.maximum(inverse, 0)  # the vertex that has each image (masked by ``has``)
        mw = np.take_along_axis(m, w, axis=1)
        swap_kept = (
            s[b3, w[:, None, :], m[:, :, None]]
            - np.take_along_axis(own, w, axis=1)[:, None, :]
            + 2
            * np.take_along_axis(a1, np.broadcast_to(w[:, None, :], (n_b, n1, n2)), axis=2)
            * a2[b3, m[:, :, None], mw[:, None, :]]
        )
        swap_relabel = rl[b3, w[:, None, :], m[:, :, None]] - np.take_along_axis(rl_own, w, axis=1)[:, None, :]
        kept = s - own[:, :, None] + np.where(has, swap_kept, 0.0)
        relabel = rl - rl_own[:, :, None] + np.where(has, swap_relabel, 0.0)
        gain = 2 * kept - relabel
        gain[b, rows, m] = 0.0
        flat = gain.reshape(n_b, -1)
        best = flat.argmax(1)
        moving = np.flatnonzero(flat[np.arange(n_b), best] >= 0.5)  # costs are integers
        if not len(moving):
            break
        for k in moving:
            u, v = divmod(int(best[k]), n2)
            if inverse[k, v] >= 0:
                m[k, inverse[k, v]] = m[k, u]
            m[k, u] = v
    return m


def _label_mapping(p: _Problem) -> np.ndarray:
    """Equal labels onto each other in order of appearance, the rest onto unused vertices."""
    mapping = np.full(p.n1, -1, dtype=np.int64)
    taken = np.zeros(p.n2, dtype=bool)
    for u in range(p.n1):
        same = np.nonzero((p.l2 == p.l1[u]) & ~taken)[0]
        if len(same):
            mapping[u], taken[same[0]] = same[0], True
    for u in np.nonzero(mapping < 0)[0]:
        v = np.nonzero(~taken)[0][0]
        mapping[u], taken[v] = v, True
    return mapping
