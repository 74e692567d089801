"""Scene graphs over segmented heightmaps (Tang & Sukhatme 2022, Alg. 1) and their ablations.

Vertex 0 is the robot; every other vertex is one segmented object, labelled with the goal
object it was matched to, or :data:`NON_TARGET`. In the *accessibility* graph an edge joins two
vertices when the straight corridor swept by the open gripper between them (centre to centre,
or from the robot base) touches no third object; the graph is grown breadth-first from the
robot vertex, so objects the robot cannot reach by any chain of free corridors stay isolated.
The *position* graph, the paper's ablation, joins objects whose footprints lie close together
and the robot to every object.

Why pairwise blocker sets: the sequencer asks for the graph of the scene with each object
taken out in turn. An edge survives the removal of object ``k`` iff its corridor is blocked by
nothing but ``k``, so one pass over the pixels answers all removals.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from declutter.simulation.heightmap import WorkspaceConfig

ROBOT = "robot"
NON_TARGET = "non-target"
ROBOT_ID = -1


@dataclass(frozen=True)
class GraphConfig:
    kind: str = "accessibility"  # or "position"
    corridor_width: float = 0.08  # m: the open Panda hand's finger span
    robot_xy: tuple[float, float] = (0.0, 0.0)  # the arm's base, where the robot vertex sits
    min_pixels: int = 15  # smaller instances are segmentation crumbs, not objects
    near: float = 0.03  # m: position graph, footprints closer than this are joined

    def __post_init__(self):
        if self.kind not in ("accessibility", "position"):
            raise ValueError(f"unknown graph kind {self.kind!r}; expected 'accessibility' or 'position'")


@dataclass
class SceneGraph:
    """Vertex-labelled undirected graph; vertex 0 is the robot."""

    ids: list[int]  # instance id per vertex (ROBOT_ID for the robot)
    labels: list  # hashable label per vertex
    adjacency: np.ndarray  # (n, n) bool, symmetric
    positions: np.ndarray  # (n, 2) world x, y of each vertex

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def edges(self) -> list[tuple[int, int]]:
        i, j = np.nonzero(np.triu(self.adjacency, 1))
        return list(zip(i.tolist(), j.tolist()))

    def accessible(self) -> set[int]:
        """Instance ids in the robot's connected component."""
        return {self.ids[v] for v in _reached_from_robot(self.adjacency) if v != 0}

    def to_networkx(self):
        import networkx as nx

        g = nx.Graph()
        for v, (i, label) in enumerate(zip(self.ids, self.labels)):
            g.add_node(v, id=i, label=label)
        g.add_edges_from(self.edges)
        return g


@dataclass
class Instances:
    """Objects of one segmented heightmap: id, centre and boundary points in world x, y."""

    ids: list[int]
    centres: np.ndarray  # (k, 2)
    boundary: np.ndarray  # (m, 2) points on the instances' outlines
    owner: np.ndarray  # (m,) index into ids of each boundary point

    @classmethod
    def from_label_map(cls, label_map: np.ndarray, workspace: WorkspaceConfig, min_pixels: int = 15) -> Instances:
        if label_map.ndim != 2 or label_map.shape != workspace.shape:
            raise ValueError(f"label map of shape {label_map.shape}; expected the heightmap grid {workspace.shape}")
        ids, centres, boundary, owner = [], [], [], []
        padded = np.pad(label_map, 1, constant_values=-1)
        inner = padded[1:-1, 1:-1]
        edge = np.zeros(label_map.shape, dtype=bool)
        for dr, dc in ((0, 1), (2, 1), (1, 0), (1, 2)):
            edge |= padded[dr : dr + label_map.shape[0], dc : dc + label_map.shape[1]] != inner
        # Each instance's cells from one sort, in row-major order as np.nonzero of its mask
        # would give them (so the same floats), instead of a full-grid pass per instance.
        flat, width, on_edge = label_map.ravel(), label_map.shape[1], edge.ravel()
        seen = np.flatnonzero(flat >= 0)
        order = seen[np.argsort(flat[seen], kind="stable")]
        labs, starts, counts = np.unique(flat[order], return_index=True, return_counts=True)
        for lab, start, count in zip(labs.tolist(), starts.tolist(), counts.tolist()):
            if count < min_pixels:
                continue
            cells = order[start : start + count]
            r, c = np.divmod(cells, width)
            centres.append(_cells_to_world(workspace, r.mean(), c.mean()))
            br, bc = np.divmod(cells[on_edge[cells]], width)
            boundary.append(np.stack(_cells_to_world(workspace, br, bc), axis=1))
            owner.append(np.full(len(br), len(ids)))
            ids.append(int(lab))
        if not ids:
            return cls([], np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, dtype=np.int64))
        return cls(ids, np.array(centres, dtype=float), np.concatenate(boundary), np.concatenate(owner))


def _cells_to_world(ws: WorkspaceConfig, rows, cols):
    b = ws.bounds
    return b[0, 0] + (np.asarray(rows) + 0.5) * ws.pixel_size, b[1, 0] + (np.asarray(cols) + 0.5) * ws.pixel_size


def _segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(segments, points) distances from each point to each segment a[i]-b[i]."""
    ab = b - a
    rel = points[None, :, :] - a[:, None, :]
    t = np.clip((rel * ab[:, None, :]).sum(-1) / np.maximum((ab**2).sum(-1), 1e-12)[:, None], 0.0, 1.0)
    return np.sqrt(((rel - t[..., None] * ab[:, None, :]) ** 2).sum(-1))


class SceneGraphBuilder:
    """Builds accessibility or position graphs of one segmented scene, with any object removed."""

    def __init__(self, instances: Instances, labels: dict[int, object], config: GraphConfig | None = None):
        self.inst, self.cfg = instances, config or GraphConfig()
        self.labels = labels
        k = len(instances.ids)
        self.positions = np.vstack([np.asarray(self.cfg.robot_xy, dtype=float)[None], instances.centres])
        # blockers[u][v]: bitmask over object indices whose outline enters the u-v corridor.
        self.blockers = np.zeros((k + 1, k + 1), dtype=object)
        self.near = np.zeros((k + 1, k + 1), dtype=bool)
        if self.cfg.kind == "accessibility":
            self._corridors()
        else:
            self._proximity()

    def _corridors(self) -> None:
        pts, owner, half = self.inst.boundary, self.inst.owner, self.cfg.corridor_width / 2
        n, k = len(self.positions), len(self.inst.ids)
        self.blockers[:] = 0
        if k == 0:
            return
        outline = [pts[owner == j] for j in range(k)]
        centre = self.inst.centres
        radius = np.array([np.linalg.norm(o - c, axis=1).max() for o, c in zip(outline, centre)])
        us, vs = np.triu_indices(n, 1)
        # Coarse test first: an object can enter a corridor only if its bounding disc does.
        near = _segment_distances(centre, self.positions[us], self.positions[vs]) < (radius + half)[None, :]
        a, b = self.positions[us], self.positions[vs]
        for j in range(k):  # one vectorised distance test per object, over the corridors it may enter
            ps = np.nonzero(near[:, j] & (us != j + 1) & (vs != j + 1))[0]
            if len(ps) == 0:
                continue
            hit = _segment_distances(outline[j], a[ps], b[ps]).min(axis=1) < half
            for p in ps[hit].tolist():
                u, v = int(us[p]), int(vs[p])
                self.blockers[u, v] = self.blockers[v, u] = self.blockers[u, v] | (1 << j)

    def _proximity(self) -> None:
        pts, owner = self.inst.boundary, self.inst.owner
        k = len(self.inst.ids)
        self.near[0, 1:] = self.near[1:, 0] = True
        for a in range(k):
            pa = pts[owner == a]
            for b in range(a + 1, k):
                pb = pts[owner == b]
                d = np.sqrt(((pa[:, None, :] - pb[None, :, :]) ** 2).sum(-1)).min()
                self.near[a + 1, b + 1] = self.near[b + 1, a + 1] = d < self.cfg.near

    def graph(self, removed: int | Iterable[int] | None = None) -> SceneGraph:
        """The scene graph, or that of the scene with instance(s) ``removed`` taken away."""
        gone = set() if removed is None else ({removed} if isinstance(removed, int) else set(removed))
        unknown = gone - set(self.inst.ids)
        if unknown:
            raise ValueError(f"cannot remove instances {sorted(unknown)}: not in this scene")
        n = len(self.positions)
        keep = [v for v in range(n) if v == 0 or self.inst.ids[v - 1] not in gone]
        if self.cfg.kind == "position":
            adj = self.near[np.ix_(keep, keep)]
        else:
            allowed = 0
            for i in gone:
                allowed |= 1 << self.inst.ids.index(i)
            sub = self.blockers[np.ix_(keep, keep)]
            if len(self.inst.ids) <= 62:  # bit masks fit int64: one vectorised test
                free = (sub.astype(np.int64) & ~np.int64(allowed)) == 0
            else:
                free = np.vectorize(lambda m: (m & ~allowed) == 0, otypes=[bool])(sub)
            np.fill_diagonal(free, False)
            adj = _robot_component(free)
        ids = [ROBOT_ID] + [self.inst.ids[v - 1] for v in keep[1:]]
        labels = [ROBOT] + [self.labels.get(i, NON_TARGET) for i in ids[1:]]
        return SceneGraph(ids, labels, adj, self.positions[keep])


def _reached_from_robot(adjacency: np.ndarray) -> set[int]:
    """Vertices a breadth-first search from the robot vertex reaches."""
    seen, queue = {0}, deque([0])
    while queue:
        u = queue.popleft()
        for v in np.nonzero(adjacency[u])[0].tolist():
            if v not in seen:
                seen.add(v)
                queue.append(v)
    return seen


def _robot_component(free: np.ndarray) -> np.ndarray:
    """Alg. 1: edges grown breadth-first from the robot vertex over free corridors, which are
    exactly the free corridors among the vertices that search reaches."""
    reached = np.zeros(len(free), dtype=bool)
    reached[list(_reached_from_robot(free))] = True
    return free & reached[:, None] & reached[None, :]


def scene_graph(
    label_map: np.ndarray, labels: dict[int, object], workspace: WorkspaceConfig, config: GraphConfig | None = None
) -> SceneGraph:
    """One scene's graph from its instance label map on the heightmap grid."""
    cfg = config or GraphConfig()
    return SceneGraphBuilder(Instances.from_label_map(label_map, workspace, cfg.min_pixels), labels, cfg).graph()
