"""Shift equivariance of a detector: do its keypoints move with the image by whole pixels?

A cell detector (SuperPoint's 65-channel head, Gideon's) decides where in its
8 x 8 cell a keypoint sits from features sampled every 8 pixels. A shift by a
multiple of 8 moves each cell's content to another cell and keeps its phase;
any other shift changes what every cell sees. The test has no warp, no
interpolation and no photometric change in the way.

Crops (``shifted_crops``): a grey photo resized to (H + m) x (W + m), m the
largest shift, and cut at rows dy, columns dx to H x W, for (0, 0) and every
(0, d) and (d, 0). The crop at (dy, dx) shows at pixel p what the crop at
(0, 0) shows at p + (dx, dy), exactly.

Figure (``shift_agreement``): a reference keypoint p of the (0, 0) crop is
expected at p - (dx, dy) in the shifted crop; of the expected points at least
``border`` pixels inside it, the share with a keypoint of the shifted crop
within ``distance`` pixels (Euclidean; eval.agreement.keypoint_agreement, so
at most its first 1000 points). 1.0 for a detector that commutes with
integer shifts, for every d.
"""
from __future__ import annotations

import numpy as np

from .. import imageio
from .agreement import keypoint_agreement

BORDER = 4


def shift_offsets(shifts) -> list[tuple[int, int]]:
    """(0, 0), then (0, d) and (d, 0) for every d: (dy, dx) crop origins."""
    return [(0, 0)] + [(0, d) for d in shifts] + [(d, 0) for d in shifts]


def shifted_crops(grey: np.ndarray, size: tuple[int, int], shifts) -> dict[tuple[int, int], np.ndarray]:
    """{(dy, dx): H x W crop} of ``grey`` resized to (H + max shift) x (W + max shift)."""
    h, w = size
    m = max(shifts)
    big = imageio.resize(grey, h + m, w + m)
    return {(dy, dx): big[dy:dy + h, dx:dx + w] for dy, dx in shift_offsets(shifts)}


def shift_agreement(reference_xy: np.ndarray, shifted_xy: np.ndarray, shift: tuple[int, int],
                    size: tuple[int, int], distance: float = 1.0, border: int = BORDER) -> float | None:
    """Share of the reference points expected inside the shifted crop found within ``distance``; None if none."""
    h, w = size
    dy, dx = shift
    expected = np.asarray(reference_xy, np.float64).reshape(-1, 2) - np.array([dx, dy], np.float64)
    inside = ((expected[:, 0] >= border) & (expected[:, 0] < w - border)
              & (expected[:, 1] >= border) & (expected[:, 1] < h - border))
    if not inside.any() or len(shifted_xy) == 0:
        return None
    return keypoint_agreement(expected[inside], shifted_xy, distance)
