"""The float32 network's own floor: its figures on inputs changed by one grey level.

An int8 row's change (``delta_pct``) and keypoint agreement only mean something
next to how much the float32 network moves under a change nobody would call a
change. ``dither`` moves every pixel of a uint8 image by d in {-1, 0, +1} grey
level, uniform and independent per pixel, then clips to 0..255:

    out[p] = clip(img[p] + d[p], 0, 255),   d ~ U{-1, 0, 1},
    rng seed = first 8 bytes (little endian) of SHA-256(img bytes, shape[, draw])

so the same image always gets the same noise (outputs stay byte-identical from
run to run), and two different images get independent noise, like the last bit
of a camera's pixels. The noise's standard deviation is sqrt(2/3) = 0.82 grey
levels. The int8 network reads the uint8 image exactly (input scale 1/255), so
int8 adds no input noise of its own: this row measures how the float32 network
responds to a change of the input's last bit, the floor against which to read
an int8 row's change and agreement (docs/quantization.md). ``draw`` > 0 gives
another, independent noise image for the same input (``eval`` uses draw 0).
"""
from __future__ import annotations

import hashlib
from typing import Callable

import numpy as np


def _steps(a: np.ndarray, draw: int) -> np.ndarray:
    """d in {-1, 0, +1} per element, seeded by a's bytes and shape (and ``draw`` when > 0)."""
    digest = hashlib.sha256(a.tobytes() + (str(a.shape) + (f"/{draw}" if draw else "")).encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little")).integers(-1, 2, a.shape)


def dither(img: np.ndarray, draw: int = 0) -> np.ndarray:
    """``img`` (uint8) with every pixel moved by -1, 0 or +1 grey level, seeded by its own bytes."""
    if img.dtype != np.uint8:
        raise TypeError(f"dither expects a uint8 image, got {img.dtype}")
    return np.clip(img.astype(np.int16) + _steps(img, draw), 0, 255).astype(np.uint8)


def dither_unit(x: np.ndarray, draw: int = 0) -> np.ndarray:
    """A float image in [0, 1] (grey level / 255, as the models read it) moved by d / 255, d in
    {-1, 0, +1} per pixel, clipped to [0, 1]: ``dither`` for an input that is already scaled."""
    x = np.asarray(x)
    return np.clip(x + _steps(x, draw).astype(x.dtype) / x.dtype.type(255.0), 0.0, 1.0).astype(x.dtype)


class Dithered:
    """An extractor (image -> Frame) that runs ``extract`` on the dithered image."""

    def __init__(self, extract: Callable, draw: int = 0):
        self.extract, self.draw = extract, draw

    def __call__(self, img: np.ndarray):
        return self.extract(dither(img, self.draw))
