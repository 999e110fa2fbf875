"""Homographic consensus of the teacher's keypoints: keep the ones the teacher finds again in other views.

SuperPoint's homographic adaptation, used as a filter. A photo's ``n`` training samples
are views of one base square (augment.augmented_view): view j shows base pixel q at
M_j q. A teacher keypoint p of view j goes back to the base, q = M_j^-1 p (pixel
coordinates, (x, y, 1) homogeneous), and is looked for in every other view i:

    visible_i = M_i q rounds to a pixel of view i that shows the photo
                (M_i^-1 of that pixel inside the base square: not the black fill)
    hit_i     = visible_i and view i has a teacher keypoint within RADIUS pixels of M_i q
    score(p)  = sum_i hit_i / sum_i visible_i          (i != j)

p stays a training keypoint when score(p) >= tau, or when no other view sees it
(nothing says it does not repeat); it is dropped when q lies outside the base
square (a keypoint on the fill or at its edge is no point of the photo). RADIUS is
the evaluation's repeatability distance (3 px, in the other view's pixels, as
Rep measures it). Only the keypoint targets change; images and descriptors stay.

``consensus_keypoints(keypoints, maps, tau)``: keypoints n x H x W (0/1) of the
n views of one photo and their maps (n x 3 x 3) -> the filtered n x H x W uint8.
``filter_pool(keypoints, maps, augs, tau)``: the same over a pool of photos
(``augs`` consecutive samples per photo, make_pool's order).
"""
from __future__ import annotations

import numpy as np

from ...errors import BadInputError
from ...imageio import optional_import
from .augment import BASE

RADIUS = 3.0


def _project(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 2) points (x, y) through the 3 x 3 map m."""
    h = np.concatenate([pts, np.ones((len(pts), 1))], axis=1) @ m.T
    return h[:, :2] / h[:, 2:3]


def _shows_photo(m: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """H x W bool: the view pixels whose base point M^-1 p lies inside the base square."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    q = _project(np.linalg.inv(m), np.stack([xx.ravel(), yy.ravel()], axis=1).astype(np.float64))
    inside = (q[:, 0] >= -0.5) & (q[:, 0] <= BASE - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= BASE - 0.5)
    return inside.reshape(h, w)


def consensus_scores(keypoints: np.ndarray, maps: np.ndarray) -> list[np.ndarray]:
    """Per view j, (K_j, 4) rows (y, x, hits, visible) of its keypoints; visible -1 when off the base square."""
    cv2 = optional_import("cv2", "eval", "the homographic consensus of the teacher keypoints")

    n, h, w = keypoints.shape
    if maps.shape != (n, 3, 3):
        raise BadInputError(f"consensus: {n} keypoint maps but maps of shape {maps.shape}")
    # distance of every pixel of view i to its nearest teacher keypoint (L2, exact)
    dist = np.stack([cv2.distanceTransform(np.where(k > 0, 0, 1).astype(np.uint8), cv2.DIST_L2,
                                           cv2.DIST_MASK_PRECISE) if k.any() else np.full((h, w), np.inf, np.float32)
                     for k in keypoints])
    shows = np.stack([_shows_photo(m, (h, w)) for m in maps])
    inv = np.linalg.inv(maps)
    out = []
    for j in range(n):
        ys, xs = np.nonzero(keypoints[j])
        q = _project(inv[j], np.stack([xs, ys], axis=1).astype(np.float64))
        on_square = (q[:, 0] >= -0.5) & (q[:, 0] <= BASE - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= BASE - 0.5)
        hits = np.zeros(len(xs), np.int64)
        vis = np.zeros(len(xs), np.int64)
        for i in range(n):
            if i == j:
                continue
            p = _project(maps[i], q)
            px, py = np.floor(p[:, 0] + 0.5), np.floor(p[:, 1] + 0.5)
            ok = (px >= 0) & (px < w) & (py >= 0) & (py < h)
            ix, iy = px[ok].astype(np.int64), py[ok].astype(np.int64)
            seen = np.zeros(len(xs), bool)
            seen[ok] = shows[i, iy, ix]
            near = np.zeros(len(xs), bool)
            near[ok] = dist[i, iy, ix] <= RADIUS     # measured from the pixel M_i q rounds to
            vis += seen
            hits += seen & near
        vis = np.where(on_square, vis, -1)
        out.append(np.stack([ys, xs, hits, vis], axis=1))
    return out


def consensus_keypoints(keypoints: np.ndarray, maps: np.ndarray, tau: float) -> np.ndarray:
    """The keypoints of one photo's views that pass the consensus (module docstring), n x H x W uint8."""
    if not 0.0 < tau <= 1.0:
        raise BadInputError(f"--consensus {tau}: the share of other views must lie in (0, 1]")
    out = np.zeros(keypoints.shape, np.uint8)
    for j, rows in enumerate(consensus_scores(keypoints, maps)):
        ys, xs, hits, vis = rows.T
        keep = (vis == 0) | ((vis > 0) & (hits >= tau * vis))
        out[j, ys[keep], xs[keep]] = 1
    return out


def filter_pool(keypoints: np.ndarray, maps: np.ndarray, augs: int, tau: float) -> np.ndarray:
    """consensus_keypoints over a pool of ``augs`` consecutive views per photo."""
    n = len(keypoints)
    if augs < 2 or n % augs:
        raise BadInputError(f"--consensus compares views of a photo: {n} samples are not whole groups of "
                            f"--augs {augs} (at least 2)")
    return np.concatenate([consensus_keypoints(keypoints[s:s + augs], maps[s:s + augs], tau)
                           for s in range(0, n, augs)])
