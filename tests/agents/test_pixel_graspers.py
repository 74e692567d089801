import numpy as np
import pytest
import torch

from declutter.agents.base import Observation
from declutter.agents.graspers.heuristic import HeuristicGrasper
from declutter.agents.graspers.learned import LearnedGrasper
from declutter.agents.graspers.masks import MOVED_GRID_INSET, MaskSource, grid_over
from declutter.agents.registry import describe_parts, make_grasper
from declutter.evaluation.episode import execute
from declutter.policies.push_grasp import PushGraspConfig, PushGraspNet
from declutter.policies.push_grasp.policy import PUSH_REACH, PushGraspPolicy
from declutter.simulation.heightmap import WorkspaceConfig
from declutter.simulation.objects import resolve_objects
from declutter.simulation.primitives import Primitives


class _SimulatorMask(MaskSource):
    """Test stand-in: the mask of the frame the test rendered."""

    def __init__(self):
        self.image = None

    def image_mask(self, obs, obj):
        return self.image.segmentation == obj


def _observe(world, masks, holding=False):
    image = world.render()
    masks.image = image
    return Observation(image.rgb, image.depth, image.rgb, image.depth, image.intrinsics, image.extrinsics, holding)


def _one_object(world, name="004_sugar_box"):
    model = next(m for m in resolve_objects("train") if m.name == name)
    body = world.add_object(model, 0.5, 0.05, 0.4)
    world.settle()
    return body


def test_heuristic_grasper_picks_a_lone_object_from_depth(world):
    body = _one_object(world)
    masks = _SimulatorMask()
    grasper = HeuristicGrasper(masks)
    grasper.reset()
    action = grasper.plan(_observe(world, masks), body)
    assert action.primitive == "grasp"
    prim = Primitives(world)
    result = execute(prim, action)
    assert result.success and world.pose(body)[0][2] > 0.15


def test_learned_grasper_acts_on_the_mask_and_does_not_repeat_a_failed_grasp(world):
    body = _one_object(world)
    masks = _SimulatorMask()
    with torch.random.fork_rng():  # an untrained net, the same every run
        torch.manual_seed(0)
        net = PushGraspNet(PushGraspConfig(trunk="tiny", width=8, head_width=8))
    grasper = LearnedGrasper(PushGraspPolicy(net), masks)
    grasper.reset()
    obs = _observe(world, masks)
    first = grasper.plan(obs, body)
    assert first.primitive in ("grasp", "push")
    if first.primitive == "grasp":  # the scene did not change and nothing is held: a failure
        second = grasper.plan(obs, body)
        assert (second.x, second.y, second.yaw) != (first.x, first.y, first.yaw)
    pos = world.pose(body)[0]
    # Grasps land on the box (half-diagonal 9.8 cm); pushes start within PUSH_REACH of it.
    reach = 0.10 + (PUSH_REACH if first.primitive == "push" else 0.0)
    assert np.hypot(first.x - pos[0], first.y - pos[1]) < reach


def test_pixel_graspers_by_name_and_their_parts():
    assert isinstance(make_grasper("heuristic"), HeuristicGrasper)
    with pytest.raises(ValueError, match="unknown grasper"):
        make_grasper("magic")
    parts = describe_parts("oracle", grasper="heuristic")
    assert (
        parts["grasper"] == "heuristic"
        and parts["object_masks"].startswith("oracle")
        and "object_masks" in parts["ground_truth"]
    )


def test_grid_over_moves_the_grid_only_for_a_point_off_it():
    ws = WorkspaceConfig()
    assert grid_over(ws, 0.5, 0.1) is ws
    moved = grid_over(ws, 0.5, -0.33)
    b = moved.bounds
    assert moved.shape == ws.shape and moved.center[0] == ws.center[0]
    assert b[1, 0] + MOVED_GRID_INSET <= -0.33 < b[1, 0] + MOVED_GRID_INSET + 0.02  # the least whole step
    assert grid_over(ws, 0.5, -0.331) == moved  # nearby points keep the grid (and its memory)
    # Within ``keep_within`` of the edge (on it, but partly off its grid) the grid moves too.
    assert grid_over(ws, 0.5, -0.23, keep_within=0.04) != ws
    assert grid_over(ws, 0.5, -0.23) is ws and grid_over(ws, 0.5, -0.2, keep_within=0.04) is ws
    b = grid_over(ws, 0.5, -0.23, keep_within=0.04).bounds
    assert b[1, 0] + MOVED_GRID_INSET <= -0.23 < b[1, 0] + MOVED_GRID_INSET + 0.02


def test_learned_grasper_picks_an_object_off_the_workspace(world):
    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    body = world.add_object(model, 0.5, -0.34, 0.0)
    world.settle()
    assert not world.in_workspace(body)
    masks = _SimulatorMask()
    grasper = LearnedGrasper.from_pretrained(masks)
    grasper.reset()
    obs = _observe(world, masks)
    action = grasper.plan(obs, body)
    assert action is not None and action.info["grid_centre"][1] < 0
    if action.primitive == "grasp":
        assert execute(Primitives(world), action).success and world.pose(body)[0][2] > 0.15
    stuck = LearnedGrasper.from_pretrained(masks)
    stuck.reach_off_workspace = False
    stuck.reset()
    assert stuck.plan(obs, body) is None  # on the workspace grid the object has no cell


def test_heuristic_grasper_reaches_an_object_off_the_workspace(world):
    model = next(m for m in resolve_objects("train") if m.name == "004_sugar_box")
    body = world.add_object(model, 0.5, -0.34, 0.0)
    world.settle()
    masks = _SimulatorMask()
    grasper = HeuristicGrasper(masks)
    grasper.reset()
    action = grasper.plan(_observe(world, masks), body)
    pos = world.pose(body)[0]
    assert action.primitive == "grasp" and np.hypot(action.x - pos[0], action.y - pos[1]) < 0.05
    assert execute(Primitives(world), action).success and world.pose(body)[0][2] > 0.15
