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


def test_the_compiled_pair_test_equals_the_array_test_on_every_pair():
    from sumo_bireach.geometry.footprint import rect_pair_overlaps, rect_pairs_overlap

    rng = np.random.default_rng(4)
    k = 20000
    ca, hb = rng.uniform(-4, 4, (k, 2)), rng.uniform(-4, 4, k)
    ha = rng.uniform(-4, 4, k)
    ha[::9] = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2], len(ha[::9]))
    hb[::7] = ha[::7]  # parallel pairs
    la, lb = rng.uniform(1, 6, k), rng.uniform(1, 6, k)
    wa, wb = rng.uniform(0.5, 3, k), rng.uniform(0.5, 3, k)
    # offsets spread around the touching distance along each axis, to within the tolerance
    direction = rng.uniform(-np.pi, np.pi, k)
    touch = 0.5 * (np.hypot(la, wa) + np.hypot(lb, wb)) * rng.uniform(0.2, 1.1, k)
    cb = ca + touch[:, None] * np.stack([np.cos(direction), np.sin(direction)], axis=1)
    cb[::5] = ca[::5] + np.stack([0.5 * (la + lb)[::5] + rng.choice([-1e-9, 0.0, 1e-9, 2e-9],
                                                                    len(cb[::5])),
                                  np.zeros(len(cb[::5]))], axis=1)
    ha[::5] = hb[::5] = 0.0  # end to end along x, within a hair of touching
    tie = np.arange(3, k, 10)  # and exactly at the tolerance: the test's own sum
    ca[tie], ha[tie], hb[tie] = 0.0, 0.0, 0.0
    cb[tie, 0] = (0.5 * la[tie] + 0.5 * lb[tie] * 1.0 + 0.5 * wb[tie] * 0.0) - 1e-9
    cb[tie, 1] = 0.0
    want = rect_pairs_overlap(ca, ha, la, wa, cb, hb, lb, wb)
    d = cb - ca
    got = np.array([rect_pair_overlaps(d[i, 0], d[i, 1], np.cos(ha[i]), np.sin(ha[i]),
                                       np.cos(hb[i]), np.sin(hb[i]), 0.5 * la[i], 0.5 * wa[i],
                                       0.5 * lb[i], 0.5 * wb[i]) for i in range(k)])
    assert 0.2 < want.mean() < 0.8 and want[::5].any() and not want[::5].all()
    assert not want[tie].any()  # touching within the tolerance is not overlap
    np.testing.assert_array_equal(got, want)
