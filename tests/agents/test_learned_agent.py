"""The learned agent reads no ground truth: the simulator's state is locked while it decides."""

import dataclasses

import pytest

import declutter.agents.graspers.learned as learned_grasper
import declutter.agents.placers.learned as learned_placer
from declutter.agents.registry import describe_parts, make_agent
from declutter.evaluation.episode import run_episode
from declutter.policies.place import PlaceConfig, PlaceNet
from declutter.policies.push_grasp import PushGraspConfig, PushGraspNet
from declutter.simulation.objects import resolve_objects
from declutter.simulation.world import World
from declutter.tasks.settings import get_setting


@pytest.fixture
def tiny_weights(tmp_path, monkeypatch):
    PushGraspNet(PushGraspConfig(trunk="tiny", width=8, head_width=8)).save_pretrained(tmp_path / "pg")
    PlaceNet(PlaceConfig(features=4, widths=(4, 8), crop=21, inference_rotations=8)).save_pretrained(tmp_path / "pl")
    monkeypatch.setattr(learned_grasper, "DEFAULT_WEIGHTS", tmp_path / "pg")
    monkeypatch.setattr(learned_placer, "DEFAULT_WEIGHTS", tmp_path / "pl")


PRIVILEGED = ("pose", "planar_pose", "surface_points", "tilt", "tilt_deg", "in_bin", "in_workspace", "lost")


def test_learned_agent_runs_with_the_simulator_state_locked(world, tiny_weights, monkeypatch):
    agent = make_agent("learned")
    assert not agent.uses_ground_truth
    parts = describe_parts("learned")
    assert parts["ground_truth"] == [] and parts["grasper"] == "learned" and parts["placer"] == "learned"
    locked = {"on": False}
    for name in PRIVILEGED:
        original = getattr(World, name)

        def guarded(self, *a, _original=original, _name=name, **k):
            if locked["on"]:
                raise AssertionError(f"the learned agent read World.{_name}")
            return _original(self, *a, **k)

        monkeypatch.setattr(World, name, guarded)
    act = agent.act

    def act_locked(obs):
        locked["on"] = True
        try:
            return act(obs)
        finally:
            locked["on"] = False

    agent.act = act_locked
    setting = dataclasses.replace(get_setting("rot-sel"), max_steps=2)
    record = run_episode(world, agent, setting, resolve_objects("test"), seed=0, index=1)
    assert record["planning_steps"] >= 1 and record.get("failure") != "error"
    assert record["agent"] == "learned"
