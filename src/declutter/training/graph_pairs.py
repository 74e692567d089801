"""Graph pairs with exact-GED labels for SimGNN, drawn from simulated scenes.

Each scene (train objects) is rendered, segmented by the oracle segmenter (training labels
may be privileged) and turned into its goal graph and current accessibility graph. Pairs are
what the sequencer asks about: the current scene with a few objects already taken away (a
later moment of an episode), and that scene with each further object removed, each against
the goal graph. Scene ``i`` of seed ``s`` is the same on every machine; test scenes (see
:attr:`GraphPair.test`) are never trained on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from declutter.graphs.ged import graph_edit_distance
from declutter.graphs.scene_graph import GraphConfig, SceneGraph
from declutter.simulation.heightmap import WorkspaceConfig

SCENE_SETTINGS = ("rot-clutter-sel", "rot-swap-clutter-sel", "rot-sel", "rot-swap-sel", "rot")
STATES_PER_SCENE = 3  # moments per scene: the start and two with random objects taken away


@dataclass(frozen=True)
class GraphPair:
    labels1: list
    edges1: list
    labels2: list
    edges2: list
    ged: int
    scene: int
    state: int = 0  # which moment of the scene: pairs of one state form one sequencing decision
    removed: int | None = None  # the object taken out for this pair; None for the state itself

    def graphs(self) -> tuple[SceneGraph, SceneGraph]:
        return _graph(self.labels1, self.edges1), _graph(self.labels2, self.edges2)

    @property
    def test(self) -> bool:
        """Held-out scenes: every tenth block of one scene per setting, so all settings appear."""
        return (self.scene // len(SCENE_SETTINGS)) % 10 == 0


def _graph(labels, edges) -> SceneGraph:
    n = len(labels)
    a = np.zeros((n, n), dtype=bool)
    for i, j in edges:
        a[i, j] = a[j, i] = True
    return SceneGraph(list(range(-1, n - 1)), list(labels), a, np.zeros((n, 2)))


def _pair(g: SceneGraph, goal: SceneGraph, scene: int, state: int, removed: int | None) -> dict:
    d = graph_edit_distance(g.labels, g.adjacency, goal.labels, goal.adjacency)
    return {
        "labels1": g.labels,
        "edges1": g.edges,
        "labels2": goal.labels,
        "edges2": goal.edges,
        "ged": d.distance,
        "scene": scene,
        "state": state,
        "removed": removed,
    }


def scene_pairs(world, pool, seed: int, scene: int, graph_cfg: GraphConfig, ws: WorkspaceConfig) -> list[dict]:
    """All labelled pairs of one scene (empty if the scene was rejected)."""
    return [
        _pair(g, goal, scene, state, removed)
        for state, removed, g, goal in scene_graphs(world, pool, seed, scene, graph_cfg, ws)
    ]


def scene_graphs(
    world, pool, seed: int, scene: int, graph_cfg: GraphConfig, ws: WorkspaceConfig, setting: str | None = None
) -> list[tuple[int, int | None, SceneGraph, SceneGraph]]:
    """(state, removed object, current graph, goal graph) of every pair of one scene, unlabelled
    (empty if the scene was rejected). ``setting``: by default the settings in turn."""
    from declutter.graphs.scene_sample import oracle_perceive
    from declutter.simulation.world import PhysicsBlowUp
    from declutter.tasks.scene import SceneRejected, SceneSampler
    from declutter.tasks.settings import get_setting

    setting = get_setting(setting or SCENE_SETTINGS[scene % len(SCENE_SETTINGS)])
    try:
        ep = SceneSampler(world, setting, pool).sample(seed, scene)
    except (SceneRejected, PhysicsBlowUp):
        return []
    _, perceived = oracle_perceive(world, ep, ws)
    builder = perceived.current_builder(ws, graph_cfg)
    goal = perceived.goal_graph(ws, graph_cfg)
    rng = np.random.default_rng([seed, scene, 1])
    ids = builder.inst.ids
    out = []
    for state in range(STATES_PER_SCENE):
        gone = [] if state == 0 else rng.choice(ids, size=int(rng.integers(1, max(2, len(ids) // 2))), replace=False)
        gone = [int(i) for i in gone]
        out.append((state, None, builder.graph(gone), goal))
        for i in ids:
            if i not in gone:
                out.append((state, i, builder.graph([*gone, i]), goal))
    return out


def generate(out: Path, scenes: int, seed: int = 0, objects: str = "train") -> Path:
    """Append the pairs of scenes not yet in ``out/pairs.jsonl``; resumable, one line per scene."""
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World

    out.mkdir(parents=True, exist_ok=True)
    path = out / "pairs.jsonl"
    done = set()
    if path.exists():
        for line in path.read_text().splitlines():
            try:
                done.add(json.loads(line)["scene"])
            except (json.JSONDecodeError, KeyError):
                continue  # a line cut by a kill is redone
    todo = [i for i in range(scenes) if i not in done]
    world, pool = World(), resolve_objects(objects)
    cfg, ws = GraphConfig(), WorkspaceConfig()
    try:
        with path.open("a") as f:
            for i in tqdm(todo, desc="graph pairs", unit="scene"):
                pairs = scene_pairs(world, pool, seed, i, cfg, ws)
                f.write(json.dumps({"scene": i, "pairs": pairs}) + "\n")
                f.flush()
    finally:
        world.close()
    return path


def load_pairs(path: Path) -> list[GraphPair]:
    pairs = []
    for line in Path(path).read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        pairs += [GraphPair(**p) for p in rec["pairs"]]
    return pairs
