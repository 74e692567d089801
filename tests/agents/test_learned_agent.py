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


def _act_for_a_while(world, agent, goal, actions: int) -> list:
    """Let the agent act on ``goal`` (a CameraImage) through the primitives; the primitives run."""
    from declutter.evaluation.episode import execute
    from declutter.simulation.primitives import Primitives

    prim = Primitives(world)
    agent.reset(None)
    done = []
    for step in range(actions):
        action = agent.act(_observe(world, goal, prim, step))
        done.append(action.primitive)
        if action.primitive == "done":
            assert action.info.get("why")  # an ending always says why
            break
        execute(prim, action)
    return done


def _models(*names):
    pool = {m.name: m for m in resolve_objects("test")}
    return [pool[n] for n in names]


def _goal_with(model, x: float, y: float):
    """The goal image of a table with ``model`` alone at (x, y), rendered in a world of its own."""
    other = World()
    try:
        other.add_object(model, x, y, 0.0)
        other.settle()
        return other.render()
    finally:
        other.close()


def _observe(world, goal, prim, step: int):
    from declutter.agents.base import Observation

    image = world.render()
    return Observation(
        image.rgb, image.depth, goal.rgb, goal.depth, image.intrinsics, image.extrinsics, prim.holding(), step
    )


@pytest.mark.parametrize("goal_kind", ["objects not on the table", "overlapping objects"])
def test_learned_agent_copes_with_a_goal_it_cannot_reach(world, tiny_weights, goal_kind):
    # The goal image shows objects that are not on the table (others than those there), or two
    # objects lying on each other: the agent acts, re-plans or ends, and never crashes.
    other = World()
    try:
        if goal_kind == "objects not on the table":
            for m, x in zip(_models("077_rubiks_cube", "018_plum"), (0.4, 0.6)):
                other.add_object(m, x, 0.1, 0.0)
        else:
            a, b = _models("061_foam_brick", "077_rubiks_cube")
            other.add_object(a, 0.5, 0.0, 0.0)
            other.add_object(b, 0.5, 0.0, 0.5, z=0.12)  # dropped onto the brick
        other.settle()
        goal = other.render()
    finally:
        other.close()
    for m, (x, y) in zip(_models("005_tomato_soup_can", "061_foam_brick"), ((0.45, -0.1), (0.6, 0.12))):
        world.add_object(m, x, y, 0.3)
    world.settle()
    actions = _act_for_a_while(world, make_agent("learned"), goal, actions=4)
    assert actions and set(actions) <= {"grasp", "push", "place", "place_in_bin", "done"}


def test_an_object_dropped_in_transport_is_grasped_again(world):
    # The shipped networks grasp the can; it slips out on the way (moved back to the table,
    # the fingers close on nothing): the next observation says nothing is held, so the agent
    # re-plans from the picture instead of placing thin air.
    from declutter.evaluation.episode import execute
    from declutter.simulation.primitives import Primitives

    (can,) = _models("005_tomato_soup_can")
    goal = _goal_with(can, 0.6, 0.12)
    body = world.add_object(can, 0.45, -0.1, 0.0)
    world.settle()
    agent, prim = make_agent("learned"), Primitives(world)
    agent.reset(None)
    actions, dropped = [], False
    for step in range(6):
        obs = _observe(world, goal, prim, step)
        action = agent.act(obs)
        actions.append((action.primitive, obs.holding))
        if action.primitive == "done":
            break
        execute(prim, action)
        if prim.holding() and not dropped:
            dropped = True
            world.p.resetBasePositionAndOrientation(body, (0.5, 0.0, 0.06), (0, 0, 0, 1))
            prim.robot.close_gripper()
            world.settle()
            assert not prim.holding()
    assert dropped, f"the can was never grasped: {actions}"
    after = actions[[i for i, (p, _) in enumerate(actions) if p == "grasp"][0] + 1 :]
    assert after and after[0][0] in ("grasp", "push") and not after[0][1]  # no place from an empty hand


def test_the_no_graph_baseline_sequencer_is_not_reported_as_ground_truth():
    parts = describe_parts("learned", sequencer="none", segmenter="geometric", grasper="heuristic")
    assert parts["sequencer"] == "none" and parts["ground_truth"] == []
    assert describe_parts("oracle")["ground_truth"] == ["grasper", "matcher", "placer", "segmenter", "sequencer"]


def test_an_object_knocked_off_the_workspace_is_brought_back_then_placed(world):
    # The can's goal is on the workspace; it lies off it, on the table, within reach. Perception
    # keeps it as a stray, the shipped grasper picks it up through a grid moved over it, and the
    # placer sets it down on the workspace, where it is matched like any other object.
    from declutter.agents.graspers.masks import STRAY_BASE
    from declutter.evaluation.episode import execute
    from declutter.simulation.primitives import Primitives

    (can,) = _models("005_tomato_soup_can")
    goal = _goal_with(can, 0.55, 0.1)
    body = world.add_object(can, 0.5, -0.33, 0.0)
    world.settle()
    assert not world.in_workspace(body)
    agent, prim = make_agent("learned"), Primitives(world)
    agent.reset(None)
    steps = []
    for step in range(8):
        action = agent.act(_observe(world, goal, prim, step))
        steps.append((action.primitive, action.info.get("object"), action.info.get("to")))
        if action.primitive == "done":
            break
        execute(prim, action)
        if action.info.get("to") == "back":
            break
    assert any(p == "grasp" and o is not None and o >= STRAY_BASE for p, o, _ in steps), steps
    assert ("place", None, "back") in steps and world.in_workspace(body), steps
