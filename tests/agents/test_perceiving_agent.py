"""An agent whose sequencer sees the geometric segmenter's masks and the learned matcher."""

from declutter.agents.registry import make_agent
from declutter.graphs.scene_sample import observe_start
from declutter.simulation.objects import resolve_objects
from declutter.tasks.scene import SceneSampler
from declutter.tasks.settings import get_setting


def test_first_decision_names_real_bodies(world):
    ep = SceneSampler(world, get_setting("rot-sel"), resolve_objects("test")).sample(0, 1)
    agent = make_agent("oracle", segmenter="geometric")
    assert agent.name == "oracle+seg-geometric" and agent.uses_ground_truth
    obs, gt = observe_start(world, ep)
    agent.reset(gt)
    order = agent.sequencer.order(obs)
    assert order and set(order) <= set(ep.bodies) and len(order) == len(set(order))
    action = agent.act(obs)
    assert action.primitive in ("grasp", "push")
