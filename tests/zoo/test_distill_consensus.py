"""Homographic consensus of the teacher keypoints: constructed views with known answers, and the pool's groups."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.zoo.distill.consensus import consensus_keypoints, consensus_scores, filter_pool

H, W = 48, 64
ORIGINS = [(100, 100), (104, 98), (97, 103), (10, 10), (230, 230)]   # view j shows base pixels from (x0, y0)


def views(points: dict[int, list[tuple[int, int]]]):
    """Keypoint maps of the five windows onto the base square, each with its base points (x, y)."""
    maps = np.stack([np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) for x0, y0 in ORIGINS])
    kp = np.zeros((len(ORIGINS), H, W), np.uint8)
    for j, pts in points.items():
        x0, y0 = ORIGINS[j]
        for x, y in pts:
            kp[j, y - y0, x - x0] = 1
    return kp, maps


# A: in views 0, 1 and 2 (view 2's 3 px to the right: still a hit); B: view 0 only;
# C: views 0 and 1, and 4 px off in view 2 (a miss, but view 2 sees the place); D: view 3 only,
# which no other window covers; E: view 4's point off the base square (x 270).
A, A3, B, C, C4, D, E = (120, 120), (123, 120), (130, 125), (140, 110), (144, 110), (30, 30), (270, 260)
POINTS = {0: [A, B, C], 1: [A, C], 2: [A3, C4], 3: [D], 4: [E]}


def kept(out: np.ndarray, j: int) -> set:
    x0, y0 = ORIGINS[j]
    ys, xs = np.nonzero(out[j])
    return {(int(x) + x0, int(y) + y0) for x, y in zip(xs, ys)}


def test_scores_count_the_other_views_that_see_and_find_each_point():
    kp, maps = views(POINTS)
    rows = consensus_scores(kp, maps)
    got = {(j, (int(x) + ORIGINS[j][0], int(y) + ORIGINS[j][1])): (int(h), int(v))
           for j, r in enumerate(rows) for y, x, h, v in r}
    assert got == {(0, A): (2, 2), (0, B): (0, 2), (0, C): (1, 2),
                   (1, A): (2, 2), (1, C): (1, 2),
                   (2, A3): (2, 2), (2, C4): (0, 2),
                   (3, D): (0, 0), (4, E): (0, -1)}


@pytest.mark.parametrize("tau, expect", [
    (0.5, {0: {A, C}, 1: {A, C}, 2: {A3}, 3: {D}, 4: set()}),
    (0.6, {0: {A}, 1: {A}, 2: {A3}, 3: {D}, 4: set()}),
    (1.0, {0: {A}, 1: {A}, 2: {A3}, 3: {D}, 4: set()}),
    (0.01, {0: {A, C}, 1: {A, C}, 2: {A3}, 3: {D}, 4: set()}),
])
def test_consensus_keeps_the_points_found_in_a_share_of_the_views_that_see_them(tau, expect):
    kp, maps = views(POINTS)
    out = consensus_keypoints(kp, maps, tau)
    assert out.dtype == np.uint8 and out.shape == kp.shape
    assert {j: kept(out, j) for j in range(len(ORIGINS))} == expect


def test_a_window_past_the_square_sees_only_what_it_covers():
    """Window 1 reaches past the square's right edge: it sees base points inside both, up to the edge."""
    origins = [(200, 100), (230, 100)]
    maps = np.stack([np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) for x0, y0 in origins])
    kp = np.zeros((2, H, W), np.uint8)
    kp[0, 10, 50] = 1                    # base (250, 110): inside the square, and in window 1 at x 20
    kp[0, 10, 20] = 1                    # base (220, 110): left of window 1
    rows = consensus_scores(kp, maps)[0]
    assert {(int(x), int(v)) for _, x, _, v in rows} == {(50, 1), (20, 0)}
    maps[1, 0, 2] = -250.0               # window 1 from x 250: base x 250..313, the point at its first column
    kp2 = np.zeros((2, H, W), np.uint8)
    kp2[0, 10, 50] = 1
    kp2[1, 10, 0] = 1
    assert [int(v) for _, _, _, v in consensus_scores(kp2, maps)[0]] == [1]
    assert consensus_scores(kp2, maps)[0][0, 2] == 1


def test_the_pool_is_filtered_photo_by_photo():
    kp, maps = views(POINTS)
    pool = np.concatenate([kp, kp[::-1]])
    pmaps = np.concatenate([maps, maps[::-1]])
    out = filter_pool(pool, pmaps, 5, 0.5)
    assert np.array_equal(out[:5], consensus_keypoints(kp, maps, 0.5))
    assert np.array_equal(out[5:], consensus_keypoints(kp[::-1], maps[::-1], 0.5))
    with pytest.raises(BadInputError, match="--augs 3"):
        filter_pool(pool, pmaps, 3, 0.5)
    with pytest.raises(BadInputError, match="--augs 1"):
        filter_pool(pool, pmaps, 1, 0.5)
    for bad in (0.0, 1.5):
        with pytest.raises(BadInputError, match="--consensus"):
            consensus_keypoints(kp, maps, bad)
    with pytest.raises(BadInputError, match="maps"):
        consensus_scores(kp, maps[:4])
