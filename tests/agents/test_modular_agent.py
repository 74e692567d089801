import numpy as np

from declutter.agents.base import Action, ModularAgent, Observation


class _Sequencer:
    def __init__(self):
        self.carried = []

    def order(self, obs):
        return [3]

    def observe_carried(self, i, xy, goal_taken=False):
        self.carried.append((i, xy, goal_taken))


class _Grasper:
    def plan(self, obs, obj, allow_push=False):
        return Action("grasp", 0.4, 0.0)


class _Placer:
    def plan(self, obs):
        return Action("place", 0.5, 0.1, info={"to": "buffer", "goal_taken": True})


def _obs(holding: bool, outcome: str | None) -> Observation:
    z = np.zeros((4, 4))
    return Observation(None, None, z, z, np.eye(3), np.eye(4), holding, last_outcome=outcome)


def test_the_sequencer_hears_where_a_placed_object_was_set_down_only_when_the_place_worked():
    seq = _Sequencer()
    agent = ModularAgent(seq, _Grasper(), _Placer())
    agent.reset()
    assert agent.act(_obs(False, None)).primitive == "grasp"
    assert agent.act(_obs(True, "ok")).primitive == "place"
    agent.act(_obs(False, "ok"))  # the place went through: the object lies at the place point
    assert seq.carried == [(3, (0.5, 0.1), True)]
    agent.act(_obs(True, "ok"))
    agent.act(_obs(False, "stuck"))  # set aside: not where the place put it
    agent.act(_obs(False, "nothing_grasped"))  # a missed grasp carries nothing
    assert seq.carried == [(3, (0.5, 0.1), True)]
