import numpy as np
import pytest

from declutter.simulation.objects import resolve_objects
from declutter.tasks.metrics import is_complete, planning_step_lower_bound
from declutter.tasks.scene import SceneSampler, is_swap
from declutter.tasks.settings import SETTINGS, get_setting


def test_unknown_setting():
    with pytest.raises(ValueError, match="unknown setting"):
        get_setting("rot-nope")


def test_swap_generation_really_produces_swaps(world):
    sampler = SceneSampler(world, SETTINGS["rot-swap"], resolve_objects("train"))
    for i in range(3):
        ep = sampler.sample(0, i)
        assert ep.swap_pairs
        assert any(is_swap(world, ep, a, b) for a, b in ep.swap_pairs)
        # A swap forces at least one buffer move beyond one move per target.
        assert planning_step_lower_bound(world, ep) >= len(ep.targets) + 1


def test_selective_scene_has_non_targets_and_is_not_complete(world):
    ep = SceneSampler(world, SETTINGS["rot-sel"], resolve_objects("test")).sample(3, 1)
    assert 1 <= len(ep.targets) <= 5 and ep.non_targets
    assert not is_complete(world, ep)


def test_completion_check(world):
    ep = SceneSampler(world, SETTINGS["rot"], resolve_objects("test")).sample(0, 4)
    assert not is_complete(world, ep)
    for b in ep.bodies:  # put every target back on its goal (test set-up only)
        g = ep.goal_poses[b]
        z = world.objects[b].origin_height + 0.002
        world.p.resetBasePositionAndOrientation(b, [g.x, g.y, z], world.p.getQuaternionFromEuler([0, 0, g.yaw]))
    world.settle()
    assert is_complete(world, ep)


def test_same_episode_same_scene(world):
    sampler = SceneSampler(world, SETTINGS["rot-sel"], resolve_objects("test"))
    a = sampler.sample(7, 2)
    pa = np.array([[world.planar_pose(b).x, world.planar_pose(b).y] for b in a.bodies])
    b = sampler.sample(7, 2)
    pb = np.array([[world.planar_pose(x).x, world.planar_pose(x).y] for x in b.bodies])
    assert [m.name for m in a.models] == [m.name for m in b.models]
    np.testing.assert_allclose(pa, pb, atol=1e-6)
