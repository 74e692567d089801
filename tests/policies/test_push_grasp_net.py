import math

import numpy as np
import pytest
import torch
from torch.nn import functional as F

from declutter.policies.push_grasp import PushGraspConfig, PushGraspNet
from declutter.policies.push_grasp.inputs import HeightmapError, cell_to_world, network_input
from declutter.policies.push_grasp.modeling import rotation_grid
from declutter.policies.push_grasp.policy import PushGraspPolicy, action_masks
from declutter.simulation.heightmap import WorkspaceConfig
from declutter.training.replay import PrioritizedReplay

TINY = PushGraspConfig(trunk="tiny", width=8, head_width=8)


def _scene():
    color = np.full((256, 256, 3), 120, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[100:140, 110:130] = 0.05  # a 4 x 8 cm block
    mask = height > 0.01
    return color, height, mask


@pytest.mark.parametrize("k", [0, 1, 3, 4, 6, 9, 13])
def test_rotation_puts_the_action_direction_along_rows(k):
    n, c, a = 65, 32, 2 * math.pi * k / 16
    img = torch.zeros(1, 1, n, n)
    for t in range(25):  # a ray from the centre along yaw a: (row, col) = (cos a, sin a)
        img[0, 0, round(c + t * math.cos(a)), round(c + t * math.sin(a))] = 1
    turned = F.grid_sample(img, rotation_grid(torch.tensor([a]), n), align_corners=False)[0, 0]
    rows, cols = np.nonzero(turned.numpy() > 0.3)
    assert rows.min() >= c - 1 and rows.max() >= c + 20 and cols.min() >= c - 1 and cols.max() <= c + 1
    back = F.grid_sample(turned[None, None], rotation_grid(torch.tensor([a]), n, inverse=True), align_corners=False)
    assert float(back[0, 0, round(c + 15 * math.cos(a)), round(c + 15 * math.sin(a))]) > 0.3


def test_q_maps_cover_both_heads_and_every_rotation():
    net = PushGraspNet(TINY).eval()
    q = net.q_maps(network_input(*_scene(), TINY))
    assert q.shape == (2, 16, 128, 128) and torch.isfinite(q).all()


def test_bad_heightmaps_are_refused_with_the_problem_named():
    color, height, mask = _scene()
    with pytest.raises(HeightmapError, match="height map must be"):
        network_input(color, height[:200], mask, TINY)
    bad = height.copy()
    bad[3, 3] = np.nan
    with pytest.raises(HeightmapError, match="NaN"):
        network_input(color, bad, mask, TINY)
    with pytest.raises(HeightmapError, match="empty"):
        network_input(color, height, np.zeros_like(mask), TINY)
    with pytest.raises(ValueError, match="expected input"):
        PushGraspNet(TINY)(torch.zeros(1, 4, 128, 128), torch.zeros(1, dtype=torch.long))


def test_grasps_stay_on_the_target_and_pushes_start_on_free_table():
    color, height, mask = _scene()
    policy = PushGraspPolicy(PushGraspNet(TINY))
    push, grasp = action_masks(height, mask, TINY, WorkspaceConfig())
    assert grasp.sum() == mask.reshape(128, 2, 128, 2).any(axis=(1, 3)).sum()
    assert not (push & grasp).any() and push.any()
    rng = np.random.default_rng(0)
    for _ in range(20):
        d = policy.decide(color, height, mask, epsilon=1.0, rng=rng)
        cells = mask[2 * d.row : 2 * d.row + 2, 2 * d.col : 2 * d.col + 2]
        assert cells.any() if d.primitive == "grasp" else height[2 * d.row, 2 * d.col] < 0.01
    a = [policy.decide(color, height, mask, 1.0, np.random.default_rng(5)).to_dict() for _ in range(2)]
    assert a[0] == a[1]  # same seed, same exploration


def test_checkpoint_of_another_architecture_is_refused(tmp_path):
    PushGraspNet(TINY).save_pretrained(tmp_path / "tiny")
    import json

    cfg = json.loads((tmp_path / "tiny" / "config.json").read_text())
    cfg["config"]["trunk"] = "compact"
    (tmp_path / "tiny" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="do not fit the PushGraspNet architecture"):
        PushGraspNet.from_pretrained(tmp_path / "tiny")
    from declutter.policies.simgnn import SimGNN

    SimGNN().save_pretrained(tmp_path / "simgnn")
    with pytest.raises(ValueError, match="not a PushGraspNet"):
        PushGraspNet.from_pretrained(tmp_path / "simgnn")


def test_replay_samples_by_priority_and_round_trips():
    buf = PrioritizedReplay(4, 128)
    x = network_input(*_scene(), TINY)
    for i in range(6):  # wraps around: capacity 4
        buf.add(x, (i % 2, i, 10 + i, 20 + i), label=0.1 * i, error=10.0 if i == 5 else 0.0)
    assert len(buf) == 4 and buf.next == 2
    picks = [int(buf.sample(1, np.random.default_rng(s)).index[0]) for s in range(40)]
    assert picks.count(1) > 20  # slot 1 holds the experience with the large error
    tensors, meta = buf.state()
    again = PrioritizedReplay.from_state(tensors, meta)
    b1, b2 = buf.sample(2, np.random.default_rng(3)), again.sample(2, np.random.default_rng(3))
    assert torch.equal(b1.inputs, b2.inputs) and torch.equal(b1.actions, b2.actions)
    assert torch.allclose(buf.inputs(np.array([0]))[0, 3], x[0, 3], atol=1e-2)


def test_keep_clear_picks_a_grasp_whose_hand_misses_a_tall_neighbour():
    from declutter.policies.push_grasp.inputs import standing_points
    from declutter.simulation.gripper import gripper_hits
    from declutter.simulation.primitives import grasp_target_z
    from declutter.simulation.robot import FINGERTIP_BELOW_TARGET

    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[120:136, 120:136] = 0.03  # the target, 3.2 cm square
    height[100:156, 160:172] = 0.10  # a 10 cm wall 6 cm beside it, along +y
    mask = (height > 0.01) & (height < 0.05)
    q = torch.zeros(2, TINY.rotations, 128, 128)
    q[1, 0] = 1.0  # the network prefers closing along x...
    q[1, 4] = 2.0  # ...and most of all along y, the hand swinging over the wall
    policy = PushGraspPolicy(PushGraspNet(TINY))
    plain = policy.decide(color, height, mask, q=q)
    clear = policy.decide(color, height, mask, q=q, keep_clear=True)
    points = standing_points(height, policy.workspace, clear.x, clear.y, exclude=mask)

    def hits(d):
        return gripper_hits(points, (d.x, d.y), d.yaw, 0.0, 0.0, grasp_target_z(d.z) - FINGERTIP_BELOW_TARGET)

    assert plain.rotation == 4 and hits(plain)
    assert clear.primitive == "grasp" and not hits(clear) and clear.rotation == 0


def test_a_grasp_is_slid_along_its_closing_axis_to_the_middle_of_the_target():
    from declutter.policies.push_grasp.policy import CENTRE_SHIFT_MAX, centred_grasp
    from declutter.simulation.heightmap import WorkspaceConfig

    ws = WorkspaceConfig()
    rr, cc = np.mgrid[0:256, 0:256]
    disc = np.hypot(rr - 128, cc - 128) < 17  # a 6.8 cm can at the workspace centre (0.5, 0)
    points = ws.mask_xy(disc)
    x, y = ws.to_world(128, 128)
    cx, cy = centred_grasp(points, x + 0.02, y, 0.0)  # 2 cm off along the closing axis (x)
    assert abs(cx - x) < 0.003 and cy == pytest.approx(y)
    cx, cy = centred_grasp(points, x, y + 0.02, 0.0)  # off across it: left alone
    assert (cx, cy) == pytest.approx((x, y + 0.02), abs=0.003)
    bar = (abs(rr - 128) < 40) & (abs(cc - 128) < 3)  # 16 cm along x: wider than the open fingers
    assert centred_grasp(ws.mask_xy(bar), x + 0.02, y, 0.0) == pytest.approx((x + 0.02, y))
    assert centred_grasp(np.zeros((0, 2)), x, y, 0.0) == (x, y)
    assert CENTRE_SHIFT_MAX <= 0.03


def test_the_agents_failed_grasp_memory_is_by_place_until_a_grasp_holds_or_a_push_moves_things():
    from declutter.policies.push_grasp.policy import Decision, FailedGraspMemory

    cfg = PushGraspConfig(trunk="tiny")
    memory = FailedGraspMemory(cfg, by_place=True)
    height = np.zeros((256, 256), np.float32)
    height[80:100, 80:100] = 0.05  # the object, still there after the grasp
    grasp = Decision("grasp", 3, 45, 45, 1.0, 0.0, 0.0, 0.0, 0.05)
    memory.grasped(7, grasp, height)
    nudged = np.roll(height, 3, axis=0)  # the failed grasp moved it a little: still remembered
    memory.update(nudged, holding=False)
    ex = memory.excluded(12)  # a new segmentation, a new id: the place is what counts
    assert ex is not None and ex[1, 3, 45, 45] and ex[1, 4, 45, 45] and ex[1, 3 + cfg.rotations // 2, 45, 45]
    assert not ex[0].any() and not ex[1, 3, 60, 60]
    memory.grasped(12, grasp, nudged)
    memory.update(np.zeros_like(height), holding=False)  # the object left with the hand
    assert memory.excluded(12) is None
    memory.grasped(7, grasp, height)
    memory.update(height, holding=False)
    push = Decision("push", 0, 10, 10, 1.0, 0.0, 0.0, 0.0, None)
    memory.grasped(7, push, height)
    memory.update(height, holding=False)  # the push changed nothing (out of reach): not again
    ex = memory.excluded(7)
    assert ex[0, 0, 10, 10] and ex[1, 3, 45, 45] and not ex[0, 1, 10, 10]
    memory.grasped(7, push, height)
    memory.update(np.roll(height, 10, axis=1), holding=False)  # this one moved things
    assert memory.excluded(7) is None
    # Training's memory forgets a failure once the scene changes.
    per_object = FailedGraspMemory(cfg)
    per_object.grasped(7, grasp, height)
    per_object.update(np.roll(height, 10, axis=0), holding=False)
    assert per_object.excluded(7) is None


def test_a_grasp_out_of_reach_rules_out_its_rotation_over_the_whole_object():
    from declutter.policies.push_grasp.policy import EXCLUDE_RADIUS, UNREACHABLE_RADIUS, Decision, FailedGraspMemory

    cfg = PushGraspConfig(trunk="tiny")
    height = np.zeros((256, 256), np.float32)
    height[80:100, 80:100] = 0.05
    grasp = Decision("grasp", 3, 45, 45, 1.0, 0.0, 0.0, 0.0, 0.05)
    far = 45 + (EXCLUDE_RADIUS + UNREACHABLE_RADIUS) // 2  # beyond an ordinary failure's reach
    for unreachable in (False, True):
        memory = FailedGraspMemory(cfg, by_place=True)
        memory.grasped(7, grasp, height)
        memory.update(height, holding=False, unreachable=unreachable)
        ex = memory.excluded(7)
        assert ex[1, 3, far, 45] == unreachable and ex[1, 4, far, 45] == unreachable
        assert not ex[1, 7, 45, 45]  # the rotation across it stays open


def test_a_target_as_wide_as_the_open_hand_is_not_grasped_that_way_round():
    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    rr, cc = np.mgrid[0:256, 0:256]
    u, v = (rr - 128 + cc - 128) / np.sqrt(2), (cc - 128 - (rr - 128)) / np.sqrt(2)
    cube = (np.abs(u) < 14.5) & (np.abs(v) < 14.5)  # a 5.8 cm cube turned 45 degrees
    height[cube] = 0.057
    q = torch.zeros(2, TINY.rotations, 128, 128)
    q[1, 0, 62:67, 62:67] = 2.0  # the network likes closing along x over the middle: across the 8.2 cm diagonal
    q[1, 2, 62:67, 62:67] = 1.0  # closing at 45 degrees, across two faces
    policy = PushGraspPolicy(PushGraspNet(TINY))
    assert policy.decide(color, height, cube, q=q, keep_clear=True).rotation == 0  # without centring: not measured
    d = policy.decide(color, height, cube, q=q, keep_clear=True, centre=True)
    assert d.primitive == "grasp" and d.rotation == 2


def test_pushes_from_a_grid_moved_off_the_workspace_end_on_it():
    from declutter.agents.graspers.masks import grid_over
    from declutter.policies.push_grasp.policy import PUSH_END_MARGIN
    from declutter.simulation.primitives import PUSH_LENGTH

    cfg = PushGraspConfig(trunk="tiny")
    home = WorkspaceConfig()
    moved = grid_over(home, 0.5, -0.33)
    height = np.zeros((256, 256), np.float32)
    mask = np.zeros((256, 256), bool)
    r, c = moved.to_pixel(0.5, -0.33)
    mask[r - 5 : r + 5, c - 5 : c + 5] = True
    height[mask] = 0.05
    push, _ = action_masks(height, mask, cfg, moved, home)
    assert push.any()
    step = moved.pixel_size * cfg.input_stride
    for k, row, col in np.argwhere(push):
        x, y = cell_to_world(row, col, moved, cfg.input_stride)
        a = cfg.angle(k)
        ex, ey = x + PUSH_LENGTH * np.cos(a), y + PUSH_LENGTH * np.sin(a)
        b = home.bounds
        assert b[0, 0] + PUSH_END_MARGIN - step <= ex <= b[0, 1] - PUSH_END_MARGIN + step
        assert b[1, 0] + PUSH_END_MARGIN - step <= ey <= b[1, 1] - PUSH_END_MARGIN + step
    on_moved_only, _ = action_masks(height, mask, cfg, moved)
    assert on_moved_only.sum() > push.sum()  # without ``home`` some pushes head off the workspace


def test_an_unreachable_grasp_is_remembered_even_over_an_object_too_low_to_stand_out():
    from declutter.policies.push_grasp.policy import Decision, FailedGraspMemory

    memory = FailedGraspMemory(PushGraspConfig(trunk="tiny"), by_place=True)
    flat = np.zeros((256, 256), np.float32)  # nothing stands out where the grasp was
    grasp = Decision("grasp", 3, 45, 45, 1.0, 0.0, 0.0, 0.0, 0.05)
    memory.grasped(7, grasp, flat)
    assert not memory.update(flat, holding=False, unreachable=True)
    assert memory.excluded(7)[1, 3, 45, 45] and memory.failed
    memory.grasped(7, grasp, flat)
    assert not memory.update(flat, holding=False)  # reached, but nothing stood there: a miss, not a hold
    assert len(memory.failed) == 2
    standing = flat.copy()
    standing[85:95, 85:95] = 0.05
    memory.grasped(7, grasp, standing)
    assert memory.update(flat, holding=False)  # something stood there and left with the hand: it held
    assert not memory.failed


def test_keep_clear_grasps_the_thick_part_of_a_target_unless_only_its_thin_part_is_clear():
    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[100:150, 120:136] = 0.035  # a handle, 10 cm along x
    height[150:196, 126:130] = 0.008  # its shaft, 9 cm on
    mask = height > 0.005
    q = torch.full((2, TINY.rotations, 128, 128), -1.0)
    q[1, 4, 60, 64] = 1.0  # the network prefers the handle, closing across it (along y)...
    q[1, 4, 90, 64] = 2.0  # ...and most of all the shaft
    policy = PushGraspPolicy(PushGraspNet(TINY))
    plain = policy.decide(color, height, mask, q=q)
    clear = policy.decide(color, height, mask, q=q, keep_clear=True)
    assert plain.row == 90 and clear.row == 60 and clear.q == 1.0
    tried = np.zeros((2, TINY.rotations, 128, 128), bool)
    tried[1, :, 50:82] = True  # every grasp on the handle (or next to it) failed already
    only_thin = policy.decide(color, height, mask, q=q, keep_clear=True, exclude=tried)
    assert only_thin.primitive == "grasp" and only_thin.row == 90  # better than no grasp


def test_keep_clear_finds_the_thick_part_when_the_best_candidates_all_lie_on_the_thin_one():
    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[100:130, 120:136] = 0.037  # a screwdriver's handle, 6 cm along x
    height[130:196, 126:130] = 0.017  # its shaft, 13 cm on
    mask = height > 0.005
    q = torch.full((2, TINY.rotations, 128, 128), -1.0)
    q[1, :, 72:98, 62:66] = 2.0  # every turn over the shaft: 416 candidates, more than are checked
    q[1, 4, 57, 64] = 1.0  # the handle, closing across it
    clear = PushGraspPolicy(PushGraspNet(TINY)).decide(color, height, mask, q=q, keep_clear=True)
    assert clear.primitive == "grasp" and clear.row == 57 and not clear.thin
    height[100:130, 120:136] = 0.017  # the same shape, thin all over: nothing on it is thin
    flat = PushGraspPolicy(PushGraspNet(TINY)).decide(color, height, mask, q=q, keep_clear=True)
    assert flat.q == 2.0 and not flat.thin  # beside the rest of it, so its best grasp is taken


def test_keep_clear_keeps_the_hand_off_the_bin_wall_beyond_the_heightmap():
    # rot-sel episode 14: a spoon at the workspace's +y edge, the bin's near wall 3.4 cm past
    # it, where the heightmap cannot show it; grasps closing along y brought the hand onto it.
    from declutter.simulation.world import BinConfig

    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[120:136, 236:252] = 0.03  # the target, its far side 8 mm from the +y edge
    mask = height > 0.01
    q = torch.zeros(2, TINY.rotations, 128, 128)
    q[1, 0] = 1.0  # closing along x
    q[1, 4] = 2.0  # closing along y: preferred, fingers and hand over the wall
    net = PushGraspNet(TINY)
    walls = PushGraspPolicy(net)
    assert len(walls.obstacles) and np.allclose(walls.obstacles[:, 2], BinConfig().wall_height)
    assert walls.decide(color, height, mask, q=q, keep_clear=True).rotation == 0
    blind = PushGraspPolicy(net, obstacles=np.zeros((0, 3)))
    assert blind.decide(color, height, mask, q=q, keep_clear=True).rotation == 4


def test_bin_wall_points_line_the_walls_tops():
    from declutter.simulation.world import BinConfig

    b = BinConfig()
    pts = b.wall_points(spacing=0.01)
    (x0, x1), (y0, y1) = b.outer_bounds
    assert pts[:, 0].min() >= x0 - 1e-9 and pts[:, 0].max() <= x1 + 1e-9
    assert pts[:, 1].min() >= y0 - 1e-9 and pts[:, 1].max() <= y1 + 1e-9
    inside = (np.abs(pts[:, 0] - b.center[0]) < b.inner_size[0] / 2) & (
        np.abs(pts[:, 1] - b.center[1]) < b.inner_size[1] / 2
    )
    assert not inside.any()  # on the walls, none over the tray's floor


@pytest.mark.parametrize("long_along_rows", [True, False])
def test_a_clear_grasp_across_the_narrow_side_comes_before_one_across_a_strip_near_the_open_hand(long_along_rows):
    from declutter.policies.push_grasp.policy import SNUG_TARGET, strip_width

    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    rr, cc = np.mgrid[0:256, 0:256]
    long, short = (np.abs(rr - 128) < 19.5), (np.abs(cc - 128) < 13)  # 7.8 by 5.2 cm, a foam brick
    brick = long & short if long_along_rows else (np.abs(cc - 128) < 19.5) & (np.abs(rr - 128) < 13)
    height[brick] = 0.05
    q = torch.zeros(2, TINY.rotations, 128, 128)
    q[1, 0, 62:67, 62:67] = 2.0  # the network's favourite: closing along x
    q[1, TINY.rotations // 4, 62:67, 62:67] = 1.0  # a quarter turn round
    policy = PushGraspPolicy(PushGraspNet(TINY))
    d = policy.decide(color, height, brick, q=q, keep_clear=True, centre=True)
    ws = WorkspaceConfig()
    cells = ws.mask_xy(brick)
    assert d.primitive == "grasp" and 0 < strip_width(cells, d.x, d.y, d.yaw) < SNUG_TARGET
    assert strip_width(cells, d.x, d.y, d.yaw + math.pi / 2) >= SNUG_TARGET  # the long side was there to take
    x, y = ws.to_world(128, 128)
    favourite_snug = strip_width(cells, x, y, TINY.angle(0)) < SNUG_TARGET
    assert d.rotation == (0 if favourite_snug else TINY.rotations // 4)


def test_keep_clear_flags_a_grasp_none_of_whose_candidates_is_clear_of_the_neighbours():
    color = np.full((256, 256, 3), 90, np.uint8)
    height = np.zeros((256, 256), np.float32)
    height[118:138, 118:138] = 0.05  # a 4 cm cube
    mask = height > 0.01
    q = torch.zeros(2, TINY.rotations, 128, 128)
    q[1, 3:6, 59:69, 59:69] = 2.0  # closing along y
    policy = PushGraspPolicy(PushGraspNet(TINY))
    assert not policy.decide(color, height, mask, q=q, keep_clear=True).crowded  # alone: clear
    height[110:146, 143:160] = 0.03  # neighbours 1 cm off both its sides along y, and its ends
    height[110:146, 96:113] = 0.03
    height[96:113, 110:146] = 0.03
    height[143:160, 110:146] = 0.03
    d = policy.decide(color, height, mask, q=q, keep_clear=True)
    assert d.primitive == "grasp" and d.rotation in (3, 4, 5) and d.crowded  # the best, flagged
