"""The learned placer's check of what the grasp lifted (no simulator: a perceived scene by hand)."""

import math
from types import SimpleNamespace

import numpy as np

from declutter.agents.base import Action, Observation
from declutter.agents.graspers.masks import SequencerInstanceMasks
from declutter.agents.placers import learned as placer_module
from declutter.agents.placers.learned import LearnedPlacer
from declutter.graphs.perceived import PerceivedScene
from declutter.policies.place.policy import PlacePolicy

N = 256


def _scene():
    """Instance 1 (unpaired) and 2 (paired with goal 7) touch: one screwdriver cut in two by the
    segmentation; instance 3 stands apart; instance 4 is placed."""
    current = np.full((N, N), -1, np.int32)
    current[100:110, 80:100] = 1
    current[100:110, 100:140] = 2
    current[200:220, 200:220] = 3
    current[30:40, 30:40] = 4
    goal = np.full((N, N), -1, np.int32)
    goal[50:60, 150:210] = 7
    goal[30:40, 30:40] = 8
    height = np.where(current >= 0, 0.02, 0.0).astype(np.float32)
    color = np.zeros((N, N, 3), np.uint8)
    match = {1: None, 2: 7, 3: None, 4: 8}
    return PerceivedScene(current, goal, match, done={4}, color=color, height=height, unfilled=[])


def _placer(scene) -> LearnedPlacer:
    """The shipped placer, its masks from a sequencer that perceived ``scene``."""
    sequencer = SimpleNamespace(last_scene=scene, uses_ground_truth=False, matcher=None)
    placer = LearnedPlacer(
        PlacePolicy.from_pretrained(placer_module.DEFAULT_WEIGHTS), SequencerInstanceMasks(sequencer)
    )
    placer.reset()
    return placer


def _obs():
    img = np.zeros((4, 4, 3), np.uint8)
    depth = np.ones((4, 4), np.float32)
    return Observation(img, depth, img, depth, np.eye(3), np.eye(4), holding=True)


def test_lifted_pieces_are_found_and_the_hand_hides_what_it_hides():
    scene = _scene()
    masks = SequencerInstanceMasks(SimpleNamespace(last_scene=scene, uses_ground_truth=False))
    gone = (scene.current == 1) | (scene.current == 2) | (scene.current == 4)
    seen = np.ones((N, N), bool)
    # Placed 4 came up too: the grasped piece was part of it (a ball cut in two off its goal).
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [2, 4]
    seen[100:110, 100:132] = False  # four fifths of 2 under the hand: too little left to tell
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [4]
    seen[100:110, 100:120] = True  # half of it in view, all of that emptied
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [2, 4]
    assert masks.lifted_with(_obs(), 1, scene.current == 1, np.ones((N, N), bool), 0.5) == []


def test_an_unpaired_piece_that_lifted_a_paired_one_goes_to_that_goal(monkeypatch):
    scene = _scene()
    placer = _placer(scene)
    obs = _obs()
    placer.observe_grasp(obs, 1, Action("grasp", 0.45, -0.05, math.pi / 2))
    assert not placer._matched  # by itself, a non-target: it would go to the bin
    after = scene.height.copy()
    after[(scene.current == 1) | (scene.current == 2)] = 0.0  # both came up with the hand
    after[100:110, 85:95] = 0.35  # the hand over the grasp point
    after[scene.current == 3] = np.nan  # the arm hides 3 from the camera: not emptied, unseen
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))
    placer._adopt_lifted(obs)
    assert placer.last_lifted == [2] and placer._matched
    assert np.array_equal(placer._region, scene.goal == 7)
    view, _ = placer._grasp
    assert np.array_equal(view.mask, (scene.current == 1) | (scene.current == 2))  # one template


def test_a_paired_object_is_not_looked_at_again():
    scene = _scene()
    placer = _placer(scene)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.0, 0.0))

    def second_look(obs):
        raise AssertionError("a paired object's place needs no second look")

    placer._adopt_lifted = second_look
    img = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    obs = Observation(img, depth, img, depth, np.array([[615.0, 0, 320], [0, 615, 240], [0, 0, 1]]), np.eye(4), True)
    placer.plan(obs)  # goes to its goal region (or a buffer): no look at what lifted
    assert placer.last_lifted == [] and np.array_equal(placer._region, scene.goal == 7)


def test_a_target_with_no_free_buffer_is_set_back_where_it_was_picked_once(monkeypatch):
    from declutter.policies.place.policy import PlaceDecision

    scene = _scene()
    placer = _placer(scene)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    monkeypatch.setattr(placer.policy, "decide", lambda *a, **k: PlaceDecision("bin"))  # its goal taken, no buffer
    monkeypatch.setattr(placer.policy, "decide_buffer", lambda *a, **k: PlaceDecision("bin"))
    img = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    obs = Observation(img, depth, img, depth, np.array([[615.0, 0, 320], [0, 615, 240], [0, 0, 1]]), np.eye(4), True)
    back = placer.plan(obs)
    assert back.primitive == "place" and back.info["to"] == "back"
    assert (back.x, back.y, back.yaw) == (0.45, 0.02, 0.3)
    assert placer.plan(obs).primitive == "place_in_bin"  # that failed too: the bin, not a loop
