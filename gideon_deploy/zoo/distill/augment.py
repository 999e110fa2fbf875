"""Training data for distillation: seeded augmented samples and their on-the-fly transforms.

Two stages, both deterministic for a seed:

1. ``augmented_sample(img, rng, size, border)`` - once per (photo, augmentation index),
   before the teacher sees it (its targets are cached, see teacher.py):
   grey (ITU-R 601 luma) -> resize so the shorter side is 256 (area) -> centre crop
   256 x 256 -> rotation by k * 90 degrees (k uniform in 0..3; the square keeps its
   shape) -> then, with ``border="constant"`` (the default): with probability 1/2 a
   photometric change (eval.datasets.photometric_change: gamma, gain, bias, shading
   ramp, noise), then with probability 1/2 a random homography
   (eval.datasets.random_homography: rotation +-25 deg, scale 0.7-1.4, corner jitter,
   shift) filled with black outside the photo, as the evaluation's viewpoint pairs
   are (the fill stays exactly 0 because the photometric change comes first); with
   ``border="reflect"`` (the earlier recipe) the homography first, reflected borders
   (no black edges), then the photometric change. Last, centre crop to ``size``
   (192 x 256). The generator for photo i, augmentation j is
   ``np.random.default_rng([seed, i, j])``.

2. ``random_transform`` - every training step, on a sample *and* its teacher targets
   together: a random crop of ``crop`` x ``crop`` pixels aligned to the 8-pixel
   grid (so the 1/8 descriptor grid is cropped exactly), then one of the eight
   symmetries of the square (rotation by 0/90/180/270, optionally a horizontal
   flip). A square crop is what makes 90/270 rotations possible within a batch.
   With ``phase`` (``--phase-shift``) the crop moves by 0..7 more pixels along
   each axis: without it, the half of the samples with no homography shows each
   photo at one phase of the 8 x 8 cells only.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...errors import BadInputError
from ...imageio import optional_import
from ...eval.adapters import resize_image, to_grey
from ...eval.datasets import photometric_change, random_homography

BASE = 256
CELL = 8
BORDERS = ("constant", "reflect")


def square_base(img: np.ndarray, side: int = BASE) -> np.ndarray:
    """Grey uint8, shorter side resized to ``side``, centre crop side x side."""
    g = to_grey(img)
    h, w = g.shape
    s = side / min(h, w)
    nh, nw = max(side, round(h * s)), max(side, round(w * s))
    g = resize_image(g, (nh, nw))
    y0, x0 = (nh - side) // 2, (nw - side) // 2
    return np.ascontiguousarray(g[y0:y0 + side, x0:x0 + side])


def centre_crop(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    h, w = img.shape[:2]
    th, tw = size
    if th > h or tw > w:
        raise BadInputError(f"cannot crop {h}x{w} to {th}x{tw}: the model input must fit in {BASE}x{BASE}")
    y0, x0 = (h - th) // 2, (w - tw) // 2
    return np.ascontiguousarray(img[y0:y0 + th, x0:x0 + tw])


def _warp(g: np.ndarray, rng: np.random.Generator, border: str) -> tuple[np.ndarray, np.ndarray]:
    """(image, H): with probability 1/2 warped by a random homography H (pixel coordinates), else H = I."""
    cv2 = optional_import("cv2", "eval", "the distillation augmentation")

    if rng.random() >= 0.5:
        return g, np.eye(3)
    H = random_homography(rng, g.shape)
    mode = cv2.BORDER_CONSTANT if border == "constant" else cv2.BORDER_REFLECT_101
    return cv2.warpPerspective(g, H, (g.shape[1], g.shape[0]), flags=cv2.INTER_LINEAR, borderMode=mode,
                               borderValue=0), H


def _photometric(g: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return photometric_change(rng, g) if rng.random() < 0.5 else g


def augmented_sample(img: np.ndarray, rng: np.random.Generator, size: tuple[int, int],
                     border: str = "constant") -> np.ndarray:
    """One augmented grey uint8 image of shape ``size`` (see module docstring)."""
    return augmented_view(img, rng, size, border)[0]


def rotation_map(k: int, side: int) -> np.ndarray:
    """3 x 3 map of pixel coordinates (x, y, 1) under np.rot90(., k) of a side x side image.

    np.rot90 once gives out[r, c] = in[c, side - 1 - r]: the source pixel (x, y) lands at (y, side - 1 - x)."""
    once = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, side - 1.0], [0.0, 0.0, 1.0]])
    return np.linalg.matrix_power(once, k % 4)


def augmented_view(img: np.ndarray, rng: np.random.Generator, size: tuple[int, int],
                   border: str = "constant") -> tuple[np.ndarray, np.ndarray]:
    """(augmented_sample, M): M maps pixel coordinates (x, y, 1) of square_base(img) to the sample's.

    The same draws from ``rng`` as augmented_sample. With ``border="constant"`` a sample pixel p shows
    the photo where M^-1 p falls inside the square; elsewhere it is the black fill."""
    if border not in BORDERS:
        raise BadInputError(f"--warp-border {border}: choose one of {', '.join(BORDERS)}")
    g = square_base(img)
    k = int(rng.integers(0, 4))
    g = np.ascontiguousarray(np.rot90(g, k))
    if border == "constant":
        g, H = _warp(_photometric(g, rng), rng, border)
    else:
        g, H = _warp(g, rng, border)
        g = _photometric(g, rng)
    th, tw = size
    shift = np.array([[1.0, 0.0, -((g.shape[1] - tw) // 2)], [0.0, 1.0, -((g.shape[0] - th) // 2)],
                      [0.0, 0.0, 1.0]])
    return centre_crop(g, size), shift @ H @ rotation_map(k, BASE)


@dataclass(frozen=True)
class Transform:
    """An h x w crop at (y + py, x + px), (y, x) 8-aligned, then ``rot`` quarter turns and a horizontal flip."""

    y: int
    x: int
    h: int
    w: int
    rot: int
    flip: bool
    py: int = 0
    px: int = 0

    def apply(self, a: np.ndarray, cell: int = 1) -> np.ndarray:
        """Apply to an array whose last two axes are the image (cell 1) or its 1/8 grid (cell 8)."""
        y, x, h, w = self.y // cell, self.x // cell, self.h // cell, self.w // cell
        if cell == 1:
            out = a[..., y + self.py:y + self.py + h, x + self.px:x + self.px + w]
        elif self.py or self.px:
            out = _subcell(a, y, x, h, w, self.py / cell, self.px / cell)
        else:
            out = a[..., y:y + h, x:x + w]
        out = np.rot90(out, self.rot, axes=(-2, -1))
        if self.flip:
            out = out[..., :, ::-1]
        return np.ascontiguousarray(out)


def _subcell(a: np.ndarray, y: int, x: int, h: int, w: int, fy: float, fx: float) -> np.ndarray:
    """The h x w cells of a 1/8 descriptor grid (C x H/8 x W/8) seen from a crop fy, fx cells below and
    right of cell (y, x): bilinear, then L2-normalised along C.

    Cell i of the shifted crop is centred fy cells after grid cell y + i, so it takes
    (1 - fy) of row y + i and fy of row y + i + 1 (the last row repeated at the edge), and
    likewise along x. For the teacher's mean-pooled cells (teacher.pool_descriptors) this
    is the mean over the shifted cell up to the cells' normalisation, which is redone."""
    rows = np.minimum(np.arange(y, y + h + 1), a.shape[-2] - 1)
    cols = np.minimum(np.arange(x, x + w + 1), a.shape[-1] - 1)
    g = a[..., rows[:, None], cols[None, :]].astype(np.float32)
    top = (1 - fx) * g[..., :-1, :-1] + fx * g[..., :-1, 1:]
    bottom = (1 - fx) * g[..., 1:, :-1] + fx * g[..., 1:, 1:]
    out = (1 - fy) * top + fy * bottom
    return out / np.maximum(np.sqrt((out * out).sum(axis=-3, keepdims=True)), np.float32(1e-12))


def random_transform(rng: np.random.Generator, size: tuple[int, int], side: int | None,
                     phase: bool = False) -> Transform:
    """A uniformly random grid-aligned square crop and symmetry of the square.

    ``side`` None: no crop; the rotation is then 0 or 180 degrees (the shape stays).
    ``phase``: the crop also moves by a uniform (py, px) in 0..7 pixels (the 8-aligned
    origin is drawn among those that leave room for it), so the student sees every
    photo at every phase of its 8 x 8 cells; the image and keypoints are cropped there
    exactly, the teacher's 1/8 descriptors interpolated (_subcell). The draws of a
    run without it are unchanged.
    """
    h, w = size
    if side is None:
        if phase:
            raise BadInputError("--phase-shift moves the crop inside the sample: give --crop")
        return Transform(0, 0, h, w, 2 * int(rng.integers(0, 2)), bool(rng.integers(0, 2)))
    room = CELL - 1 if phase else 0
    if side % CELL or side + room > min(h, w) or side < CELL:
        raise BadInputError(f"--crop {side}: must be a multiple of {CELL} in [{CELL}, {min(h, w) - room}]"
                            + (" with --phase-shift" if phase else ""))
    y = CELL * int(rng.integers(0, (h - side - room) // CELL + 1))
    x = CELL * int(rng.integers(0, (w - side - room) // CELL + 1))
    t = Transform(y, x, side, side, int(rng.integers(0, 4)), bool(rng.integers(0, 2)))
    if not phase:
        return t
    return replace(t, py=int(rng.integers(0, CELL)), px=int(rng.integers(0, CELL)))
