"""Augmentation: determinism for a seed, shapes, and transforms that keep image and targets aligned."""
from __future__ import annotations

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError
from gideon_deploy.eval.datasets import read_image
from gideon_deploy.zoo.distill.augment import (Transform, augmented_sample, augmented_view, random_transform,
                                               rotation_map, square_base)
from gideon_deploy.zoo.distill.teacher import pool_descriptors

from gideon_deploy.paths import calibration_dir


@pytest.fixture(scope="module")
def photo():
    return read_image(calibration_dir() / "brick.png")


def test_augmented_sample_is_deterministic_for_a_seed(photo):
    a = augmented_sample(photo, np.random.default_rng([0, 3, 1]), (192, 256))
    b = augmented_sample(photo, np.random.default_rng([0, 3, 1]), (192, 256))
    c = augmented_sample(photo, np.random.default_rng([0, 3, 2]), (192, 256))
    assert a.shape == (192, 256) and a.dtype == np.uint8
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_square_base_keeps_aspect_and_centre():
    img = np.zeros((300, 600), np.uint8)
    img[:, 150:450] = 200                      # the central square
    g = square_base(img)
    assert g.shape == (256, 256) and g.min() == 200


def test_random_transform_is_deterministic_and_grid_aligned():
    t1 = random_transform(np.random.default_rng(5), (192, 256), 128)
    t2 = random_transform(np.random.default_rng(5), (192, 256), 128)
    assert t1 == t2 and t1.y % 8 == 0 and t1.x % 8 == 0
    full = random_transform(np.random.default_rng(1), (192, 256), None)
    assert full.rot in (0, 2) and (full.h, full.w) == (192, 256)
    with pytest.raises(BadInputError, match="--crop"):
        random_transform(np.random.default_rng(0), (192, 256), 100)


@pytest.mark.parametrize("rot", [0, 1, 2, 3])
@pytest.mark.parametrize("flip", [False, True])
def test_transform_moves_image_cells_and_descriptor_grid_together(rot, flip):
    grid = np.arange(24 * 32, dtype=np.int64).reshape(24, 32)
    image = np.kron(grid, np.ones((8, 8), np.int64))       # every 8x8 cell holds its grid index
    t = Transform(16, 40, 128, 128, rot, flip)
    out_img, out_grid = t.apply(image), t.apply(grid[None], cell=8)[0]
    assert out_img.shape == (128, 128) and out_grid.shape == (16, 16)
    assert np.array_equal(out_img[::8, ::8], out_grid)
    assert np.array_equal(out_img[7::8, 7::8], out_grid)


def test_phase_shift_moves_the_crop_off_the_grid_and_interpolates_the_descriptor_cells():
    """--phase-shift: image and keypoints cropped exactly at (y + py, x + px); the 1/8 descriptors of the
    shifted cells are the normalised means of the shifted 8 x 8 windows of a full-resolution map."""
    from gideon_deploy.zoo.distill.teacher import pool_descriptors

    rng = np.random.default_rng(3)
    draws = [random_transform(rng, (192, 256), 128, phase=True) for _ in range(400)]
    assert {t.py for t in draws} == set(range(8)) == {t.px for t in draws}
    assert all(t.y % 8 == 0 and t.x % 8 == 0 and t.y + t.py + 128 <= 192 and t.x + t.px + 128 <= 256
               for t in draws)
    # without it the draws are those of the code before the option (recorded from commit 79ff3bf)
    rng = np.random.default_rng(3)
    plain = [random_transform(rng, (192, 256), 128) for _ in range(4)]
    assert [(t.y, t.x, t.rot, t.flip, t.py, t.px) for t in plain] == [
        (56, 8, 0, False, 0, 0), (8, 104, 3, True, 0, 0), (0, 8, 1, False, 0, 0), (40, 64, 1, False, 0, 0)]
    image = np.arange(192 * 256).reshape(192, 256)
    t = Transform(16, 40, 64, 64, 1, True, 5, 3)
    assert np.array_equal(t.apply(image), Transform(0, 0, 64, 64, 1, True).apply(image[21:, 43:]))
    # a full-resolution descriptor map smooth along each axis: the mean over a shifted window is the
    # bilinear blend of the two cell means it straddles (exactly for a map linear within the cells' span)
    yy, xx = np.mgrid[0:192, 0:256].astype(np.float64)
    full = np.stack([np.ones_like(yy), yy / 192, xx / 256])
    cells = pool_descriptors(full, 1)
    t = Transform(16, 40, 64, 64, 0, False, 4, 6)
    want = pool_descriptors(full[:, 20:20 + 64, 46:46 + 64], 1)
    got = t.apply(cells, cell=8)
    assert got.shape == want.shape == (3, 8, 8)
    assert np.allclose(got, want, atol=2e-4)
    assert np.allclose(np.sqrt((got ** 2).sum(0)), 1.0, atol=1e-6)
    with pytest.raises(BadInputError, match="--phase-shift"):
        random_transform(np.random.default_rng(0), (192, 256), None, phase=True)
    with pytest.raises(BadInputError, match="--crop 192.*with --phase-shift"):
        random_transform(np.random.default_rng(0), (192, 256), 192, phase=True)


def test_pool_descriptors_mean_pools_and_normalises():
    d = np.zeros((2, 16, 16))
    d[0, :8, :8] = 3.0
    d[1, :8, 8:] = 2.0
    d[0, 8:, :] = 1.0
    d[1, 8:, :4] = 1.0                               # half of the block
    p = pool_descriptors(d, 1)
    assert p.shape == (2, 2, 2)
    assert np.allclose(p[:, 0, 0], [1, 0]) and np.allclose(p[:, 0, 1], [0, 1])
    assert np.allclose(p[:, 1, 0], np.array([1.0, 0.5]) / np.sqrt(1.25))
    assert np.allclose(p[:, 1, 1], [1, 0])
    assert np.allclose(pool_descriptors(d[:, ::8, ::8] + 1, 8), (d[:, ::8, ::8] + 1) / np.linalg.norm(
        d[:, ::8, ::8] + 1, axis=0))


def test_constant_border_leaves_black_fill_and_reflect_does_not():
    """Warped samples: exactly-0 fill outside the photo (as eval's viewpoint pairs), none when reflected."""
    bright = np.full((300, 400), 200, np.uint8)
    black = [augmented_sample(bright, np.random.default_rng([0, 0, j]), (192, 256)) for j in range(12)]
    reflect = [augmented_sample(bright, np.random.default_rng([0, 0, j]), (192, 256), "reflect")
               for j in range(12)]
    assert any((s == 0).mean() > 0.01 for s in black)
    assert all(s.min() > 20 for s in reflect)
    with pytest.raises(BadInputError, match="--warp-border"):
        augmented_sample(bright, np.random.default_rng(0), (192, 256), "wrap")


@pytest.mark.parametrize("k", [0, 1, 2, 3])
def test_rotation_map_follows_np_rot90(k):
    img = np.arange(7 * 7).reshape(7, 7)
    rot = np.rot90(img, k)
    m = rotation_map(k, 7)
    for y in range(7):
        for x in range(7):
            u, v, one = m @ [x, y, 1.0]
            assert one == 1.0 and rot[int(v), int(u)] == img[y, x]


@pytest.mark.parametrize("border", ["constant", "reflect"])
def test_augmented_view_maps_base_points_to_where_the_sample_shows_them(border):
    """Gaussian dots on a 256 x 256 base: each visible dot's centroid in the sample sits at M applied to it."""
    yy, xx = np.mgrid[0:256, 0:256]
    dots = [(x, y) for x in range(24, 240, 36) for y in range(24, 240, 36)]
    base = sum(np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / (2 * 2.0 ** 2)) for x, y in dots)
    base = np.clip(255 * base, 0, 255).astype(np.uint8)
    checked = 0
    for j in range(16):
        img, m = augmented_view(base, np.random.default_rng([0, 4, j]), (192, 256), border)
        assert np.array_equal(img, augmented_sample(base, np.random.default_rng([0, 4, j]), (192, 256), border))
        for x, y in dots:
            u, v, w = m @ [x, y, 1.0]
            u, v = u / w, v / w
            if not (8 <= u < 248 and 8 <= v < 184):
                continue
            iu, iv = int(round(u)), int(round(v))
            win = img[iv - 5:iv + 6, iu - 5:iu + 6].astype(np.float64)
            win = np.maximum(win - np.median(win), 0)
            if win.sum() < 200:             # a dot shrunk or dimmed below the noise
                continue
            wy, wx = np.mgrid[-5:6, -5:6]
            assert abs((win * wx).sum() / win.sum() + iu - u) < 0.75
            assert abs((win * wy).sum() / win.sum() + iv - v) < 0.75
            checked += 1
    assert checked > 100
