"""Catmull-Rom grid blending: exact at grid points, smooth between them, clamped at the edges."""

from __future__ import annotations

import numpy as np
import pytest

from touche.runtime.catmull_rom import axis_weights, grid_points, grid_weights, grid_weights_one, kernel

LO, SIZE, SHAPE = np.array([-0.6, 0.0, 0.2]), np.array([1.2, 2.0, 0.7]), (4, 4, 2)


def test_reproduces_each_grid_point_exactly():
    pts = grid_points(LO, SIZE, SHAPE)
    w = grid_weights(pts, LO, SIZE, SHAPE)
    np.testing.assert_array_equal(w, np.eye(len(pts)))


def test_blend_of_weights_is_the_grid_points_weights_there():
    # blending per-point parameter sets with these weights gives that point's set exactly
    rng = np.random.default_rng(0)
    sets = rng.standard_normal((32, 5, 7))
    pts = grid_points(LO, SIZE, SHAPE)
    for k in (0, 5, 17, 31):
        blended = np.tensordot(grid_weights(pts[k], LO, SIZE, SHAPE), sets, axes=1)
        np.testing.assert_array_equal(blended, sets[k])


def test_partition_of_unity_and_smoothness_between_points():
    rng = np.random.default_rng(1)
    x = LO + SIZE * rng.uniform(0, 1, size=(500, 3))
    w = grid_weights(x, LO, SIZE, SHAPE)
    np.testing.assert_allclose(w.sum(-1), 1.0, atol=1e-12)
    # a path through the region: the blended value is continuous with a continuous slope
    s = np.linspace(0, 1, 2001)[:, None]
    path = LO + SIZE * (0.05 + 0.9 * s)
    values = grid_weights(path, LO, SIZE, SHAPE) @ rng.standard_normal(32)
    d1 = np.diff(values)
    assert np.max(np.abs(d1)) < 0.02  # no jumps
    assert np.max(np.abs(np.diff(d1))) < 1e-3  # no kinks: C1 (Catmull-Rom), unlike nearest or linear


def test_interpolates_points_on_a_line_exactly_like_catmull_rom():
    # Catmull-Rom through p_{i-1..i+2} at parameter t
    p = np.array([0.0, 1.0, 3.0, 2.0])
    t = 0.3
    want = 0.5 * (2 * p[1] + (-p[0] + p[2]) * t + (2 * p[0] - 5 * p[1] + 4 * p[2] - p[3]) * t**2 + (-p[0] + 3 * p[1] - 3 * p[2] + p[3]) * t**3)
    assert axis_weights(np.array(1.3), 4) @ p == pytest.approx(want)


def test_clamped_outside_the_region():
    inside = grid_weights(LO + SIZE * [1.0, 0.0, 0.5], LO, SIZE, SHAPE)
    outside = grid_weights(LO + SIZE * [1.7, -3.0, 0.5], LO, SIZE, SHAPE)
    np.testing.assert_array_equal(inside, outside)


def test_two_and_one_point_axes():
    w = axis_weights(np.linspace(0, 1, 11), 2)
    t = np.linspace(0, 1, 11)
    np.testing.assert_allclose(w[:, 1], (t + 3 * t**2 - 2 * t**3) / 2, atol=1e-12)
    np.testing.assert_allclose(w.sum(1), 1.0)
    np.testing.assert_array_equal(axis_weights(np.zeros(3), 1), np.ones((3, 1)))
    assert kernel(np.array([0.0, 1.0, 2.0, 2.5])).tolist() == [1.0, 0.0, 0.0, 0.0]


def test_single_point_fast_path_matches():
    rng = np.random.default_rng(2)
    for x in LO + SIZE * rng.uniform(-0.2, 1.2, size=(50, 3)):
        np.testing.assert_allclose(grid_weights_one(x, LO, SIZE, SHAPE), grid_weights(x, LO, SIZE, SHAPE), atol=1e-12)
    for shape in ((1, 3, 2), (2, 2, 2), (5, 1, 3)):
        x = LO + SIZE * 0.37
        np.testing.assert_allclose(grid_weights_one(x, LO, SIZE, shape), grid_weights(x, LO, SIZE, shape), atol=1e-12)
