"""Footprint corners: one rectangle on its own gives the array path's corners bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from sumo_bireach.geometry.footprint import corners_of_poses, rectangle_corners

pytestmark = pytest.mark.unit


def test_one_rectangle_equals_the_array_path_bit_for_bit():
    rng = np.random.default_rng(3)
    n = 4000
    centre = rng.normal(size=(n, 2)) * 10.0 ** rng.integers(-3, 4, (n, 1))
    centre[::7, 0] = 0.0
    centre[::11, 1] = -0.0
    heading = rng.uniform(-4.0, 4.0, n)
    heading[::5] = rng.choice([0.0, -0.0, np.pi / 2, np.pi, -np.pi], len(heading[::5]))
    length, width = rng.uniform(0.1, 10.0, n), rng.uniform(0.1, 5.0, n)
    batch = rectangle_corners(centre, heading, length, width)  # the broadcasting path
    one = np.array([rectangle_corners(centre[i], heading[i], length[i], width[i])
                    for i in range(n)])
    assert one.shape == batch.shape == (n, 4, 2)
    assert one.tobytes() == batch.tobytes()


@pytest.mark.parametrize("seed", range(5))
def test_corners_of_poses_equal_the_array_path_bit_for_bit(seed):
    """The loop's per-step footprints (a few vehicles, Python floats) are the array path's."""
    rng = np.random.default_rng(seed)
    for n in [0, 1, 2, 5, 13, 200]:
        centre = rng.normal(size=(n, 2)) * 10.0 ** rng.integers(-3, 4, (n, 1))
        heading = rng.uniform(-4.0, 4.0, n)
        heading[::3] = rng.choice([0.0, -0.0, np.pi / 2, np.pi, -np.pi], len(heading[::3]))
        length, width = rng.uniform(0.1, 10.0, n), rng.uniform(0.1, 5.0, n)
        got = corners_of_poses(*(a.tolist() for a in (centre[:, 0], centre[:, 1], heading,
                                                     length, width)))
        want = rectangle_corners(centre, heading, length, width)
        assert got.shape == want.shape == (n, 4, 2)
        assert got.tobytes() == want.tobytes()
        # and each one's own corners, wherever it sits in the batch (the ego is the first)
        for i in range(min(n, 13)):
            one = rectangle_corners(centre[i], heading[i], length[i], width[i])
            assert got[i].tobytes() == one.tobytes()


def test_corners_are_counter_clockwise_from_rear_right():
    c = rectangle_corners(np.array([1.0, 2.0]), 0.0, 4.0, 2.0)
    np.testing.assert_array_equal(c, [[-1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [-1.0, 3.0]])
    with pytest.raises(ValueError, match="center_xy"):
        rectangle_corners(np.array([1.0, 2.0, 3.0]), 0.0, 4.0, 2.0)
