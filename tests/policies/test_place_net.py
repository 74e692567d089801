import math

import numpy as np
import pytest
import torch

from declutter.agents.graspers.masks import TargetView
from declutter.policies.place import PlaceConfig, PlaceNet
from declutter.policies.place.modeling import correlate, turn
from declutter.policies.place.policy import PlacePolicy, wrist_yaw
from declutter.simulation.robot import Panda
from declutter.training.place import rotation_target

TINY = PlaceConfig(features=4, widths=(4, 8), crop=21, inference_rotations=8)


def _tiny_net() -> PlaceNet:
    """An untrained tiny net, the same every run (torch's global seed differs per process)."""
    with torch.random.fork_rng():
        torch.manual_seed(0)
        return PlaceNet(TINY)


@pytest.mark.parametrize("centre", [(14, 24), (3, 3), (36, 37)])
def test_correlation_peaks_where_the_template_was_cut(centre):
    g = torch.randn(3, 40, 40, generator=torch.Generator().manual_seed(0))
    r, c = centre
    t = torch.nn.functional.pad(g, (4, 4, 4, 4))[:, r : r + 9, c : c + 9][None]  # centred on (r, c)
    s = correlate(g, t)
    assert divmod(int(s[0].argmax()), 40) == (r, c)


@pytest.mark.parametrize("window", [(10, 20, 5, 30), (0, 40, 0, 40), (0, 3, 35, 40), (39, 40, 0, 1)])
def test_a_window_of_the_correlation_equals_that_part_of_the_full_one(window):
    gen = torch.Generator().manual_seed(1)
    g, t = torch.randn(3, 40, 40, generator=gen), torch.randn(5, 3, 9, 9, generator=gen)
    r0, r1, c0, c1 = window
    part = correlate(g, t, window)
    assert part.shape == (5, r1 - r0, c1 - c0)
    assert torch.allclose(part, correlate(g, t)[:, r0:r1, c0:c1], atol=1e-4)
    with pytest.raises(ValueError, match="window"):
        correlate(g, t, (0, 41, 0, 5))


def test_turning_a_template_turns_its_content_counterclockwise():
    m = torch.zeros(1, 33, 33)
    m[0, 16:30, 16] = 1  # a ray along +rows = world +x (yaw 0)
    for k in (2, 4, 6):
        a = 2 * math.pi * k / 16
        out = turn(m, torch.tensor([a]))[0, 0]
        assert out[round(16 + 10 * math.cos(a)), round(16 + 10 * math.sin(a))] > 0.9


def test_rotation_targets_follow_symmetry():
    p = rotation_target(0.0, 1, 16)
    assert p[0] == pytest.approx(1.0) and p.sum() == pytest.approx(1.0)
    p = rotation_target(math.pi / 16, 2, 16)  # half-way between bins 0 and 1, and again at pi
    assert p[[0, 1, 8, 9]].tolist() == pytest.approx([0.25] * 4)
    assert rotation_target(1.0, 0, 16).tolist() == pytest.approx([1 / 16] * 16)


def test_wrist_yaw_stays_in_the_window():
    for a in np.linspace(-math.pi, math.pi, 17):
        y = wrist_yaw(math.pi / 2, float(a))
        assert y is None or (
            Panda.wrist_can_turn_to(y)
            and math.isclose(math.remainder(y - math.pi / 2 - a, 2 * math.pi), 0, abs_tol=1e-9)
        )


def _block_scene():
    color = np.full((256, 256, 3), 100, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[60:80, 60:100] = 0.04  # the object to place, 4 x 8 cm
    mask = height > 0.01
    goal_h = np.zeros_like(height)
    goal_h[160:180, 150:190] = 0.04
    return color, height, mask, goal_h


def test_policy_sends_to_the_bin_goal_or_buffer():
    color, height, mask, goal_h = _block_scene()
    net = _tiny_net()
    policy = PlacePolicy(net)
    args = (color, goal_h, color, height, mask, (0.5 - 0.256 + 0.14, -0.256 + 0.16), math.pi / 2)
    now = np.where(mask, 0.0, height)
    with torch.no_grad():
        net.none_logit.fill_(1e9)
    assert policy.decide(*args, now).to == "bin"
    with torch.no_grad():
        net.none_logit.fill_(-1e9)
    d = policy.decide(*args, now)
    assert d.to in ("goal", "buffer") and Panda.wrist_can_turn_to(d.yaw)
    # A buffer covers nothing standing now: with free table only in a strip along the near
    # edge (x < 0.244 + 8 cm), the object (4 cm along x) goes there, unturned.
    full = np.full_like(height, 0.05)
    full[:40, :] = 0.0
    b = policy.decide_buffer(TargetView(color, height, mask), args[5], args[6], full, goal_h)
    assert b.to == "buffer" and b.x < 0.30 and b.yaw == args[6] and b.turn == 0.0


def test_a_matched_goal_region_confines_the_place_and_overrides_the_none_logit():
    color, height, mask, goal_h = _block_scene()
    net = _tiny_net()
    policy = PlacePolicy(net)
    with torch.no_grad():
        net.none_logit.fill_(1e9)  # PlaceNet alone would bin it
    region = goal_h > 0.01  # the goal object perception matched to the grasped one
    grasp = (0.5 - 0.256 + 0.14, -0.256 + 0.16)
    now = np.where(mask, 0.0, height)
    d = policy.decide(color, goal_h, color, height, mask, grasp, math.pi / 2, now, goal_region=region)
    assert d.to == "goal"
    # The grasp cell lands on the region (within its 2-cell margin of 4 mm cells).
    xs, ys = np.nonzero(region)
    ws = policy.workspace
    assert ws.bounds[0, 0] + xs.min() * 0.002 - 0.01 <= d.x <= ws.bounds[0, 0] + xs.max() * 0.002 + 0.01
    assert ws.bounds[1, 0] + ys.min() * 0.002 - 0.01 <= d.y <= ws.bounds[1, 0] + ys.max() * 0.002 + 0.01
    with pytest.raises(ValueError, match="goal region must be a"):
        policy.decide(color, goal_h, color, height, mask, grasp, 0.0, now, goal_region=region[:100])


def test_the_hand_is_kept_off_a_tall_neighbour_of_the_goal():
    from declutter.simulation.gripper import gripper_hits

    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    grasp = (0.5 - 0.256 + 0.14, -0.256 + 0.16)
    now = np.where(mask, 0.0, height)
    tip = 0.01
    free = policy.decide(
        color, goal_h, color, height, mask, grasp, 0.0, now, goal_region=goal_h > 0.01, fingertip_z=tip
    )
    assert free.to == "goal" and free.lift == 0.0  # nothing stands near the goal
    # An 8 cm wall 8.6-10 cm around the goal's centre: beyond the fingers, under the hand at the
    # usual height, so the object is let go higher up. The matched footprint is the goal's
    # centre, so every pose the untrained network may pick lies within 1.2 cm of it.
    rr, cc = np.mgrid[0:256, 0:256]
    ring = (np.hypot(rr - 170, cc - 170) > 43) & (np.hypot(rr - 170, cc - 170) < 50)  # 2 mm cells
    tall = np.where(ring, 0.08, now)
    centre = np.zeros_like(mask)
    centre[168:172, 168:172] = True
    d = policy.decide(color, goal_h, color, height, mask, grasp, 0.0, tall, goal_region=centre, fingertip_z=tip)
    assert d.to == "goal" and d.lift > 0.0
    from declutter.policies.push_grasp.inputs import standing_points

    points = standing_points(tall, policy.workspace, d.x, d.y)
    assert not gripper_hits(points, (d.x, d.y), d.yaw, 0.0, 0.0, tip + d.lift)


def test_a_match_landing_on_something_standing_gives_way_to_the_best_free_pose_on_a_free_goal():
    from declutter.policies.place.policy import GOAL_TAKEN_CELLS

    color, height, mask, _ = _block_scene()
    policy = PlacePolicy(_tiny_net())
    region = np.zeros_like(mask)
    region[100:200, 100:200] = True  # a large goal, 20 x 20 cm
    now = np.where(mask, 0.0, height)
    now[100:110, 100:110] = 0.05  # a 2 x 2 cm block on it: too little to take the goal (covers)
    grasp = (0.5 - 0.256 + 0.14, -0.256 + 0.16)
    scores = policy.net.scores

    def peak_on_the_obstacle(goal_feats, template, angles, window):
        out = scores(goal_feats, template, angles, window).clone()
        out[0, 52 - window[0], 52 - window[2]] += 30.0  # network cell (52, 52): 2 mm cell (104, 104)
        return out

    policy.net.scores = peak_on_the_obstacle
    blank = np.zeros_like(height)
    d = policy.decide(color, blank, color, height, mask, grasp, 0.0, now, goal_region=region)
    assert d.to == "goal" and d.overlap < GOAL_TAKEN_CELLS and d.match_overlap >= GOAL_TAKEN_CELLS
    assert np.hypot(*np.subtract(policy.cell(d.x, d.y), (52, 52))) > 3  # the match's spot passed over
    # With nothing standing there, the match itself is taken.
    d = policy.decide(color, blank, color, height, mask, grasp, 0.0, blank, goal_region=region)
    assert np.hypot(*np.subtract(policy.cell(d.x, d.y), (52, 52))) <= 3 and d.match_overlap == 0.0


def test_place_checkpoint_of_another_architecture_is_refused(tmp_path):
    _tiny_net().save_pretrained(tmp_path / "m")
    import json

    meta = json.loads((tmp_path / "m" / "config.json").read_text())
    meta["config"]["features"] = 8
    (tmp_path / "m" / "config.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="do not fit the PlaceNet architecture"):
        PlaceNet.from_pretrained(tmp_path / "m")
    with pytest.raises(ValueError, match="crop must be odd"):
        PlaceConfig(crop=20)


def test_an_anchored_template_moves_the_grasp_point_rigidly_with_the_object():
    # Grasped 3 cm from its centre, matched from its centre: wherever the untrained network
    # puts the centre, the grasp point lands at the same offset turned by the chosen turn.
    from declutter.policies.place.policy import carry, grasp_point

    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    ws = policy.workspace
    anchor = grasp_point(mask, ws)
    grasp = anchor + np.array([0.0, 0.03])
    now = np.where(mask, 0.0, height)
    d = policy.decide(color, goal_h, color, height, mask, tuple(grasp), 0.0, now, anchor_xy=tuple(anchor))
    assert d.to == "goal"
    offset = np.array([-math.sin(d.turn), math.cos(d.turn)]) * 0.03  # (0, 3 cm) turned with the object
    centre = np.array([d.x, d.y]) - offset
    assert np.allclose(carry(grasp, anchor, centre, d.turn), [d.x, d.y])
    c = (centre - ws.bounds[:, 0]) / (ws.pixel_size * TINY.input_stride)
    assert np.allclose(c - np.floor(c), 0.5, atol=1e-6)  # the centre, not the grasp, is on a cell's middle
    b = policy.decide_buffer(TargetView(color, height, mask), tuple(grasp), 0.0, now, goal_h, tuple(anchor))
    c = (np.array([b.x, b.y]) - (grasp - anchor) - ws.bounds[:, 0]) / (ws.pixel_size * TINY.input_stride)
    assert b.to == "buffer" and np.allclose(c - np.floor(c), 0.5, atol=1e-6)


def test_the_turn_stays_near_the_matchers_estimate_and_avoids_a_failed_one():
    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())  # 8 rotations: 45 degree steps
    grasp = (0.5 - 0.256 + 0.14, -0.256 + 0.16)
    now = np.where(mask, 0.0, height)
    for prior in (math.pi / 2, math.pi, -math.pi / 2):
        d = policy.decide(color, goal_h, color, height, mask, grasp, 1.0, now, turn_prior=prior)
        assert abs(math.remainder(d.turn - prior, 2 * math.pi)) <= math.radians(45) + 1e-6
    d = policy.decide(color, goal_h, color, height, mask, grasp, 1.0, now, turn_prior=math.pi, avoid_turns=[math.pi])
    assert abs(math.remainder(d.turn - math.pi, 2 * math.pi)) == pytest.approx(math.radians(45))


def test_the_matchers_estimate_refines_the_turn_within_one_rotation_step():
    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())  # 8 rotations: 45 degree steps
    grasp = (0.5 - 0.256 + 0.14, -0.256 + 0.16)
    now = np.where(mask, 0.0, height)
    prior = math.pi / 2 + 0.1
    d = policy.decide(color, goal_h, color, height, mask, grasp, 1.0, now, turn_prior=prior)
    assert math.remainder(d.turn - prior, 2 * math.pi) == pytest.approx(0.0)
    assert d.yaw == pytest.approx(wrist_yaw(1.0, d.turn))


def test_the_grasp_yaw_is_chosen_so_the_expected_turn_is_reachable():
    from declutter.agents.placers.learned import grasp_yaw_for_turn
    from declutter.simulation.robot import WRIST_YAW_WINDOW

    for yaw in np.linspace(0.0, math.pi, 7):
        for turn_by in np.linspace(-math.pi, math.pi, 13):
            y = grasp_yaw_for_turn(float(yaw), float(turn_by))
            assert Panda.wrist_can_turn_to(y)
            assert math.isclose(math.remainder(y - yaw, math.pi), 0.0, abs_tol=1e-9)  # the same grasp
            reachable = [
                wrist_yaw(r, float(turn_by)) is not None
                for r in (yaw, yaw + math.pi, yaw - math.pi)
                if Panda.wrist_can_turn_to(r)
            ]
            assert (wrist_yaw(y, float(turn_by)) is not None) == any(reachable)
    # 4.0 rad leaves a turn of +1.5 rad outside the window; half a turn round does not.
    assert wrist_yaw(4.0, 1.5) is None and WRIST_YAW_WINDOW[0] <= grasp_yaw_for_turn(4.0, 1.5) < 4.0


def test_a_buffer_the_arm_could_not_reach_is_not_chosen_again():
    # The nearest free spot was tried three times over (out of reach), then the target binned.
    from declutter.policies.place.policy import AVOID_BUFFER_M

    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    view, grasp, now = TargetView(color, height, mask), (0.5 - 0.256 + 0.14, -0.256 + 0.16), np.where(mask, 0.0, height)
    first = policy.decide_buffer(view, grasp, 0.0, now, goal_h)
    second = policy.decide_buffer(view, grasp, 0.0, now, goal_h, avoid=[(first.x, first.y)])
    assert first.to == second.to == "buffer"
    assert math.hypot(second.x - first.x, second.y - first.y) >= AVOID_BUFFER_M
    everywhere = [(x, y) for x in np.arange(0.2, 0.8, 0.04) for y in np.arange(-0.3, 0.3, 0.04)]
    assert policy.decide_buffer(view, grasp, 0.0, now, goal_h, avoid=everywhere).to == "bin"


def test_a_stray_seen_on_a_moved_grid_is_brought_back_to_the_nearest_free_spot_on_the_workspace():
    from declutter.agents.graspers.masks import TargetView, grid_over

    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    ws = policy.workspace
    moved = grid_over(ws, 0.5, -0.33)  # the block lies off the workspace, at y = -0.33
    r0, c0 = moved.to_pixel(0.5, -0.33)
    stray = np.zeros_like(height)
    stray[r0 - 10 : r0 + 10, c0 - 20 : c0 + 20] = 0.04
    view = TargetView(color, stray, stray > 0.01)
    anchor = moved.mask_xy(view.mask).mean(axis=0)
    d = policy.decide_buffer(view, anchor, 0.0, np.zeros_like(height), goal_h, anchor, view_grid=moved)
    assert d.to == "buffer" and d.yaw == 0.0
    b = ws.bounds
    # Whole on the workspace (the block is 8 cm along y) and as near to where it lay as that allows.
    assert abs(d.x - 0.5) < 0.01 and b[1, 0] + 0.04 <= d.y < b[1, 0] + 0.07


def test_a_buffer_keeps_further_from_goals_than_from_what_stands_now():
    # An object buffered 8 mm from a goal merged with the object placed on that goal later, and
    # the segmenter's merged instance lost its pairing (rot-swap-sel episodes 1, 33 and 39).
    color, height, mask, _ = _block_scene()
    goal_h = np.where(mask, 0.04, 0.0).astype(np.float32)  # it lies on another object's goal
    policy = PlacePolicy(_tiny_net())
    view, grasp, now = TargetView(color, height, mask), (0.5 - 0.256 + 0.14, -0.256 + 0.16), np.where(mask, 0.0, height)
    ws = policy.workspace

    def gap_to_goal() -> float:
        d = policy.decide_buffer(view, grasp, 0.0, now, goal_h)
        assert d.to == "buffer"
        goal = np.argwhere(goal_h > 0.01) * ws.pixel_size
        placed = np.argwhere(mask) * ws.pixel_size + (np.array([d.x, d.y]) - np.asarray(grasp))
        return float(np.min(np.linalg.norm(goal[:, None] - placed[None], axis=2)))

    assert gap_to_goal() >= 0.015  # 8 mm before: the merge


def test_a_buffer_keeps_out_of_the_goal_images_blind_spots_while_there_is_room():
    # rot-swap episode 52: a padlock buffered behind the soup can's goal vanished from view
    # when the can was set there, and nothing was left to do with the padlock's goal unfilled.
    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    view, grasp, now = TargetView(color, height, mask), (0.5 - 0.256 + 0.14, -0.256 + 0.16), np.where(mask, 0.0, height)
    ws = policy.workspace
    first = policy.decide_buffer(view, grasp, 0.0, now, goal_h)
    unseen = np.zeros_like(mask)
    r, c = ws.to_pixel(first.x, first.y)
    unseen[max(r - 40, 0) : r + 40, max(c - 40, 0) : c + 40] = True  # a blind spot round it
    second = policy.decide_buffer(view, grasp, 0.0, now, goal_h, goal_unseen=unseen)
    assert second.to == "buffer" and math.hypot(second.x - first.x, second.y - first.y) > 0.02
    shift = np.round((np.array([second.x, second.y]) - np.asarray(grasp)) / ws.pixel_size).astype(int)
    cells = np.argwhere(mask) + shift
    assert not unseen[cells[:, 0], cells[:, 1]].any()  # the block lands where the camera sees it
    # Where every free cell is blind, the nearest one as before (not the bin).
    blind = policy.decide_buffer(view, grasp, 0.0, now, goal_h, goal_unseen=np.ones_like(mask))
    assert (blind.to, blind.x, blind.y) == (first.to, first.x, first.y)
    with pytest.raises(ValueError, match="goal_unseen"):
        policy.decide_buffer(view, grasp, 0.0, now, goal_h, goal_unseen=np.ones((10, 10), bool))


def test_a_buffer_keeps_the_open_fingers_off_what_stands_beside_it():
    # rot-clutter-sel episode 1 (session 33): a screwdriver buffered 3 cm from a standing soup
    # can knocked it over as the fingers opened; the free-table check saw the object's footprint.
    from declutter.policies.push_grasp.inputs import standing_points
    from declutter.simulation.gripper import gripper_hits

    color, height, mask, goal_h = _block_scene()
    policy = PlacePolicy(_tiny_net())
    view, grasp, now = TargetView(color, height, mask), (0.5 - 0.256 + 0.14, -0.256 + 0.16), np.where(mask, 0.0, height)
    tip = 0.01
    first = policy.decide_buffer(view, grasp, 0.0, now, goal_h)
    ws = policy.workspace
    # A 10 cm post just past where the open fingers (closing axis at yaw 0: along x) would reach.
    r, c = ws.to_pixel(first.x + 0.045, first.y)
    tall = now.copy()
    tall[r : r + 5, c - 2 : c + 3] = 0.10
    points = standing_points(tall, ws, first.x, first.y)
    assert gripper_hits(points, (first.x, first.y), first.yaw, 0.0, 0.0, tip)  # the old choice hits it
    d = policy.decide_buffer(view, grasp, 0.0, tall, goal_h, fingertip_z=tip)
    assert d.to == "buffer" and d.yaw == first.yaw
    points = standing_points(tall, ws, d.x, d.y)
    assert not gripper_hits(points, (d.x, d.y), d.yaw, 0.0, 0.0, tip + d.lift)
    # Without a release height there is no check: the nearest free spot, as before.
    same = policy.decide_buffer(view, grasp, 0.0, tall, goal_h)
    assert (same.x, same.y) == (first.x, first.y)
