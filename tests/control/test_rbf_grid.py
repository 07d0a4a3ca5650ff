"""Recognising a grid of RBF centres (the compiled law factorises the Gaussian on one)."""

from __future__ import annotations

import numpy as np

from flexarm.control.rbf import grid_centers, grid_levels


def test_the_default_grid_is_recognised():
    lv = grid_levels(grid_centers(4))
    np.testing.assert_array_equal(lv, np.tile([-1.0, 0.0, 1.0], (4, 1)))


def test_a_grid_of_other_levels_is_recognised():
    c = grid_centers(3, levels=(-0.5, 0.7))
    np.testing.assert_array_equal(grid_levels(c), np.tile([-0.5, 0.7], (3, 1)))


def test_other_centres_are_not_a_grid(rng):
    c = grid_centers(4)
    assert grid_levels(c[rng.permutation(len(c))]) is None  # not in grid order
    assert grid_levels(c[:-1]) is None  # one centre missing
    assert grid_levels(rng.uniform(-1, 1, (81, 4))) is None
    c2 = c.copy()
    c2[5, 0] += 1e-9
    assert grid_levels(c2) is None
    assert grid_levels(np.zeros((0, 4))) is None
