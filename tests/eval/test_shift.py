"""eval.shift on constructed detectors with known answers."""
from __future__ import annotations

import numpy as np

from gideon_deploy.eval.shift import shift_agreement, shifted_crops

SIZE = (64, 96)
SHIFTS = range(1, 9)


def _photo() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (80, 120), dtype=np.uint8)


def test_crops_are_exact_translations():
    crops = shifted_crops(_photo(), SIZE, SHIFTS)
    base = crops[(0, 0)]
    assert all(c.shape == SIZE for c in crops.values()) and len(crops) == 17
    for d in SHIFTS:
        assert np.array_equal(crops[(0, d)][:, :-d], base[:, d:])
        assert np.array_equal(crops[(d, 0)][:-d], base[d:])


def _local_maxima(img: np.ndarray) -> np.ndarray:
    """A detector that commutes with shifts: strict 3x3 maxima of the image, (x, y)."""
    c = img[1:-1, 1:-1].astype(int)
    mask = np.ones_like(c, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                mask &= c > img[1 + dy:img.shape[0] - 1 + dy, 1 + dx:img.shape[1] - 1 + dx]
    ys, xs = np.nonzero(mask)
    return np.stack([xs + 1, ys + 1], axis=1).astype(np.float64)


def test_a_shift_equivariant_detector_scores_one_at_every_shift():
    crops = shifted_crops(_photo(), SIZE, SHIFTS)
    ref = _local_maxima(crops[(0, 0)])
    for d in SHIFTS:
        for shift in ((0, d), (d, 0)):
            assert shift_agreement(ref, _local_maxima(crops[shift]), shift, SIZE, 0.0) == 1.0


def test_a_detector_snapped_to_its_cells_agrees_only_at_multiples_of_the_cell():
    """Points snapped to their 8 x 8 cell's centre: after a shift d in 1..7 every expected point is
    min(d, 8 - d) >= 1 px from every centre; after 8 the same cells' content has moved one cell."""
    crops = shifted_crops(_photo(), SIZE, SHIFTS)

    def snapped(img):
        return np.unique(np.floor(_local_maxima(img) / 8) * 8 + 3.5, axis=0)

    ref = snapped(crops[(0, 0)])
    assert shift_agreement(ref, snapped(crops[(0, 8)]), (0, 8), SIZE, 0.0) == 1.0
    assert shift_agreement(ref, snapped(crops[(8, 0)]), (8, 0), SIZE, 0.0) == 1.0
    for d in range(1, 8):
        assert shift_agreement(ref, snapped(crops[(0, d)]), (0, d), SIZE, 0.5) == 0.0
        assert shift_agreement(ref, snapped(crops[(d, 0)]), (d, 0), SIZE, 0.5) == 0.0


def test_points_outside_the_shifted_crop_do_not_count():
    ref = np.array([[5.0, 30.0], [50.0, 30.0]])                 # x = 5 leaves the crop after a shift of 2
    assert shift_agreement(ref, np.array([[48.0, 30.0]]), (0, 2), SIZE) == 1.0
    assert shift_agreement(ref[:1], np.array([[48.0, 30.0]]), (0, 2), SIZE) is None
