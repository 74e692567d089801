"""One benchmark scene as the graph tools see it: oracle-perceived, with both graph kinds."""

from __future__ import annotations

from dataclasses import dataclass

from declutter.graphs.perceived import PerceivedScene, perceive
from declutter.graphs.scene_graph import GraphConfig, SceneGraph
from declutter.simulation.heightmap import WorkspaceConfig


@dataclass
class GraphScene:
    obs: object
    perceived: PerceivedScene
    current: dict[str, SceneGraph]
    goal: dict[str, SceneGraph]


def observe_start(world, ep):
    """The first observation of an episode, with the ground-truth handle whose frame it shows."""
    from declutter.agents.oracle.ground_truth import GroundTruth
    from declutter.evaluation.episode import observe
    from declutter.simulation.primitives import Primitives

    gt = GroundTruth(world, ep)
    obs, gt.image = observe(world, ep, Primitives(world), 0, True)
    return obs, gt


def oracle_perceive(world, ep, ws: WorkspaceConfig):
    """An episode's start as the oracle segmenter and matcher see it: (observation, scene)."""
    from declutter.perception.oracle import OracleMatcher, OracleSegmenter

    obs, gt = observe_start(world, ep)
    seg = OracleSegmenter()
    seg.reset(gt)
    return obs, perceive(obs, seg, OracleMatcher(), ws)


def sample_graph_scene(setting: str, seed: int, index: int = 0, objects: str = "test") -> GraphScene:
    """Sample episode ``index`` of ``seed`` and build its accessibility and position graphs."""
    from declutter.simulation.objects import resolve_objects
    from declutter.simulation.world import World
    from declutter.tasks.scene import SceneSampler
    from declutter.tasks.settings import get_setting

    ws = WorkspaceConfig()
    world = World()
    try:
        ep = SceneSampler(world, get_setting(setting), resolve_objects(objects)).sample(seed, index)
        obs, perceived = oracle_perceive(world, ep, ws)
    finally:
        world.close()
    current, goal = {}, {}
    for kind in ("accessibility", "position"):
        cfg = GraphConfig(kind=kind)
        current[kind] = perceived.current_builder(ws, cfg).graph()
        goal[kind] = perceived.goal_graph(ws, cfg)
    return GraphScene(obs, perceived, current, goal)
