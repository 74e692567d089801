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
early and most of the tree is pruned.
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
        src = np.arange(self.n1)
        vertex = (self.n2 - self.n1) + int(self.relabel[src, mapping].sum())
        kept = int((self.a1 * self.a2[mapping][:, mapping]).sum()) // 2
        return vertex + self.e1 + self.e2 - 2 * kept

    def children(self, u, mapped, images, rest, free, candidates):
        """For every image ``v`` in ``candidates`` (a subset of ``free``) of vertex ``u``: the cost
        it adds, a lower bound on completing the rest after it, and the assignment attaining it.

        The bound assigns the remaining vertices to the unused ones (rectangular Hungarian):
        edges to mapped vertices are counted exactly, edges among the remaining ones by half
        their degree difference; unused vertices left over are inserted with their edges.
        """
        a1, a2 = self.a1, self.a2
        a1_rest = a1[rest]  # (r, n1)
        a2_free = a2[free]  # (s, n2)
        step = self.relabel[u, free] + np.abs(a1[u, mapped][None, :] - a2_free[:, images]).sum(1)
        r = len(rest)
        to_m = a1_rest[:, mapped]  # (r, k)
        to_img = a2_free[:, images]  # (s, k)
        ham = to_m @ (1 - to_img).T + (1 - to_m) @ to_img.T  # (r, s) edges to mapped vertices
        e_rest = a1_rest[:, u]  # (r,) edges from the remaining vertices to u
        ff = a2_free[:, free]  # (s, s)
        d_rest = a1_rest[:, rest].sum(1) / 2.0
        d_free_all = ff.sum(1)
        ins_base = 1.0 + to_img.sum(1)
        sub_base = self.relabel[rest][:, free] + ham
        c = np.asarray(candidates, dtype=np.int64)
        k = np.arange(len(free) - 1)
        cols = k[None, :] + (k[None, :] >= c[:, None])  # (c, s-1): the unused vertices besides v
        e_free = ff[cols, c[:, None]]  # edges from the other unused vertices to v
        d_free = (d_free_all[cols] - e_free) / 2.0
        ins = ins_base[cols] + e_free + d_free  # (c, s-1)
        total_ins = ins.sum(1)
        if r == 0:
            return [(float(step[j]), float(total_ins[n]), np.zeros(0, dtype=np.int64)) for n, j in enumerate(c)]
        sub = np.transpose(sub_base[:, cols], (1, 0, 2))  # (c, r, s-1)
        sub = (
            sub
            + np.abs(e_rest[None, :, None] - e_free[:, None, :])
            + np.abs(d_rest[None, :, None] - d_free[:, None, :])
        )
        reduced = sub - ins[:, None, :]
        # r <= s - 1, so every row is assigned and the rows come back in order.
        picked = np.stack([linear_sum_assignment(m)[1] for m in reduced])  # (c, r)
        n_idx = np.arange(len(c))[:, None]
        bounds = total_ins + reduced[n_idx, np.arange(r)[None, :], picked].sum(1)
        assigns = free[cols[n_idx, picked]]
        return [(float(step[j]), float(bounds[n]), assigns[n]) for n, j in enumerate(c.tolist())]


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
        f, depth, g, images = stack.pop()
        if math.ceil(f - 1e-9) >= best:
            continue  # pushed before ``best`` improved
        if max_nodes is not None and nodes >= max_nodes:
            exact = False
            break
        nodes += 1
        u = int(order[depth])
        used = np.zeros(p.n2, dtype=bool)
        used[images] = True
        free = np.nonzero(~used)[0]
        _, first = np.unique(p.twin[free], return_index=True)
        candidates = np.sort(first)
        rest = order[depth + 1 :]
        kids = []
        kid_bounds = p.children(u, order[:depth], images, rest, free, candidates.tolist())
        for v, (step, h, assign) in zip(free[candidates].tolist(), kid_bounds):
            g_child = g + step
            lb = math.ceil(g_child + h - 1e-9)
            if lb >= best:
                continue
            img_child = np.append(images, v)
            full = np.empty(p.n1, dtype=np.int64)
            full[order[: depth + 1]] = img_child
            full[rest] = assign
            if p.cost(full) < best:
                best_map = _local_search(p, full)
                best = p.cost(best_map)
            if depth + 1 == p.n1 or lb >= best:
                continue  # a leaf is scored exactly by ``cost``
            kids.append((g_child + h, depth + 1, g_child, img_child))
        kids.sort(key=lambda k: k[0], reverse=True)  # most promising on top
        stack.extend(kids)
    return GEDResult(int(best), tuple(int(x) for x in best_map), nodes, exact)


def _local_search(p: _Problem, mapping: np.ndarray) -> np.ndarray:
    """Improve a complete mapping by swapping two images, or an image for an unused vertex,
    while that lowers the cost: a good upper bound early prunes most of the search.

    First improvement in (u, v) order, as a scan that scores every move by its own cost would
    find it; the moves of one vertex ``u`` are scored together (``_move_gains``)."""
    best = mapping.copy()
    improved = True
    while improved:
        improved = False
        for u in range(p.n1):
            start = 0
            while start < p.n2:
                gain = _move_gains(p, best, u)
                better = np.nonzero(gain[start:] > 0.5)[0]  # costs are integers
                if not len(better):
                    break
                v = start + int(better[0])
                other = np.nonzero(best == v)[0]
                if len(other):
                    best[other[0]] = best[u]
                best[u] = v
                improved, start = True, v + 1
    return best


def _move_gains(p: _Problem, m: np.ndarray, u: int) -> np.ndarray:
    """(n2,) cost decrease of giving vertex ``u`` the image ``v``, for every ``v``: a swap with
    the vertex that has ``v``, or a move onto ``v`` if it is unused; 0 at ``v = m[u]``.

    With S[x, v] = sum_y a1[x, y] a2[v, m[y]] (kept edges of x were it mapped to v), moving u
    from p_u to v keeps S[u, v] - S[u, p_u] more edges; a swap with w also changes w's term
    and keeps the edge (u, w) if there is one (counted twice in the two differences)."""
    a1, a2, rl = p.a1, p.a2, p.relabel
    pu = m[u]
    s_u = a2[:, m] @ a1[u]  # (n2,) S[u, v]
    inverse = np.full(p.n2, -1, dtype=np.int64)
    inverse[m] = np.arange(p.n1)
    kept = s_u - s_u[pu]
    relabel = rl[u] - rl[u, pu]
    has = inverse >= 0
    ws = inverse[has]  # the vertex that has each used image
    if len(ws):
        s_w_pu = a1[ws] @ a2[pu, m]  # S[w, p_u]
        s_w_own = (a1[ws] * a2[m[ws]][:, m]).sum(1)  # S[w, m[w]]
        kept[has] += s_w_pu - s_w_own + 2 * a1[u, ws] * a2[pu, m[ws]]
        relabel[has] += rl[ws, pu] - rl[ws, m[ws]]
    gain = 2 * kept - relabel
    gain[pu] = 0.0
    return gain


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
