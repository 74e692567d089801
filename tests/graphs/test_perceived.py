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
