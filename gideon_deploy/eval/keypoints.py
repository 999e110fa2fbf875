"""Keypoint post-processing: score levels, NMS, thresholds, top-K, descriptor sampling.

This is the specification the C post-processing mirrors bit for bit, so every
step is stated exactly and, up to descriptor normalisation, uses integers only.

Score levels
    Post-processing never looks at float scores directly. A score map is a
    ``ScoreMap``: an int32 array of *levels* ``L`` (H x W) with ``score = (L -
    offset) * scale``; levels are monotone in the score, so NMS and ranking on
    levels equal NMS and ranking on scores.

    - float heatmap ``s`` (a probability in [0, 1]): ``L = floor(s * 2^16 + 0.5)``
      computed in float64 (exact for float32 ``s``), clipped to [0, 65536];
      ``scale = 2^-16``, ``offset = 0``.
    - int8 heatmap ``q`` with quantization (scale, zero_point): ``L = q + 128``
      (0..255), ``offset = zero_point + 128``; uint8: ``L = q``, ``offset = zero_point``.

Fixed threshold ``t`` (0.005, 0.1, 0.3): a pixel passes when ``L >= T`` with
    ``T = offset + ceil(t / scale)`` (float64 division; exact for 2^-16). For
    the float map: 0.005 -> 328, 0.1 -> 6554, 0.3 -> 19661.

NMS, radius r = 4 (max-pool style, window (2r+1) x (2r+1) clipped at the image
    border): pixel p survives when every pixel q != p of its window has
    ``L[q] < L[p]``, or ``L[q] == L[p]`` and q comes *after* p in raster order
    (row-major index ``y * W + x``). Tie rule: of equal maxima within a
    window the first in raster order wins. Pixels with ``L == offset`` (score
    0 or below) never survive. NMS and the threshold commute (both depend
    only on comparisons), so the order is irrelevant.

Border: survivors closer than ``border`` = 4 pixels to an image edge are dropped
    (SuperPoint's ``remove_borders``): kept when ``border <= x < W - border`` and
    the same for y.

Ranking (top-K): survivors sorted by level descending, ties by raster index
    ascending; the best K are the first K of that order.

Adaptive threshold (the paper's EMA of the mean activation of the top pixels)
    - per-frame statistic ``m = floor(sum of the k largest levels / k)`` over the
      whole dense map before NMS, ``k = H * W / 64`` (integer division; one per
      8 x 8 SuperPoint cell, 768 at 192 x 256);
    - EMA with momentum 0.9 in integers: ``a_1 = m_1`` (initial value: the
      first frame's statistic), ``a_n = floor((9 * a_{n-1} + m_n) / 10)``;
    - the level threshold is ``T = a``: a pixel passes when ``L >= a``.
    A model carries its trained value in ONNX ``metadata_props`` key
    ``adaptive_threshold`` (a decimal score in [0, 1], e.g. ``"0.213"``); it is
    then a fixed threshold ``t`` as above. Without it the evaluator runs the
    EMA over the frames of each sequence in order (1.png, 2.png, ...) and
    applies the final ``a`` to every frame of that sequence.

Descriptor sampling at keypoint (x, y) (integer pixel coordinates)
    - coarse maps (D x Hc x Wc, cell c = H / Hc, SuperPoint style): bilinear at
      ``u = (x + 0.5) / c - 0.5`` (cell centres; torch ``grid_sample`` with
      ``align_corners=False``). In integers with denominator 2c:
      ``n = 2x + 1 - c``, ``i0 = floor(n / 2c)``, ``f = n - 2c * i0`` in [0, 2c);
      columns ``x0 = clamp(i0)``, ``x1 = clamp(i0 + 1)`` to [0, Wc - 1], weights
      ``2c - f`` and ``f``; likewise rows. The accumulator is
      ``acc = wy0*wx0*D[y0,x0] + wy0*wx1*D[y0,x1] + wy1*wx0*D[y1,x0] + wy1*wx1*D[y1,x1]``
      in that order (exact integers for integer maps: |acc| <= 256 * 255 fits int32;
      float64 for float maps).
      Clamping equals zero padding once the vector is renormalised.
    - dense maps (ALIKE style, D x H x W): ``acc = D[:, y, x]``.
    - renormalisation of a float map: ``ss = acc_0^2 + acc_1^2 + ...`` summed
      sequentially over the D channels (float64),
      ``desc = float32(acc / sqrt(ss))``, all zeros when ``ss == 0``.
    - renormalisation of an integer map (int8: ``D = q - zero_point``, the
      per-tensor scale cancels) in Q15, integers only, as the C does it:
      ``ss = sum acc^2`` (exact), ``n = floor(sqrt(ss))``,
      ``d = sign(acc) floor((2 |acc| 2^15 + n) / (2 n))`` (rounded half up in
      magnitude) clamped to [-32767, 32767], all zeros when ``ss == 0``; the
      descriptor is ``d / 2^15`` (float32, exact). ``|acc| <= 65280`` (cell at
      most 8: weights up to 256, |D| <= 255) keeps ``2 |acc| 2^15 + n`` below
      2^32, one unsigned 32-bit division per value.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..errors import BadInputError
from ..interp._kernels import isqrt

FRACTION_BITS = 16
NMS_RADIUS = 4
BORDER = 4
FIXED_THRESHOLDS = (0.005, 0.1, 0.3)
ADAPTIVE_CELL = 64          # top-pixel count k = H * W / ADAPTIVE_CELL
EMA_NUMERATOR, EMA_DENOMINATOR = 9, 10   # momentum 0.9
METADATA_KEY = "adaptive_threshold"
DESC_FRACTION_BITS = 15
DESC_MAX = (1 << DESC_FRACTION_BITS) - 1
MAX_COARSE_CELL = 8         # integer bilinear accumulators stay within 65280


@dataclass(frozen=True)
class ScoreMap:
    """Integer score levels with ``score = (levels - offset) * scale``."""

    levels: np.ndarray
    scale: float
    offset: int = 0

    def scores(self, levels: np.ndarray | int) -> np.ndarray:
        return (np.asarray(levels, dtype=np.float64) - self.offset) * self.scale


@dataclass(frozen=True)
class Keypoints:
    """Keypoints in ranking order: ``xs``, ``ys`` int pixel coordinates, ``levels``."""

    xs: np.ndarray
    ys: np.ndarray
    levels: np.ndarray

    def __len__(self) -> int:
        return int(self.xs.size)

    def take(self, index: np.ndarray | slice) -> "Keypoints":
        return Keypoints(self.xs[index], self.ys[index], self.levels[index])

    def xy(self) -> np.ndarray:
        """(N, 2) float64 array of (x, y)."""
        return np.stack([self.xs, self.ys], axis=1).astype(np.float64)


def fixed_point_scores(heatmap: np.ndarray) -> ScoreMap:
    """Levels of a float probability map: floor(s * 2^16 + 0.5) clipped to [0, 2^16]."""
    h = np.asarray(heatmap)
    if h.ndim != 2:
        raise BadInputError(f"heatmap must be H x W, got shape {h.shape}")
    if not np.all(np.isfinite(h)):
        raise BadInputError("heatmap contains NaN or infinity: the model output is not a valid score map")
    one = float(1 << FRACTION_BITS)
    levels = np.floor(h.astype(np.float64) * one + 0.5)
    return ScoreMap(np.clip(levels, 0, one).astype(np.int32), 1.0 / one, 0)


def quantized_scores(q: np.ndarray, scale: float, zero_point: int) -> ScoreMap:
    """Levels of an int8 or uint8 heatmap with its quantization parameters."""
    q = np.asarray(q)
    if q.ndim != 2:
        raise BadInputError(f"heatmap must be H x W, got shape {q.shape}")
    if q.dtype == np.int8:
        return ScoreMap(q.astype(np.int32) + 128, float(scale), int(zero_point) + 128)
    if q.dtype == np.uint8:
        return ScoreMap(q.astype(np.int32), float(scale), int(zero_point))
    raise BadInputError(f"quantized heatmap must be int8 or uint8, got {q.dtype}")


def threshold_level(threshold: float, smap: ScoreMap) -> int:
    """Smallest level whose score is >= threshold: offset + ceil(threshold / scale)."""
    if not 0.0 <= threshold <= 1.0:
        raise BadInputError(f"threshold {threshold} is outside [0, 1]")
    return smap.offset + int(math.ceil(threshold / smap.scale))


def nms_mask(levels: np.ndarray, radius: int = NMS_RADIUS, floor_level: int = 0) -> np.ndarray:
    """Max-pool style NMS with the raster-order tie rule (see module docstring)."""
    L = np.asarray(levels, dtype=np.int64)
    h, w = L.shape
    keep = L > floor_level
    low = np.iinfo(np.int64).min
    padded = np.full((h + 2 * radius, w + 2 * radius), low, dtype=np.int64)
    padded[radius:radius + h, radius:radius + w] = L
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dy == 0 and dx == 0:
                continue
            other = padded[radius + dy:radius + dy + h, radius + dx:radius + dx + w]
            earlier = dy < 0 or (dy == 0 and dx < 0)
            keep &= (other < L) if earlier else (other <= L)
    return keep


def rank_keypoints(levels: np.ndarray, mask: np.ndarray) -> Keypoints:
    """Masked pixels sorted by level descending, ties by raster index ascending."""
    flat = np.flatnonzero(mask.ravel())
    lv = np.asarray(levels).ravel()[flat].astype(np.int64)
    order = np.lexsort((flat, -lv))
    flat, lv = flat[order], lv[order]
    w = mask.shape[1]
    return Keypoints((flat % w).astype(np.int64), (flat // w).astype(np.int64), lv)


def detect_keypoints(smap: ScoreMap, min_level: int, radius: int = NMS_RADIUS,
                     border: int = BORDER, top_k: int | None = None) -> Keypoints:
    """NMS, threshold ``L >= min_level``, border removal and ranking; the best ``top_k``."""
    L = smap.levels
    mask = nms_mask(L, radius, floor_level=smap.offset) & (L >= min_level)
    if border > 0:
        mask[:border, :] = False
        mask[-border:, :] = False
        mask[:, :border] = False
        mask[:, -border:] = False
    kps = rank_keypoints(L, mask)
    return kps if top_k is None else kps.take(slice(0, top_k))


def top_pixel_mean(levels: np.ndarray, k: int | None = None) -> int:
    """floor(sum of the k largest levels / k); k defaults to H * W / 64."""
    flat = np.asarray(levels, dtype=np.int64).ravel()
    if k is None:
        k = max(1, flat.size // ADAPTIVE_CELL)
    if not 1 <= k <= flat.size:
        raise BadInputError(f"top-pixel count {k} must lie in [1, {flat.size}]")
    top = np.partition(flat, flat.size - k)[flat.size - k:]
    return int(top.sum()) // k


def ema_update(previous: int | None, statistic: int) -> int:
    """One integer EMA step (momentum 9/10); the first frame initialises it."""
    if previous is None:
        return int(statistic)
    return (EMA_NUMERATOR * int(previous) + (EMA_DENOMINATOR - EMA_NUMERATOR) * int(statistic)) \
        // EMA_DENOMINATOR


def adaptive_level(frames: Iterable[np.ndarray]) -> int:
    """The EMA of the top-pixel mean over frames (levels arrays) in order."""
    a = None
    for levels in frames:
        a = ema_update(a, top_pixel_mean(levels))
    if a is None:
        raise BadInputError("adaptive threshold needs at least one frame")
    return a


def metadata_threshold_value(meta, source: str = "the model") -> float | None:
    """The trained threshold under METADATA_KEY of a model's metadata (a str -> str map), if any."""
    if METADATA_KEY not in meta:
        return None
    try:
        value = float(meta[METADATA_KEY])
    except ValueError:
        raise BadInputError(f"{source}: metadata {METADATA_KEY}={meta[METADATA_KEY]!r} is not a number; "
                            "set it to a probability in [0, 1] or remove it") from None
    if not 0.0 <= value <= 1.0:
        raise BadInputError(f"{source}: metadata {METADATA_KEY}={value} is outside [0, 1]; "
                            "set it to a probability in [0, 1] or remove it")
    return value


def parse_threshold(value: str | float) -> float | str:
    """'adaptive' or a float in [0, 1] (the paper's fixed ones are 0.005, 0.1, 0.3)."""
    if isinstance(value, str) and value.strip().lower() == "adaptive":
        return "adaptive"
    try:
        t = float(value)
    except (TypeError, ValueError):
        raise BadInputError(f"threshold {value!r}: expected 0.005, 0.1, 0.3, another number in [0, 1] "
                            "or 'adaptive'") from None
    if not 0.0 <= t <= 1.0:
        raise BadInputError(f"threshold {t} is outside [0, 1]")
    return t


def _axis_taps(coord: np.ndarray, cell: int, size: int) -> tuple[np.ndarray, ...]:
    n = 2 * coord.astype(np.int64) + 1 - cell
    i0 = np.floor_divide(n, 2 * cell)
    f = n - 2 * cell * i0
    return (np.clip(i0, 0, size - 1), np.clip(i0 + 1, 0, size - 1), 2 * cell - f, f)


def sample_coarse(desc: np.ndarray, kps: Keypoints, cell: int) -> np.ndarray:
    """Bilinear accumulators (N x D) from a coarse D x Hc x Wc map (unnormalised)."""
    d, hc, wc = desc.shape
    x0, x1, wx0, wx1 = _axis_taps(kps.xs, cell, wc)
    y0, y1, wy0, wy1 = _axis_taps(kps.ys, cell, hc)
    integer = np.issubdtype(desc.dtype, np.integer)
    acc_t = np.int64 if integer else np.float64
    src = desc.astype(acc_t)
    acc = (wy0 * wx0).astype(acc_t) * src[:, y0, x0]
    acc = acc + (wy0 * wx1).astype(acc_t) * src[:, y0, x1]
    acc = acc + (wy1 * wx0).astype(acc_t) * src[:, y1, x0]
    acc = acc + (wy1 * wx1).astype(acc_t) * src[:, y1, x1]
    return acc.T


def sample_dense(desc: np.ndarray, kps: Keypoints) -> np.ndarray:
    """Descriptors (N x D) read directly from a full-resolution D x H x W map."""
    integer = np.issubdtype(desc.dtype, np.integer)
    return desc[:, kps.ys, kps.xs].astype(np.int64 if integer else np.float64).T


def fixed_point_rows(acc: np.ndarray) -> np.ndarray:
    """Integer accumulators (N x D) -> Q15 L2-normalised rows (int16), the C's gd_kp_describe."""
    a = np.asarray(acc, np.int64)
    if a.size and np.abs(a).max() > 65280:
        raise BadInputError(f"descriptor accumulator {int(np.abs(a).max())} exceeds 65280: the "
                            f"integer descriptor sampling supports cells up to {MAX_COARSE_CELL}")
    # each row scaled by 2^s, the largest s with max|acc| 2^s <= 65280: the floored square root
    # then keeps 15 bits of the norm however small the row (the C's gd_kp_describe)
    peak = np.abs(a).max(axis=1) if a.shape[1] else np.zeros(a.shape[0], np.int64)
    shift = np.zeros(a.shape[0], np.int64)
    grow = peak > 0
    while True:
        grow = grow & (2 * (peak << shift) <= 65280)
        if not grow.any():
            break
        shift = shift + grow
    a = a << shift[:, None]
    ss = np.zeros(a.shape[0], np.int64)
    for j in range(a.shape[1]):
        ss = ss + a[:, j] * a[:, j]
    n = isqrt(ss)[:, None]
    safe = np.where(n > 0, n, 1)
    q = np.minimum((2 * np.abs(a) * (1 << DESC_FRACTION_BITS) + safe) // (2 * safe), DESC_MAX)
    q = np.where(a < 0, -q, q)
    return np.where(n > 0, q, 0).astype(np.int16)


def normalize_rows(acc: np.ndarray) -> np.ndarray:
    """Each row divided by its L2 norm, as float32: in float64 for float rows, Q15 for integer rows."""
    acc = np.asarray(acc)
    if np.issubdtype(acc.dtype, np.integer):
        return (fixed_point_rows(acc).astype(np.float32) / np.float32(1 << DESC_FRACTION_BITS)).astype(np.float32)
    a = acc.astype(np.float64)
    ss = np.zeros(a.shape[0], dtype=a.dtype)
    for j in range(a.shape[1]):
        ss = ss + a[:, j] * a[:, j]
    norm = np.sqrt(ss)
    safe = np.where(norm > 0, norm, 1.0)
    out = a / safe[:, None]
    out[norm == 0] = 0.0
    return out.astype(np.float32)


def descriptor_accumulators(desc: np.ndarray, kps: Keypoints, image_shape: tuple[int, int]) -> np.ndarray:
    """Unnormalised N x D samples; coarse (bilinear) or dense decided by the map's size."""
    if desc.ndim != 3:
        raise BadInputError(f"descriptor map must be D x H x W, got shape {desc.shape}")
    h, w = image_shape
    if desc.shape[1:] == (h, w):
        return sample_dense(desc, kps)
    cell = h // desc.shape[1]
    if cell < 1 or desc.shape[1] * cell != h or desc.shape[2] * cell != w:
        raise BadInputError(f"descriptor map {desc.shape[1:]} is not image {image_shape} "
                            "divided by an integer cell size")
    return sample_coarse(desc, kps, cell)


def sample_descriptors(desc: np.ndarray, kps: Keypoints, image_shape: tuple[int, int]) -> np.ndarray:
    """L2-normalised N x D descriptors (float32); integer maps normalised in Q15."""
    return normalize_rows(descriptor_accumulators(desc, kps, image_shape))


def postprocess(smap: ScoreMap, desc: np.ndarray, min_level: int, top_k: int | None = None,
                radius: int = NMS_RADIUS, border: int = BORDER) -> tuple[Keypoints, np.ndarray]:
    """The whole post-processing the C mirrors: keypoints in ranking order and their descriptors."""
    kps = detect_keypoints(smap, min_level, radius, border, top_k)
    return kps, sample_descriptors(desc, kps, smap.levels.shape)
