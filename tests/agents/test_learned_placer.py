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
from declutter.simulation.heightmap import WorkspaceConfig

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
    cfg = SimpleNamespace(workspace=WorkspaceConfig())
    sequencer = SimpleNamespace(
        last_scene=scene, uses_ground_truth=False, matcher=None, cfg=cfg, claim_goal=lambda i: None
    )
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


def test_a_piece_far_from_the_grasp_point_did_not_come_up_with_the_hand():
    # rot-sel episode 12: the arm reaching for a ball hid most of a brick placed 34 cm away,
    # and half of what showed read as emptied.
    scene = _scene()
    ws = WorkspaceConfig()
    sequencer = SimpleNamespace(last_scene=scene, uses_ground_truth=False, cfg=SimpleNamespace(workspace=ws))
    masks = SequencerInstanceMasks(sequencer)
    gone = (scene.current == 1) | (scene.current == 2) | (scene.current == 4)
    seen = np.ones((N, N), bool)
    grasp = ws.to_world(105, 90)  # on piece 1; 2 touches it, 4 lies 15 cm off
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5, grasp) == [2]
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [2, 4]


def test_a_mostly_hidden_piece_is_judged_on_what_shows_when_all_of_it_is_gone():
    """A long shaft cut off the grasped handle shows a sixth of itself past the hand."""
    scene = _scene()
    scene.current[100:110, 100:200] = 2  # 1 000 cells
    masks = SequencerInstanceMasks(SimpleNamespace(last_scene=scene, uses_ground_truth=False))
    seen = np.ones((N, N), bool)
    seen[100:110, 100:185] = False  # 150 cells of 2 show
    gone = (scene.current == 1) | (scene.current == 2)
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [2]
    gone[100:110, 185:193] = False  # a half of what shows still stands: cannot tell
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == []
    seen[100:110, 185:193] = False  # all gone, but 70 cells are too few to judge
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == []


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


def _volume_placer(scene, held_height: float) -> tuple[LearnedPlacer, Observation]:
    """A placer whose sequencer's matcher weighs volumes (``learned-volume``), after a grasp of
    unpaired instance 1 standing ``held_height`` tall; the goal image shows goal 7 2 cm tall."""
    scene.height[scene.current == 1] = held_height
    cfg = SimpleNamespace(workspace=WorkspaceConfig())
    matcher = SimpleNamespace(cfg=SimpleNamespace(volume_weight=2.0, volume_tolerance=2.5))
    sequencer = SimpleNamespace(
        last_scene=scene, uses_ground_truth=False, matcher=matcher, cfg=cfg, claim_goal=lambda i: None
    )
    masks = SequencerInstanceMasks(sequencer)
    assert masks.adopt_volume_ratio() == 2.5
    placer = LearnedPlacer(PlacePolicy.from_pretrained(placer_module.DEFAULT_WEIGHTS), masks)
    placer.reset()
    obs = _obs()
    placer.observe_grasp(obs, 1, Action("grasp", 0.45, -0.05, math.pi / 2))
    goal_height = np.where(scene.goal >= 0, 0.02, 0.0).astype(np.float32)
    placer._goal = (obs.goal_depth, scene.color, goal_height, None)
    return placer, obs


def _both_came_up(monkeypatch, scene) -> None:
    after = scene.height.copy()
    after[(scene.current == 1) | (scene.current == 2)] = 0.0
    after[100:110, 85:95] = 0.35
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))


def test_a_lifted_piece_is_adopted_only_where_the_volumes_agree(monkeypatch):
    # Two pieces of one object: 200 cells 5 cm tall and 400 cells 2 cm tall against a goal of
    # 600 cells 2 cm tall, 1.5 times the volume: adopted.
    scene = _scene()
    placer, obs = _volume_placer(scene, 0.05)
    _both_came_up(monkeypatch, scene)
    placer._adopt_lifted(obs)
    assert placer.last_lifted == [2] and placer._matched and placer.last_unadopted == []
    # A soup can the fallen screwdriver leaned on (rot-clutter-sel episode 65): 20 cm tall, four
    # times the goal's volume: not that target, and a buffer, not the bin (it may be another).
    scene = _scene()
    placer, obs = _volume_placer(scene, 0.20)
    _both_came_up(monkeypatch, scene)
    placer._adopt_lifted(obs)
    assert placer.last_lifted == [2] and placer.last_unadopted == [2]
    assert not placer._matched and placer._maybe and placer._region is None


def test_an_unpaired_piece_goes_to_a_buffer_when_a_paired_one_may_have_come_up(monkeypatch):
    """Rot episode 89: the shaft paired with the goal showed too little past the hand to adopt its
    goal, but all of what showed was gone: not the bin (it cannot be undone), a buffer."""
    scene = _scene()
    scene.current[100:110, 100:200] = 2  # 1 000 cells
    scene.height[scene.current == 2] = 0.02
    placer = _placer(scene)
    obs = _obs()
    placer.observe_grasp(obs, 1, Action("grasp", 0.45, -0.05, math.pi / 2))
    after = scene.height.copy()
    after[(scene.current == 1) | (scene.current == 2)] = 0.0
    after[96:114, 80:195] = 0.35  # the hand and the held shaft hide all of 2 but 50 cells
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))
    placer._adopt_lifted(obs)
    assert placer.last_lifted == [] and not placer._matched and placer._maybe
    assert placer.plan(obs).primitive == "place"  # a buffer


def test_an_unpaired_object_that_lifted_nothing_paired_still_goes_to_the_bin(monkeypatch):
    scene = _scene()
    placer = _placer(scene)
    obs = _obs()
    placer.observe_grasp(obs, 1, Action("grasp", 0.45, -0.05, math.pi / 2))
    after = scene.height.copy()
    after[scene.current == 1] = 0.0  # it came up alone; 2 stands where it stood
    after[96:114, 80:100] = 0.35
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))
    placer._adopt_lifted(obs)
    assert not placer._matched and not placer._maybe
    assert placer.plan(obs).primitive == "place_in_bin"


def test_an_unpaired_object_that_claims_a_goal_is_placed_there_not_binned(monkeypatch):
    scene = _scene()
    placer = _placer(scene)
    obs = _obs()

    def claim_goal(i):  # the sequencer's matcher found 3 more like goal 7 than 2 is
        scene.match.update({2: None, i: 7})
        return 7

    placer.masks.sequencer.claim_goal = claim_goal
    placer.observe_grasp(obs, 3, Action("grasp", 0.45, 0.1, 0.0))
    after = scene.height.copy()
    after[scene.current == 3] = 0.0  # it came up alone
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))
    action = placer.plan(obs)
    assert placer.last_claimed and placer._matched and np.array_equal(placer._region, scene.goal == 7)
    assert action.primitive == "place" and action.info["claimed"]
    # Without a claim, the bin.
    placer = _placer(scene)
    scene.match.update({2: 7, 3: None})
    placer.observe_grasp(obs, 3, Action("grasp", 0.45, 0.1, 0.0))
    assert placer.plan(obs).primitive == "place_in_bin" and not placer.last_claimed


def _lift_leaves(monkeypatch, scene, placer, stays: np.ndarray) -> None:
    """The table after the grasp of instance 2: emptied but for ``stays``, the hand over (100, 120)."""
    after = np.where(stays, scene.height, 0.0).astype(np.float32)
    after[96:114, 112:128] = 0.35
    monkeypatch.setattr(placer_module, "project_heightmap", lambda *a, **k: (scene.color, after))


def test_what_a_paired_grasp_left_on_the_table_leaves_its_template(monkeypatch):
    scene = _scene()
    scene.current[100:110, 100:180] = 2  # the can and the cube beside it, merged into one instance
    scene.height = np.where(scene.current >= 0, 0.03, 0.0).astype(np.float32)
    placer = _placer(scene)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.0, 0.0))
    cube = np.zeros((N, N), bool)
    cube[100:110, 150:180] = True
    _lift_leaves(monkeypatch, scene, placer, stays=cube | (scene.current == 3))
    placer._lift_checked = False
    placer._drop_left_behind(_obs())
    view, _ = placer._grasp
    assert view.mask[100:110, 100:148].all() and not view.mask[:, 148:].any()  # the can, and its rim kept off
    assert placer.last_left_behind == 10 * 32
    # The pairing was the merged instance's: the can goes to a buffer, never to the bin.
    assert not placer._matched and placer._maybe and placer._region is None


def test_a_paired_object_that_came_up_whole_keeps_its_template(monkeypatch):
    scene = _scene()
    placer = _placer(scene)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.0, 0.0))
    stays = np.zeros((N, N), bool)
    stays[100:110, 136:140] = True  # a few cells at the rim read unchanged (depth noise)
    _lift_leaves(monkeypatch, scene, placer, stays=stays | (scene.current == 3))
    placer._drop_left_behind(_obs())
    view, _ = placer._grasp
    assert np.array_equal(view.mask, scene.current == 2) and placer.last_left_behind == 0
    # Piece 1, cut off it, came up too: it keeps no standing cells (next test), not the template.
    assert placer.last_lifted == [1] and np.array_equal(placer._region, scene.goal == 7)


def test_nothing_that_came_up_with_the_hand_stands_on_the_table(monkeypatch):
    """The held instance, the piece lifted with it and their rims are off the table now: a spoon
    set 2 cm off its goal took the goal with its own rim and went to a buffer (rot 79)."""
    from declutter.policies.place.policy import PlaceDecision

    scene = _scene()
    scene.height[98:112, 78:142] = 0.02  # the rims of 1 and 2, which their masks miss
    placer = _placer(scene)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.0, 0.0))
    _lift_leaves(monkeypatch, scene, placer, stays=scene.current == 3)
    seen = {}

    def decide(*a, **k):
        seen["now"] = a[7]
        return PlaceDecision("bin")

    monkeypatch.setattr(placer.policy, "decide", decide)
    monkeypatch.setattr(placer, "_goal_view", lambda obs: (scene.color, scene.height, None))
    placer.plan(_obs())
    now = seen["now"]
    assert not now[95:115, 75:145].any()  # 1, 2 and their rims
    assert (now[scene.current == 3] == 0.02).all() and (now[scene.current == 4] == 0.02).all()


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
    assert back.primitive == "place" and back.info["to"] == "back" and back.info["goal_taken"]
    assert (back.x, back.y, back.yaw) == (0.45, 0.02, 0.3)
    assert placer.plan(obs).primitive == "place_in_bin"  # that failed too: the bin, not a loop


def test_the_placer_says_whether_it_buffered_a_target_because_its_goal_was_taken(monkeypatch):
    """The sequencer makes such a target wait for its goal to clear; one buffered because its
    goal was out of reach twice may be grasped again at once (another grasp may reach it)."""
    from declutter.policies.place.policy import PlaceDecision

    scene = _scene()
    placer = _placer(scene)
    img = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    obs = Observation(img, depth, img, depth, np.array([[615.0, 0, 320], [0, 615, 240], [0, 0, 1]]), np.eye(4), True)
    buffer = PlaceDecision("buffer", 0.4, 0.1, 0.0)
    monkeypatch.setattr(placer.policy, "decide_buffer", lambda *a, **k: buffer)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    monkeypatch.setattr(placer.policy, "decide", lambda *a, **k: buffer)  # its goal is taken
    taken = placer.plan(obs)
    assert taken.info["to"] == "buffer" and taken.info["goal_taken"]
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    monkeypatch.setattr(placer.policy, "decide", lambda *a, **k: PlaceDecision("goal", 0.6, 0.1, 0.0))
    for _ in range(2):  # two places at the goal the arm could not execute
        tried = placer.plan(obs)
        assert tried.info["to"] == "goal" and not tried.info["goal_taken"]
    out_of_reach = placer.plan(obs)
    assert out_of_reach.info["to"] == "buffer" and not out_of_reach.info["goal_taken"]


def test_a_target_picked_up_where_its_last_buffer_move_set_it_down_is_not_buffered_again(monkeypatch):
    """Judged by the object's centre, not the grasp point: a screwdriver buffered 3 cm off and
    grasped elsewhere along it was buffered again (rot episode 0)."""
    from declutter.policies.place.policy import PlaceDecision

    scene = _scene()
    placer = _placer(scene)
    img = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    obs = Observation(img, depth, img, depth, np.array([[615.0, 0, 320], [0, 615, 240], [0, 0, 1]]), np.eye(4), True)
    asked = []

    def decide(*a, **k):
        asked.append(k["allow_buffer"])
        return PlaceDecision("buffer", 0.45, 0.02, 0.3)  # set down where it was picked up

    monkeypatch.setattr(placer.policy, "decide", decide)
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    assert placer.plan(obs).info["to"] == "buffer"
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.07, 0.3))  # 5 cm along it this time
    placer.plan(obs)
    assert asked == [True, False]


def test_the_goal_view_tells_what_the_goal_image_does_not_see():
    from declutter.simulation.camera import CameraConfig, depth_to_points, look_at
    from declutter.simulation.heightmap import project_heightmap

    cam = CameraConfig()
    pose = look_at(cam.position, cam.target, cam.up)
    rays = depth_to_points(np.ones((cam.height, cam.width), np.float32), cam.intrinsics, pose) - pose[:3, 3]
    depth = (-pose[2, 3] / rays[..., 2]).astype(np.float32)  # the bare table
    rgb = np.full((cam.height, cam.width, 3), 128, np.uint8)
    placer = _placer(_scene())
    assert not placer._goal_view(Observation(rgb, depth, rgb, depth, cam.intrinsics, pose, holding=True))[2].any()
    depth = depth.copy()
    depth[200:260, 280:360] *= 0.8  # something standing: what lies behind it is hidden
    obs = Observation(rgb, depth, rgb, depth, cam.intrinsics, pose, holding=True)
    color, height, unseen = placer._goal_view(obs)
    want_color, want_height = project_heightmap(rgb, depth, cam.intrinsics, pose, placer.policy.workspace)
    assert np.array_equal(color, want_color) and np.array_equal(height, want_height) and height.dtype == np.float32
    assert unseen.sum() > 1000 and not unseen[height > 0.01].any()
    placer.buffers_in_view = False
    placer.reset()
    assert placer._goal_view(obs)[2] is None


def test_a_mostly_hidden_piece_paired_with_the_held_objects_goal_is_judged_on_what_shows():
    # rot-swap episode 84: a spoon's bowl, cut off the grasped handle, showed a fifth of itself
    # past the hand, all emptied; both pieces were paired with the spoon's goal.
    scene = _scene()
    scene.match[1] = 7  # the grasped instance 1 and instance 2 share goal 7: pieces of one object
    masks = SequencerInstanceMasks(SimpleNamespace(last_scene=scene, uses_ground_truth=False))
    gone = (scene.current == 1) | (scene.current == 2) | (scene.current == 4)
    seen = np.ones((N, N), bool)
    seen[100:110, 100:132] = False  # four fifths of 2 under the hand
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [2, 4]
    scene.match[1] = None  # not a piece of it: too little left to tell, as before
    assert masks.lifted_with(_obs(), 1, gone, seen, 0.5) == [4]


def test_places_the_arm_model_finds_out_of_reach_are_not_tried(monkeypatch):
    """The next best turn is asked for instead (rot episode 44: a plum turned to yaws the arm
    could not reach, three grasps in a row); with no turn in reach, a buffer."""
    from declutter.policies.place.policy import PlaceDecision

    scene = _scene()
    placer = _placer(scene)
    placer.arm = SimpleNamespace(reaches_place=lambda x, y, yaw, grasp_z, lift=0.0: yaw > 1.0)
    img = np.zeros((480, 640, 3), np.uint8)
    depth = np.full((480, 640), 1.0, np.float32)
    obs = Observation(img, depth, img, depth, np.array([[615.0, 0, 320], [0, 615, 240], [0, 0, 1]]), np.eye(4), True)
    asked = []

    def decide(*a, **k):
        asked.append(list(k["avoid_turns"]))
        turn = 0.5 * len(k["avoid_turns"])  # the next best turn past those ruled out
        return PlaceDecision("goal", 0.6, 0.1, 0.3 + turn, turn)

    monkeypatch.setattr(placer.policy, "decide", decide)
    monkeypatch.setattr(placer.policy, "decide_buffer", lambda *a, **k: PlaceDecision("buffer", 0.4, 0.1, 1.2))
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    placed = placer.plan(obs)
    assert placed.info["to"] == "goal" and placed.yaw > 1.0 and asked == [[], [0.0], [0.0, 0.5]]
    placer.arm = SimpleNamespace(reaches_place=lambda *a, **k: False)  # nothing reaches: no place is tried
    placer.observe_grasp(_obs(), 2, Action("grasp", 0.45, 0.02, 0.3))
    assert placer.plan(obs).info["to"] == "buffer"
