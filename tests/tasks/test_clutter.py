import math

import numpy as np

from declutter.tasks.clutter import clutter_coefficient, neighbour_density


def test_tight_pile_is_cluttered_and_spread_scene_is_not():
    pile = np.array([[0.5 + 0.06 * i, 0.06 * j] for i in range(4) for j in range(4)])
    sparse = np.array([[0.3, -0.2], [0.7, 0.2], [0.3, 0.2]])
    assert clutter_coefficient(pile) >= 1.0
    assert clutter_coefficient(sparse) < 1.0


def test_hand_computed_value():
    # Three collinear points 0.1 m apart, k = 2: errors 0.15, 0.0, 0.15 -> mean 0.1 m = 0.4 units.
    pts = np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    assert math.isclose(clutter_coefficient(pts, k=2, unit=0.25), -math.log(0.4), rel_tol=1e-9)


def test_degenerate_inputs():
    assert math.isnan(clutter_coefficient(np.zeros((1, 2))))
    assert neighbour_density(np.zeros((1, 2))) == 0.0
    assert neighbour_density(np.array([[0, 0], [0.05, 0], [0.5, 0.5]])) == 2 / 3
