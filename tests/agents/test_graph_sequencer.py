import numpy as np

from declutter.agents.sequencers.graph import ExactGEDScorer, GraphSequencer
from declutter.agents.sequencers.registry import make_sequencer
from declutter.graphs.perceived import PerceivedScene
from declutter.perception.oracle import OracleMatcher, OracleSegmenter
from declutter.simulation.heightmap import WorkspaceConfig

WS = WorkspaceConfig()


def _map(*boxes):
    lm = np.full(WS.shape, -1, dtype=np.int32)
    for x, y, half, label in boxes:
        r0, c0 = WS.to_pixel(x - half, y - half)
        r1, c1 = WS.to_pixel(x + half, y + half)
        lm[r0:r1, c0:c1] = label
    return lm


def _sequencer(scorer):
    seq = GraphSequencer(OracleSegmenter(), OracleMatcher(), scorer)
    seq.rng = np.random.default_rng(0)
    return seq


def test_blocker_of_the_robots_path_goes_first():
    # Target 1 lies behind non-target 2 as seen from the robot; its goal is open ground.
    current = _map((0.6, 0.0, 0.02, 1), (0.4, 0.0, 0.02, 2))
    goal = _map((0.6, 0.15, 0.02, 1))
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done=set())
    order = _sequencer(ExactGEDScorer()).rank(scene)
    assert order == [2, 1]


def test_done_targets_are_not_candidates():
    current = _map((0.6, 0.15, 0.02, 1), (0.4, 0.0, 0.02, 2))
    goal = _map((0.6, 0.15, 0.02, 1))
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done={1})
    assert _sequencer(ExactGEDScorer()).rank(scene) == [2]
    assert _sequencer(ExactGEDScorer()).rank(PerceivedScene(current, goal, {1: 1, 2: None}, done={1, 2})) == []


def test_no_graph_baseline_is_seeded():
    current = _map(*[(0.35 + 0.08 * k, 0.0, 0.02, k + 1) for k in range(5)])
    scene = PerceivedScene(current, current, {k: k for k in range(1, 6)}, done=set())
    a = make_sequencer("none")
    b = make_sequencer("none")
    a.rng, b.rng = np.random.default_rng(0), np.random.default_rng(0)
    assert a.rank(scene) == b.rank(scene)
    assert sorted(a.rank(scene)) == [1, 2, 3, 4, 5]


def test_empty_and_single_object_scenes():
    empty = _map()
    goal = _map((0.6, 0.15, 0.02, 1))
    assert _sequencer(ExactGEDScorer()).rank(PerceivedScene(empty, goal, {}, set())) == []
    one = _map((0.5, 0.0, 0.02, 4))
    assert _sequencer(ExactGEDScorer()).rank(PerceivedScene(one, goal, {4: None}, set())) == [4]
    assert _sequencer(ExactGEDScorer()).rank(PerceivedScene(one, empty, {4: None}, set())) == [4]


def test_target_whose_goal_is_covered_comes_last():
    # Target 1's goal is under target 3, whose goal is free: 3 first, 1 waits.
    current = _map((0.5, 0.15, 0.02, 1), (0.5, -0.15, 0.02, 3))
    goal = _map((0.5, -0.15, 0.02, 1), (0.45, 0.0, 0.02, 3))
    scene = PerceivedScene(current, goal, {1: 1, 3: 3}, done=set())
    assert scene.goal_taken(1) and not scene.goal_taken(3)
    assert _sequencer(ExactGEDScorer()).rank(scene) == [3]
    # A swap: each lies on the other's goal, so both are candidates (one goes to a buffer).
    swap_goal = _map((0.5, -0.15, 0.02, 1), (0.5, 0.15, 0.02, 3))
    scene = PerceivedScene(current, swap_goal, {1: 1, 3: 3}, done=set())
    assert sorted(_sequencer(ExactGEDScorer()).rank(scene)) == [1, 3]


def test_target_whose_free_goal_has_an_object_to_move_beside_it_goes_after_the_others():
    # Target 1's goal is free, but target 3 stands 1 cm beside it; 3's own goal has room.
    current = _map((0.5, 0.15, 0.02, 1), (0.5, -0.10, 0.02, 3))
    goal = _map((0.5, -0.15, 0.02, 1), (0.35, 0.0, 0.02, 3))
    scene = PerceivedScene(current, goal, {1: 1, 3: 3}, done=set())
    assert not scene.goal_taken(1) and scene.goal_crowded(1) and not scene.goal_crowded(3)
    seq = _sequencer(ExactGEDScorer())
    assert seq.rank(scene) == [3, 1] and seq.last["goal_crowded"] == [True, False]
    # Placed, the neighbour crowds nothing: it stays where it is.
    assert not PerceivedScene(current, goal, {1: 1, 3: 3}, done={3}).goal_crowded(1)
    # Further off (4 cm) it does not crowd the goal either.
    apart = _map((0.5, 0.15, 0.02, 1), (0.5, -0.07, 0.02, 3))
    assert not PerceivedScene(apart, goal, {1: 1, 3: 3}, done=set()).goal_crowded(1)
    # With the rule off, the tie of scores keeps the candidates' own order.
    seq.cfg.crowded_last = False
    assert seq.rank(scene) == [1, 3] and seq.last["goal_crowded"] == [False, False]


def test_target_that_blocks_nothing_waits_for_its_goal():
    # Target 1's goal is under non-target 2; 1 covers no goal, so it is not moved to a buffer.
    current = _map((0.5, 0.15, 0.02, 1), (0.5, -0.15, 0.02, 2))
    goal = _map((0.5, -0.15, 0.02, 1))
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done=set())
    assert _sequencer(ExactGEDScorer()).rank(scene) == [2]
    # A placed object grazing a goal does not take it.
    current = _map((0.5, 0.15, 0.02, 1), (0.5, -0.12, 0.02, 3))
    goal = _map((0.5, -0.15, 0.02, 1), (0.5, -0.12, 0.02, 3))
    assert not PerceivedScene(current, goal, {1: 1, 3: 3}, done={3}).goal_taken(1)


def test_a_non_target_in_nobodys_way_waits_for_the_targets():
    # Non-target 2 blocks neither a path nor a goal: the target goes first, though taking 2
    # away leaves the graph that equals the goal's (the bin is for good; the matcher may yet
    # pair it).
    current = _map((0.6, 0.2, 0.02, 1), (0.4, -0.2, 0.02, 2))
    goal = _map((0.6, 0.0, 0.02, 1))
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done=set())
    assert _sequencer(ExactGEDScorer()).rank(scene) == [1, 2]
    # On the target's goal it goes, and the target waits for its goal to clear.
    blocking = _map((0.6, 0.2, 0.02, 1), (0.6, 0.0, 0.03, 2))
    assert _sequencer(ExactGEDScorer()).rank(PerceivedScene(blocking, goal, {1: 1, 2: None}, set())) == [2]


def test_a_waiting_non_target_comes_after_a_swap_cycle():
    # Targets 1 and 3 lie on each other's goals; non-target 2 lies on no goal and blocks
    # nothing. The swap is resolved first (one of them to a buffer); 2 waits.
    current = _map((0.5, 0.15, 0.02, 1), (0.5, -0.15, 0.02, 3), (0.7, 0.2, 0.02, 2))
    goal = _map((0.5, -0.15, 0.02, 1), (0.5, 0.15, 0.02, 3))
    scene = PerceivedScene(current, goal, {1: 1, 3: 3, 2: None}, done=set())
    ranked = _sequencer(ExactGEDScorer()).rank(scene)
    assert sorted(ranked[:2]) == [1, 3] and ranked[2] == 2


def test_a_goal_settles_after_its_object_is_picked_up_near_it_twice():
    from declutter.graphs.perceived import SETTLE_VISITS

    seq = _sequencer(ExactGEDScorer())
    seq._goal_visits = {}
    goal = _map((0.6, 0.15, 0.03, 7))
    near = PerceivedScene(_map((0.6, 0.19, 0.03, 1)), goal, {1: 7}, done=set())  # 4 cm off
    far = PerceivedScene(_map((0.4, 0.0, 0.03, 1)), goal, {1: 7}, done=set())
    seq._count_visit(far, seq.rank(far))
    assert seq._goal_visits == {}  # picked up far from its goal: no visit
    for _ in range(SETTLE_VISITS):
        seq._count_visit(near, seq.rank(near))
    assert seq._goal_visits == {7: SETTLE_VISITS}


def test_picking_up_a_spill_of_a_placed_object_is_counted_for_its_goal():
    seq = _sequencer(ExactGEDScorer())
    seq.reset(ground_truth=object())
    goal = _map((0.6, 0.15, 0.03, 7))
    # Target 1 placed on goal 7; 2, unpaired, was split off its instance (a spill).
    current = _map((0.6, 0.15, 0.03, 1), (0.6, 0.2, 0.015, 2))
    scene = PerceivedScene(current, goal, {1: 7, 2: None}, done={1}, spilled_from={2: 7})
    ranked = seq.rank(scene)
    assert ranked == [2]
    seq._count_visit(scene, ranked)
    assert seq._spill_picks == {7: 1}
    seq._count_visit(PerceivedScene(current, goal, {1: 7, 2: None}, done={1}), ranked)
    assert seq._spill_picks == {7: 1}  # the same instance, no spill this time: not counted
    seq.reset(ground_truth=object())
    assert seq._spill_picks == {}


def test_with_nothing_else_left_the_pieces_taken_for_parts_of_placed_objects_are_tried_twice_each():
    from declutter.agents.sequencers.graph import LAST_RESORT_TRIES

    seq = _sequencer(ExactGEDScorer())
    seq._last_resort_tried = []
    # Target 1 is placed; 2 and 3, small and unpaired, touch it: taken for pieces of it.
    current = _map((0.5, 0.0, 0.03, 1), (0.5, 0.035, 0.005, 2), (0.5, -0.04, 0.01, 3))
    scene = PerceivedScene(current, current, {1: 1, 2: None, 3: None}, done={1}, fragments={2, 3})
    assert seq.rank(scene) == []  # the ordinary ranking leaves nothing
    tries = [seq._last_resort(scene) for _ in range(2 * LAST_RESORT_TRIES + 1)]
    assert tries[:LAST_RESORT_TRIES] == [[3, 2]] * LAST_RESORT_TRIES  # the larger first
    assert tries[LAST_RESORT_TRIES : 2 * LAST_RESORT_TRIES] == [[2]] * LAST_RESORT_TRIES
    assert tries[-1] == []  # then the episode ends, no loop
    seq.reset(ground_truth=object())  # the oracle parts only keep it
    assert seq._last_resort(scene) == [3, 2]  # a new episode forgets


def test_last_resort_then_takes_the_small_spill_of_a_placed_instance_as_an_object_of_its_own():
    from declutter.agents.sequencers.graph import LAST_RESORT_TRIES

    seq = _sequencer(ExactGEDScorer())
    seq._last_resort_tried = []
    # Placed target 1's instance reaches 2.4 cm past its goal's edge: a neighbour merged with it,
    # too small for perceive to split off (SPILL_CELLS), and no fragment.
    goal = _map((0.5, 0.0, 0.03, 1))
    current = goal.copy()
    r0, c0 = WS.to_pixel(0.5 - 0.03, 0.04)
    r1, c1 = WS.to_pixel(0.5 + 0.03, 0.054)
    current[r0:r1, c0:c1] = 1
    frame = lambda: PerceivedScene(current, goal, {1: 1}, done={1})  # noqa: E731 (each decision perceives anew)
    scene = frame()
    assert seq.rank(scene) == []
    picked = seq._last_resort(scene)
    assert len(picked) == 1 and picked[0] != 1
    assert scene.match[picked[0]] is None and (scene.current == picked[0]).sum() >= 100
    assert (scene.current == 1).sum() > (goal == 1).sum() * 0.9  # the placed one keeps its goal cells
    for _ in range(LAST_RESORT_TRIES - 1):
        assert len(seq._last_resort(frame())) == 1
    assert seq._last_resort(frame()) == []


def test_an_object_carried_and_set_down_is_reported_with_the_table_free_before():
    from declutter.agents.sequencers.graph import GraphSequencerConfig

    goal = _map((0.6, 0.15, 0.03, 7))
    before = _map((0.4, 0.0, 0.03, 1), (0.5, -0.1, 0.02, 2))
    off = _sequencer(ExactGEDScorer())  # the default: the rule is off, nothing is kept for it
    off.reset(ground_truth=object())
    off.last_scene = PerceivedScene(before, goal, {1: 7, 2: None}, done=set())
    off.observe_carried(1, (0.6, 0.15))
    assert off._set_down is None and off._own == {}
    seq = GraphSequencer(
        OracleSegmenter(), OracleMatcher(), ExactGEDScorer(), GraphSequencerConfig(keep_set_down_spills=True)
    )
    seq.reset(ground_truth=object())
    seq.last_scene = PerceivedScene(before, goal, {1: 7, 2: None}, done=set())
    seq._own = {7: before == 1}
    seq.observe_carried(1, (0.6, 0.15))
    assert seq._own == {}  # it lies elsewhere now
    down = seq._set_down
    assert down.cell == WS.to_pixel(0.6, 0.15)
    assert down.free_before[WS.to_pixel(0.4, 0.0)] and not down.free_before[WS.to_pixel(0.5, -0.1)]
    after = PerceivedScene(_map((0.6, 0.15, 0.03, 4), (0.5, -0.1, 0.02, 2)), goal, {4: 7, 2: None}, done={4})
    assert down.placed_instance(after) == 4
    assert down.placed_instance(PerceivedScene(after.current, goal, {4: 7, 2: None}, done=set())) is None
    seq.observe_carried(3, (0.6, 0.15))  # no such instance: nothing is reported
    assert seq._set_down is down


def test_a_target_set_down_off_its_goal_twice_waits_until_something_is_picked_up_near_that_goal():
    # Non-target 2 lies beside target 1's goal, grazing it too little for the sequencer's rule;
    # the placer found the goal taken and buffered 1. Ranked first again, 1 was buffered again.
    goal = _map((0.6, 0.0, 0.03, 7))
    current = _map((0.4, 0.1, 0.02, 1), (0.6, 0.048, 0.02, 2), (0.45, -0.2, 0.02, 3))
    match = {1: 7, 2: None, 3: None}
    scene = PerceivedScene(current, goal, match, done=set())
    assert not scene.goal_taken(1)
    seq = _sequencer(ExactGEDScorer())
    seq.reset(ground_truth=object())
    assert seq.rank(scene)[0] == 1
    seq.last_scene = scene
    seq.observe_carried(1, (0.42, 0.1), goal_taken=True)  # once: the placer may set it down at its goal next time
    assert seq.rank(scene)[0] == 1
    seq.observe_carried(1, (0.42, 0.1))  # set down at its goal, or off a goal out of reach: nothing waits
    seq.observe_carried(1, (0.42, 0.1), goal_taken=True)
    assert seq.rank(scene)[0] == 1
    seq.observe_carried(1, (0.42, 0.1), goal_taken=True)  # twice running
    assert 1 not in seq.rank(scene) and seq.last["declined"] == [7]
    seq.observe_carried(3, (0.5, -0.25))  # picked up far from the goal: 1 still waits
    assert 1 not in seq.rank(scene)
    seq.observe_carried(2, (0.5, 0.3))  # the grazing neighbour has left
    assert seq.rank(scene)[0] == 1 and seq.last["declined"] == []
    # With nothing else to move, a waiting target is still offered.
    alone = PerceivedScene(_map((0.4, 0.1, 0.02, 1)), goal, {1: 7}, done=set())
    seq.last_scene = alone
    for _ in range(2):
        seq.observe_carried(1, (0.42, 0.1), goal_taken=True)
    assert seq.rank(alone) == [1] and seq.last["declined"] == [7]


def test_a_waiting_target_on_another_goal_is_no_swap_cycle():
    # Target 1 was set down on target 4's goal (no spot off the goals was free); its own goal,
    # grazed by non-target 2, was found taken twice. The non-target goes first, not 1 again.
    goal = _map((0.6, 0.0, 0.03, 7), (0.4, 0.1, 0.03, 8))
    current = _map((0.4, 0.1, 0.02, 1), (0.6, 0.048, 0.02, 2), (0.45, -0.2, 0.02, 4))
    scene = PerceivedScene(current, goal, {1: 7, 2: None, 4: 8}, done=set())
    assert scene.covers_a_goal(1) and scene.goal_taken(4)
    seq = _sequencer(ExactGEDScorer())
    seq.reset(ground_truth=object())
    seq.last_scene = scene
    assert seq.rank(scene)[0] == 1
    for _ in range(2):
        seq.observe_carried(1, (0.42, 0.1), goal_taken=True)
    assert seq.rank(scene) == [2]


def test_an_object_where_the_goal_image_sees_nothing_goes_first():
    # rot episode 95: a soup can set on its goal hid a padlock behind it from the camera.
    current = _map((0.6, 0.2, 0.02, 1), (0.4, -0.2, 0.02, 2))
    goal = _map((0.6, 0.0, 0.02, 1), (0.5, 0.1, 0.02, 2))
    scene = PerceivedScene(current, goal, {1: 1, 2: 2}, done=set())
    order = _sequencer(ExactGEDScorer()).rank(scene)
    first = order[0]
    other = 2 if first == 1 else 1
    unseen = current == other  # the other one lies in the goal image's blind spot
    hidden = PerceivedScene(current, goal, {1: 1, 2: 2}, done=set(), goal_unseen=unseen)
    assert hidden.hidden_at_goal(other) and not hidden.hidden_at_goal(first)
    assert _sequencer(ExactGEDScorer()).rank(hidden) == [other, first]
    # A non-target in nobody's way waits for the targets, unless it lies in the blind spot.
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done=set())
    assert _sequencer(ExactGEDScorer()).rank(scene) == [1, 2]
    blind = PerceivedScene(current, goal, {1: 1, 2: None}, done=set(), goal_unseen=current == 2)
    assert _sequencer(ExactGEDScorer()).rank(blind) == [2, 1]


def _ordered_with_strays(
    monkeypatch, top_split: bool, unfilled: list[int], strays_first: bool = False, endgame: bool = False
) -> list[int]:
    """``order`` on a stubbed perception: target 1 (paired, its goal free), non-target 2 and one
    stray off the workspace."""
    import dataclasses

    import declutter.agents.sequencers.graph as graph

    current = _map((0.6, 0.0, 0.02, 1), (0.4, 0.0, 0.02, 2))
    goal = _map((0.6, 0.15, 0.02, 1), (0.35, -0.15, 0.02, 3))
    scene = PerceivedScene(current, goal, {1: 1, 2: None}, done=set(), unfilled=unfilled, endgame=endgame)
    monkeypatch.setattr(graph, "perceive", lambda *args, **kwargs: scene)
    seq = _sequencer(ExactGEDScorer())
    seq.cfg = dataclasses.replace(seq.cfg, strays_first=strays_first)
    seq.segmenter.top_split = top_split
    seq.segmenter.last_strays = np.full((4, 4), -1, np.int32)
    seq.segmenter.last_strays[0, 0] = 0
    return seq.order(None)


def test_with_the_top_split_a_stray_comes_before_unpaired_objects_while_a_goal_is_unfilled(monkeypatch):
    from declutter.agents.graspers.masks import STRAY_BASE

    # The stray may be goal 3's object: before the non-target, which would wait in a buffer.
    assert _ordered_with_strays(monkeypatch, True, [3]) == [1, STRAY_BASE, 2]
    # Without the top split, or with every goal filled, strays come last.
    assert _ordered_with_strays(monkeypatch, False, [3])[-1] == STRAY_BASE
    assert _ordered_with_strays(monkeypatch, True, [])[-1] == STRAY_BASE


def test_with_strays_first_a_stray_comes_back_before_anything_until_the_endgame(monkeypatch):
    from declutter.agents.graspers.masks import STRAY_BASE

    # rot-sel episode 49: off the workspace, the cube was no candidate for its goal, and a soup
    # can took it. Every goal filled or not, the stray comes first ...
    assert _ordered_with_strays(monkeypatch, True, [3], strays_first=True)[0] == STRAY_BASE
    assert _ordered_with_strays(monkeypatch, True, [], strays_first=True)[0] == STRAY_BASE
    # ... but last in the endgame, and last without the top split.
    assert _ordered_with_strays(monkeypatch, True, [], strays_first=True, endgame=True)[-1] == STRAY_BASE
    assert _ordered_with_strays(monkeypatch, False, [], strays_first=True)[-1] == STRAY_BASE


def test_an_unpaired_object_claims_the_goal_its_matcher_says_it_outlooks():
    from types import SimpleNamespace

    current = _map((0.6, 0.0, 0.02, 1), (0.4, 0.0, 0.02, 2), (0.4, 0.2, 0.02, 3))
    goal = _map((0.6, 0.15, 0.02, 1))
    seq = _sequencer(ExactGEDScorer())
    seq.last_scene = PerceivedScene(current, goal, {1: 1, 2: None, 3: None}, done=set(), fragments={3})
    claims = []
    seq.matcher = SimpleNamespace(
        outclaimed_goal=lambda i, match, keep: 1, observe_claim=lambda i, g: claims.append((i, g))
    )
    assert seq.claim_goal(2) == 1
    assert seq.last_scene.match == {1: None, 2: 1, 3: None} and claims == [(2, 1)]
    assert seq.claim_goal(3) is None  # a piece of a paired object keeps what it has
    seq.matcher.outclaimed_goal = lambda i, match, keep: None
    assert seq.claim_goal(1) is None and seq.last_scene.match[2] == 1


def test_the_strays_first_rule_is_chosen_by_sequencer_name():
    assert not make_sequencer("simgnn").cfg.strays_first
    on = make_sequencer("simgnn-strays-first")
    assert on.cfg.strays_first and on.name == "simgnn-strays-first"
