import numpy as np

from declutter.graphs.perceived import at_goal
from declutter.simulation.heightmap import WorkspaceConfig

WS = WorkspaceConfig()
RR, CC = np.mgrid[0:256, 0:256]


def test_a_round_object_a_little_off_its_goal_counts_as_placed():
    disc = np.hypot(RR - 100, CC - 100) < 12  # 4.8 cm across
    assert at_goal(np.roll(disc, 12, axis=0), disc, WS)  # 2.4 cm off: overlap < 0.6, centre near
    assert not at_goal(np.roll(disc, 20, axis=0), disc, WS)  # 4 cm off


def test_an_elongated_object_turned_wrong_is_not_placed():
    bar = (abs(RR - 100) < 4) & (abs(CC - 100) < 40)
    turned = (abs(RR - 100) < 40) & (abs(CC - 100) < 4)
    assert at_goal(bar, bar, WS) and not at_goal(turned, bar, WS)
    assert not at_goal(np.zeros_like(bar), bar, WS)


def test_a_small_unpaired_piece_touching_a_paired_object_is_a_fragment():
    from declutter.graphs.perceived import fragments

    labels = np.full((256, 256), -1, np.int32)
    labels[100:130, 100:110] = 0  # a screwdriver's handle, paired
    labels[130:138, 102:108] = 1  # its tip, split off and unpaired
    labels[200:230, 200:230] = 2  # an unpaired object on its own: a non-target
    labels[60:68, 60:68] = 3  # a small unpaired object touching nothing
    assert fragments(labels, {0: 5, 1: None, 2: None, 3: None}) == {1}
    # A shaft cut off its handle with a diagonal gap of two cells (rot episode 16) touches it;
    # one 8 mm off does not.
    labels[130:138, 102:108] = -1
    labels[132:140, 112:116] = 1
    assert fragments(labels, {0: 5, 1: None, 2: None, 3: None}) == {1}
    labels[132:140, 112:116] = -1
    labels[134:142, 114:118] = 1
    assert fragments(labels, {0: 5, 1: None, 2: None, 3: None}) == set()


def test_a_piece_reaching_a_paired_object_over_raised_unlabelled_cells_is_a_fragment():
    from declutter.graphs.perceived import fragments

    labels = np.full((256, 256), -1, np.int32)
    labels[100:130, 100:110] = 0  # a screwdriver's handle, paired
    labels[140:148, 103:107] = 1  # its tip, 2 cm past the handle: the shaft between is unlabelled
    height = np.zeros((256, 256))
    height[100:130, 100:110] = 0.03
    height[140:148, 103:107] = 0.006
    match = {0: 5, 1: None}
    assert fragments(labels, match) == set()  # touching nothing
    assert fragments(labels, match, height) == set()  # table between
    height[130:140, 104:106] = 0.008  # the shaft the heightmap shows
    assert fragments(labels, match, height) == {1}
    assert fragments(labels, {0: None, 1: None}, height) == set()  # the handle is no paired object
    height[130:140, 104:106] = 0.003  # too low to be an object
    assert fragments(labels, match, height) == set()
    labels[140:148, 103:107] = -1
    labels[150:158, 103:107] = 1  # 4 cm past the handle: too far
    height[130:150, 104:106] = 0.008
    assert fragments(labels, match, height) == set()


def test_a_goal_is_unfilled_when_nothing_is_paired_with_it_or_covers_it():
    from declutter.graphs.perceived import unfilled_goals

    goal = np.full((256, 256), -1, np.int32)
    goal[10:30, 10:30] = 0  # paired with current 5
    goal[50:70, 50:70] = 1  # nobody's, bare: unfilled
    goal[100:110, 100:120] = 2  # a piece split off goal object 0's neighbour, covered now
    current = np.full((256, 256), -1, np.int32)
    current[10:30, 10:30] = 5
    current[98:112, 98:122] = 6
    current[200:220, 200:220] = 7  # a left-over object elsewhere
    assert unfilled_goals(current, goal, {5: 0, 6: 3, 7: None}) == [1]  # 6 is paired elsewhere
    assert unfilled_goals(current, goal, {5: 0, 6: None, 7: None}, pieces={6}) == [1]  # 6 is a piece
    assert unfilled_goals(current, goal, {5: 0, 6: 2, 7: 1}) == []
    # Unpaired, 6 may be goal 2's object, unrecognised (a soup can knocked over onto its goal).
    assert unfilled_goals(current, goal, {5: 0, 6: None, 7: None}) == [1, 2]


def test_a_paired_goal_with_room_for_an_unpaired_object_is_unfilled():
    """Two goal objects merged into one goal instance: one is paired, the other left over."""
    from declutter.graphs.perceived import unfilled_goals

    goal = np.full((256, 256), -1, np.int32)
    goal[10:40, 10:70] = 0  # 1 800 cells: the brick and the padlock beside it
    current = np.full((256, 256), -1, np.int32)
    current[100:130, 100:130] = 5  # the brick, 900 cells, paired
    current[200:225, 200:230] = 6  # the padlock, 750 cells, unpaired
    assert unfilled_goals(current, goal, {5: 0, 6: None}) == [0]
    assert unfilled_goals(current, goal, {5: 0, 6: 0}) == []  # both paired: no room left
    current[150:190, 200:240] = 6  # 1 600 cells: too large for the 900 left
    assert unfilled_goals(current, goal, {5: 0, 6: None}) == []
    goal[10:40, 10:55] = 0  # 1 350 cells: 450 left, within what one object's views differ by
    goal[10:40, 55:70] = -1
    current[current == 6] = -1
    current[200:225, 200:212] = 6
    assert unfilled_goals(current, goal, {5: 0, 6: None}) == []


def test_an_unpaired_object_may_be_a_target_while_a_goal_is_unfilled_and_it_is_not_the_end():
    from declutter.graphs.perceived import PerceivedScene

    lm = np.full((256, 256), -1, np.int32)
    scene = PerceivedScene(lm, lm, {1: None, 2: 5}, done=set(), unfilled=[6])
    assert scene.may_be_target(1) and not scene.may_be_target(2)  # 2 is paired: a target anyway
    assert not PerceivedScene(lm, lm, {1: None}, set(), unfilled=[]).may_be_target(1)  # nothing left to fill
    assert not PerceivedScene(lm, lm, {1: None}, set(), unfilled=[6], endgame=True).may_be_target(1)


def test_a_placed_instance_spilling_off_its_goal_gives_up_the_spill():
    from declutter.graphs.perceived import SPILL_CELLS, split_spills

    current = np.full((256, 256), -1, np.int32)
    goal = np.full((256, 256), -1, np.int32)
    goal[100:120, 100:130] = 4  # the brick's goal
    goal[100:120, 160:180] = 5  # another goal nearby
    current[100:120, 100:130] = 1  # the brick, placed...
    current[100:120, 140:160] = 1  # ...merged with a cube beside it: 400 cells off the goal
    current[100:120, 131:134] = 1
    current[50:60, 50:60] = 2
    out, match, sources = split_spills(current, goal, {1: 4, 2: None}, done={1})
    assert match[1] == 4 and match[3] is None and (out == 3).sum() >= SPILL_CELLS
    assert sources == {3: 4}  # split off the object placed on goal 4
    # Once a spill of goal 4's object was picked up, what spills again is that object itself.
    kept, kept_match, none = split_spills(current, goal, {1: 4, 2: None}, done={1}, whole=frozenset({4}))
    assert kept is current and kept_match == {1: 4, 2: None} and none == {}
    assert (out == 1).sum() == 20 * 30 + 20 * 3 and (out == 2).sum() == 100  # the brick keeps its goal part
    # A spill mostly on another goal is that goal's object: left alone. So is a small one.
    lying_on = current.copy()
    lying_on[100:120, 140:160] = -1
    lying_on[100:120, 158:180] = 1
    assert split_spills(lying_on, goal, {1: 4}, done={1})[1] == {1: 4}
    small = current.copy()
    small[100:120, 140:160] = -1
    small[100:110, 134:140] = 1
    assert split_spills(small, goal, {1: 4}, done={1})[1] == {1: 4}
    assert split_spills(current, goal, {1: 4}, done=set())[1] == {1: 4}  # not placed: not looked at


def test_an_object_near_a_settled_goal_counts_as_placed():
    from declutter.graphs.perceived import placed

    goal = np.full((256, 256), -1, np.int32)
    goal[100:130, 100:130] = 3  # a 6 cm cube's goal
    current = np.full((256, 256), -1, np.int32)
    current[100:130, 120:150] = 0  # put down 4 cm off it: too little overlap to be placed
    assert placed(current, goal, {0: 3}, WS) == set()
    assert placed(current, goal, {0: 3}, WS, settled=frozenset({3})) == {0}
    current[:] = -1
    current[100:130, 130:160] = 0  # 6 cm off: not near enough even when settled
    assert placed(current, goal, {0: 3}, WS, settled=frozenset({3})) == set()


def test_pieces_of_one_object_on_their_goal_are_placed_together():
    # rot episode 97: a spoon on its goal, cut in two; its handle lies mostly outside the goal's
    # footprint (the goal image cut the spoon at the workspace's edge).
    from declutter.graphs.perceived import placed

    goal = np.full((256, 256), -1, np.int32)
    goal[100:108, 100:160] = 1
    current = np.full((256, 256), -1, np.int32)
    current[100:108, 100:140] = 0  # the bowl, on the goal
    current[100:108, 140:170] = 6  # the handle, a third of it past the goal
    assert placed(current, goal, {0: 1, 6: 1}, WS) == {0, 6}
    current[100:108, 140:170] = -1
    current[150:158, 140:170] = 6  # elsewhere: not together on the goal
    assert placed(current, goal, {0: 1, 6: 1}, WS) == {0}


def test_goal_fragments_join_the_instance_they_touch_or_go_and_small_objects_stay():
    from declutter.graphs.perceived import absorb_goal_fragments, goal_fragments

    image = np.full((60, 80), -1, np.int32)
    image[10:30, 10:30] = 0
    image[10:30, 30:34] = 1  # a sliver cut off 0
    image[50:55, 70:75] = 2  # small, on its own
    grid = np.full((256, 256), -1, np.int32)
    grid[0:30, 0:30] = 0  # 900 cells
    grid[0:30, 30:31] = 1  # 30 cells
    grid[100:110, 100:110] = 2  # 100 cells
    current = np.full((256, 256), -1, np.int32)
    current[50:80, 50:80] = 7  # 900 cells: goal object 0
    assert goal_fragments(grid, current) == [1, 2]  # nothing the current scene shows is their size
    current[200:208, 200:208] = 8  # 64 cells: a small object, goal 2's size
    assert goal_fragments(grid, current) == [1]
    new_image, new_grid = absorb_goal_fragments(image, grid, [1, 2])
    assert set(np.unique(new_image)) == {-1, 0} and (new_image[10:30, 30:34] == 0).all()
    assert (new_grid[0:30, 0:31] == 0).all() and (new_grid[100:110, 100:110] == -1).all()
    assert (image[10:30, 30:34] == 1).all()  # the inputs are left as they were
    same_image, same_grid = absorb_goal_fragments(image, grid, [])
    assert same_image is image and same_grid is grid


def test_a_small_goal_piece_near_a_goal_object_is_a_fragment_even_when_the_current_scene_has_its_size():
    """A screwdriver's shaft cut off its handle in both images: the current piece is its size."""
    from declutter.graphs.perceived import GOAL_FRAGMENT_REACH, absorb_goal_fragments, goal_fragments

    image = np.full((60, 80), -1, np.int32)
    image[10:30, 10:20] = 0  # the handle
    image[10:30, 26:28] = 1  # the shaft, a gap of 6 pixels away: it touches nothing
    image[50:55, 70:75] = 2  # a small object on its own
    grid = np.full((256, 256), -1, np.int32)
    grid[0:30, 0:20] = 0  # 600 cells
    grid[0:30, 26:30] = 1  # 120 cells, 6 cells from the handle
    grid[100:110, 100:112] = 2  # 120 cells, far from both
    current = np.full((256, 256), -1, np.int32)
    current[50:80, 50:70] = 7  # the handle now
    current[50:80, 76:80] = 8  # its shaft, goal 1's size (and goal 2's)
    assert goal_fragments(grid, current) == [1]
    far = grid.copy()
    far[0:30, 26:30] = -1
    far[0:30, 20 + GOAL_FRAGMENT_REACH + 2 : 20 + GOAL_FRAGMENT_REACH + 6] = 1
    assert goal_fragments(far, current) == []  # beyond reach, a small object's goal stays
    new_image, new_grid = absorb_goal_fragments(image, grid, [1])
    assert (new_image[10:30, 26:28] == 0).all() and (new_grid[0:30, 26:30] == 0).all()
    assert (new_grid[100:110, 100:112] == 2).all() and (new_image[50:55, 70:75] == 2).all()


def test_the_spill_of_an_object_just_set_down_on_free_table_stays_part_of_it():
    from declutter.graphs.perceived import SetDown, split_spills

    current = np.full((256, 256), -1, np.int32)
    goal = np.full((256, 256), -1, np.int32)
    goal[100:120, 100:130] = 4
    current[100:120, 100:160] = 1  # a can set down lying on its goal, 30 columns past it
    before = np.full((256, 256), -1, np.int32)
    before[30:50, 30:60] = 1  # where it was grasped from; the place spot was free table
    set_down = SetDown((110, 115), (before < 0) | (before == 1))
    kept, kept_match, none = split_spills(current, goal, {1: 4}, done={1}, set_down=set_down)
    assert kept is current and kept_match == {1: 4} and none == {}
    # A neighbour stood where the spill is: that is a merged neighbour, split off.
    before[100:120, 140:160] = 2
    occupied = SetDown((110, 115), (before < 0) | (before == 1))
    _, match, sources = split_spills(current, goal, {1: 4}, done={1}, set_down=occupied)
    assert sources == {2: 4} and match[2] is None
    # Set down elsewhere (the place point is far from this instance): split off as before.
    far = SetDown((200, 200), (before < 0) | (before == 1))
    assert split_spills(current, goal, {1: 4}, done={1}, set_down=far)[2] == {2: 4}
    # Later frames: the footprint it had when set down keeps its spill; growth beyond it does not.
    own = {4: current == 1}
    assert split_spills(current, goal, {1: 4}, done={1}, own=own)[2] == {}
    grown = current.copy()
    grown[100:120, 160:190] = 1  # a neighbour knocked against it and merged
    assert split_spills(grown, goal, {1: 4}, done={1}, own=own)[2] == {2: 4}


def test_a_placed_holders_room_is_what_it_leaves_uncovered_of_its_goal():
    """rot episode 35: a standing can, seen from the camera, covers more cells than its share of
    the goal it merged with a screwdriver; set on the goal it leaves the screwdriver's part bare."""
    from declutter.graphs.perceived import unfilled_goals

    goal = np.full((256, 256), -1, np.int32)
    goal[10:40, 10:50] = 0  # 1 200 cells: the can's part (10:40, 10:30) and the screwdriver's
    current = np.full((256, 256), -1, np.int32)
    current[5:40, 0:30] = 5  # the can, 1 050 cells, 600 of them on the goal: the area rule leaves 150
    current[200:205, 100:220] = 6  # the screwdriver, 600 cells, unpaired
    assert unfilled_goals(current, goal, {5: 0, 6: None}) == [0]  # 600 bare cells
    current[current == 5] = -1
    current[100:135, 100:130] = 5  # the same can elsewhere: not placed, the area rule alone
    assert unfilled_goals(current, goal, {5: 0, 6: None}) == []
