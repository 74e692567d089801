"""``declutter bench-ged``: our exact GED against ``networkx.graph_edit_distance``.

Two sets of pairs: random labelled graphs of 4-10 vertices (seeded) and the scene-graph pairs
of the SimGNN data. networkx runs with a time limit; a pair counts as finished by networkx when
it returned before the limit (after it, networkx returns its best so far, which may be an upper
bound only). On finished pairs the values must be identical and their run times are compared.
On every scene pair our solver's time is reported, as it is exact by construction.
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from declutter.graphs.ged import graph_edit_distance


def _random_graph(rng: np.random.Generator, n: int, density: float, labels: int):
    a = np.triu(rng.random((n, n)) < density, 1)
    return [int(x) for x in rng.integers(0, labels, n)], a | a.T


def _networkx(l1, a1, l2, a2, timeout: float) -> tuple[float, float]:
    import networkx as nx

    def to_nx(labels, a):
        g = nx.Graph()
        g.add_nodes_from((i, {"label": x}) for i, x in enumerate(labels))
        g.add_edges_from(zip(*np.nonzero(np.triu(a))))
        return g

    t = time.perf_counter()
    d = nx.graph_edit_distance(
        to_nx(l1, a1), to_nx(l2, a2), node_match=lambda x, y: x["label"] == y["label"], timeout=timeout
    )
    return float(d), time.perf_counter() - t


CLUTTER_SETTINGS = ("rot-clutter-sel", "rot-swap-clutter-sel")


def clutter_decision_pairs(scenes: int, seed: int = 0, objects: str = "test", progress=True):
    """Yield (current graph, goal graph) of every decision pair of ``scenes`` cluttered scenes
    (16-20 objects: up to 21 vertices with the robot's), the two clutter settings in turn."""
    from declutter.graphs.scene_graph import GraphConfig
    from declutter.simulation.heightmap import WorkspaceConfig
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World
    from declutter.training.graph_pairs import scene_graphs

    world, pool = World(), resolve_objects(objects)
    try:
        for i in tqdm(range(scenes), desc="clutter scenes", unit="scene", disable=not progress):
            setting = CLUTTER_SETTINGS[i % len(CLUTTER_SETTINGS)]
            for _, _, g, goal in scene_graphs(world, pool, seed, i, GraphConfig(), WorkspaceConfig(), setting):
                yield g, goal
    finally:
        world.close()


def clutter_scene_times(scenes: int, seed: int = 0, objects: str = "test", progress=True) -> dict:
    """Our solver on every pair of :func:`clutter_decision_pairs`; every pair is timed."""
    times, sizes = [], []
    for g, goal in clutter_decision_pairs(scenes, seed, objects, progress):
        t = time.perf_counter()
        graph_edit_distance(g.labels, g.adjacency, goal.labels, goal.adjacency)
        times.append(time.perf_counter() - t)
        sizes.append(max(len(g), len(goal)))
    big = [t for t, n in zip(times, sizes) if n == 21]
    return {
        "clutter_scenes": scenes,
        "clutter_objects": objects,
        "clutter_pairs": len(times),
        "clutter_max_vertices": max(sizes) if sizes else 0,
        "clutter_pairs_21_vertices": len(big),
        "clutter_ms_median": 1000 * statistics.median(times) if times else math.nan,
        "clutter_ms_max": 1000 * max(times) if times else math.nan,
        "clutter_ms_max_21_vertices": 1000 * max(big) if big else math.nan,
        "clutter_pairs_over_1s": sum(t > 1.0 for t in times),
    }


def run_ged_benchmark(
    pairs_path: Path | None, random_pairs: int, scene_pairs: int, nx_timeout: float, seed: int = 0, progress=True
) -> dict:
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(random_pairs):
        n1, n2 = int(rng.integers(4, 11)), int(rng.integers(4, 11))
        cases.append(("random", *_random_graph(rng, n1, 0.35, 4), *_random_graph(rng, n2, 0.35, 4)))
    scene = []
    if pairs_path is not None:
        from declutter.training.graph_pairs import load_pairs

        all_pairs = load_pairs(pairs_path)
        pick = rng.choice(len(all_pairs), size=min(scene_pairs, len(all_pairs)), replace=False)
        for k in sorted(pick.tolist()):
            g1, g2 = all_pairs[k].graphs()
            scene.append((all_pairs[k], g1, g2))
    compared, mismatches, ours_t, nx_t = 0, [], [], []
    for _, l1, a1, l2, a2 in tqdm(cases, desc="random pairs vs networkx", disable=not progress):
        t = time.perf_counter()
        ours = graph_edit_distance(l1, a1, l2, a2)
        dt = time.perf_counter() - t
        ref, nt = _networkx(l1, a1, l2, a2, nx_timeout)
        if nt < 0.95 * nx_timeout:
            compared += 1
            ours_t.append(dt)
            nx_t.append(nt)
            if ours.distance != ref:
                mismatches.append({"ours": ours.distance, "networkx": ref, "n1": len(l1), "n2": len(l2)})
    small_scene = 0
    scene_times, sizes = [], []
    for pair, g1, g2 in tqdm(scene, desc="scene pairs", disable=not progress):
        t = time.perf_counter()
        ours = graph_edit_distance(g1.labels, g1.adjacency, g2.labels, g2.adjacency)
        dt = time.perf_counter() - t
        scene_times.append(dt)
        sizes.append(max(len(g1), len(g2)))
        if ours.distance != pair.ged:
            mismatches.append({"ours": ours.distance, "stored": pair.ged, "scene": pair.scene})
        if len(g1) + len(g2) <= 14:  # small enough for networkx
            ref, nt = _networkx(g1.labels, g1.adjacency, g2.labels, g2.adjacency, nx_timeout)
            if nt < 0.95 * nx_timeout:
                small_scene += 1
                compared += 1
                ours_t.append(dt)
                nx_t.append(nt)
                if ours.distance != ref:
                    mismatches.append({"ours": ours.distance, "networkx": ref, "scene": pair.scene})
    ratios = [n / max(o, 1e-9) for n, o in zip(nx_t, ours_t)]
    return {
        "networkx_timeout_s": nx_timeout,
        "pairs_compared_with_networkx": compared,
        "of_which_scene_pairs": small_scene,
        "mismatches": mismatches,
        "speed_ratio_total": sum(nx_t) / max(sum(ours_t), 1e-9) if nx_t else math.nan,
        "speed_ratio_median": statistics.median(ratios) if ratios else math.nan,
        "speed_ratio_min": min(ratios) if ratios else math.nan,
        "ours_ms_mean_on_compared": 1000 * statistics.fmean(ours_t) if ours_t else math.nan,
        "networkx_ms_mean_on_compared": 1000 * statistics.fmean(nx_t) if nx_t else math.nan,
        "scene_pairs": len(scene),
        "scene_pairs_max_vertices": max(sizes) if sizes else 0,
        "scene_ms_mean": 1000 * statistics.fmean(scene_times) if scene_times else math.nan,
        "scene_ms_max": 1000 * max(scene_times) if scene_times else math.nan,
        "scene_pairs_over_1s": sum(t > 1.0 for t in scene_times),
    }
