"""Activation-range observers: streaming, bounded memory, one per tensor.

Every observer sees a tensor's values one calibration image at a time
(``update(x)``) and finally answers ``range() -> (lo, hi)``, the real interval
mapped onto int8. The interval always contains 0 (the zero point must be an
exact integer) and is never wider than the observed [min, max].

- ``minmax``: the running min and max (two floats of state).
- ``percentile``: the ``p``-th and ``(100-p)``-th percentiles of the histogram
  (default p = 99.99), clipped to [min, max].
- ``entropy``: TensorRT's calibrator. On the histogram of |x| (bins of width w
  from 0), for every candidate threshold T = i*w (i >= levels), P is the
  histogram truncated at i with the outliers added to its last bin and Q is P
  merged into ``levels`` equal groups and expanded back over the non-empty
  bins; T minimises KL(P || Q). ``levels`` is 128 for a two-sided tensor and
  255 for a one-sided one (e.g. after ReLU). The range is [-T, T] cut to
  [min, max].
- ``mse``: the range [a*min, b*max], a and b on a grid of 100 values in (0, 1]
  (two rounds of coordinate descent: b, then a), that minimises the expected squared error sum_bins n_b * e(c_b) over bin centres
  c_b, with e = step^2/12 inside the range (uniform rounding error) and
  (c - clip(c))^2 outside.

The histogram (``StreamingHistogram``) has bins of width w anchored at 0
(bin k covers [k w, (k+1) w)), at most ``bins`` of them. When new values fall
outside, w doubles (bin k merges into k // 2, exact) until the span fits, so
memory stays bounded and no value is ever dropped.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import BadInputError

OBSERVERS = ("minmax", "percentile", "entropy", "mse")
MODEL_OBSERVER = "model"          # the CLI default: the model's own choice (resolve_observer)
OBSERVER_METADATA = "quant_observer"


def resolve_observer(observer: str, metadata) -> str:
    """The observer to calibrate with: ``observer`` itself, or for "model" the model's ONNX metadata.

    A model may name the observer measured best for it in its metadata_props
    (``quant_observer``, one of OBSERVERS; the bundled Gideon: percentile,
    docs/quantization.md); without that key "model" means minmax, the default of
    every other model. ``metadata`` is Graph.metadata (frontend.onnx_import keeps the key)."""
    if observer != MODEL_OBSERVER:
        return observer
    named = metadata.get(OBSERVER_METADATA)
    if named is None:
        return "minmax"
    if named not in OBSERVERS:
        raise BadInputError(f"{metadata.get('source', 'the model')}: metadata {OBSERVER_METADATA} = {named!r} is no "
                            f"observer ({', '.join(OBSERVERS)}): fix the metadata or pass --observer")
    return named


class StreamingHistogram:
    """A signed histogram with bin width doubling on range growth (exact merging)."""

    def __init__(self, bins: int = 2048):
        self.max_bins = int(bins)
        self.width = 0.0
        self.k0 = 0
        self.counts = np.zeros(0, dtype=np.int64)

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x, dtype=np.float64).ravel()
        if x.size == 0:
            return
        lo, hi = float(x.min()), float(x.max())
        if self.width == 0.0:
            span = max(abs(lo), abs(hi))
            self.width = span / (self.max_bins // 2) if span > 0 else 1e-12
        k_lo, k_hi = math.floor(lo / self.width), math.floor(hi / self.width)
        if self.counts.size:
            k_lo, k_hi = min(k_lo, self.k0), max(k_hi, self.k0 + self.counts.size - 1)
        while k_hi - k_lo + 1 > self.max_bins:
            self._double()
            k_lo, k_hi = math.floor(lo / self.width), math.floor(hi / self.width)
            if self.counts.size:
                k_lo, k_hi = min(k_lo, self.k0), max(k_hi, self.k0 + self.counts.size - 1)
        self._grow_to(k_lo, k_hi)
        k = np.floor(x / self.width).astype(np.int64) - self.k0
        np.clip(k, 0, self.counts.size - 1, out=k)  # guards float rounding at the edges
        self.counts += np.bincount(k, minlength=self.counts.size)

    def _double(self) -> None:
        if self.counts.size:
            ks = np.arange(self.k0, self.k0 + self.counts.size) // 2
            new_k0 = int(ks[0])
            merged = np.zeros(int(ks[-1]) - new_k0 + 1, dtype=np.int64)
            np.add.at(merged, ks - new_k0, self.counts)
            self.k0, self.counts = new_k0, merged
        self.width *= 2.0

    def _grow_to(self, k_lo: int, k_hi: int) -> None:
        if not self.counts.size:
            self.k0, self.counts = k_lo, np.zeros(k_hi - k_lo + 1, dtype=np.int64)
            return
        before = self.k0 - k_lo
        after = k_hi - (self.k0 + self.counts.size - 1)
        if before > 0 or after > 0:
            self.counts = np.concatenate([np.zeros(max(before, 0), np.int64), self.counts,
                                          np.zeros(max(after, 0), np.int64)])
            self.k0 = min(self.k0, k_lo)

    def edges(self) -> np.ndarray:
        """Left edges of the bins."""
        return (self.k0 + np.arange(self.counts.size)) * self.width

    def abs_counts(self) -> np.ndarray:
        """The histogram of |x| on bins [j w, (j+1) w), j >= 0 (negative bin k folds to -k-1)."""
        ks = self.k0 + np.arange(self.counts.size)
        js = np.where(ks >= 0, ks, -ks - 1)
        out = np.zeros(int(js.max()) + 1 if js.size else 0, dtype=np.int64)
        np.add.at(out, js, self.counts)
        return out


class Observer:
    """Running min/max; subclasses refine ``range()``."""

    name = "minmax"
    uses_histogram = False

    def __init__(self, bins: int = 2048):
        self.min = math.inf
        self.max = -math.inf
        self.count = 0
        self.hist = StreamingHistogram(bins) if self.uses_histogram else None

    def update(self, x: np.ndarray) -> None:
        x = np.asarray(x)
        if x.size == 0:
            return
        if not np.all(np.isfinite(x)):
            raise BadInputError("calibration produced a non-finite activation (inf or NaN): "
                                "check the model and the input scaling")
        self.min = min(self.min, float(x.min()))
        self.max = max(self.max, float(x.max()))
        self.count += x.size
        if self.hist is not None:
            self.hist.update(x)

    def observed(self) -> tuple[float, float]:
        """The exact observed [min, max], widened to contain 0."""
        if self.count == 0:
            return 0.0, 0.0
        return min(self.min, 0.0), max(self.max, 0.0)

    def range(self) -> tuple[float, float]:
        return self.observed()


class PercentileObserver(Observer):
    name = "percentile"
    uses_histogram = True

    def __init__(self, bins: int = 2048, percentile: float = 99.99):
        super().__init__(bins)
        self.percentile = float(percentile)

    def range(self) -> tuple[float, float]:
        lo, hi = self.observed()
        if self.count == 0:
            return lo, hi
        cdf = np.cumsum(self.hist.counts) / self.count
        edges = self.hist.edges()
        tail = (100.0 - self.percentile) / 100.0
        i_lo = int(np.searchsorted(cdf, tail, side="left"))
        i_hi = int(np.searchsorted(cdf, 1.0 - tail, side="left"))
        p_lo = edges[min(i_lo, edges.size - 1)]
        p_hi = edges[min(i_hi, edges.size - 1)] + self.hist.width
        return min(max(lo, p_lo), 0.0), max(min(hi, p_hi), 0.0)


class EntropyObserver(Observer):
    name = "entropy"
    uses_histogram = True

    def range(self) -> tuple[float, float]:
        lo, hi = self.observed()
        if self.count == 0 or (lo == 0.0 and hi == 0.0):
            return lo, hi
        levels = 255 if (lo == 0.0 or hi == 0.0) else 128
        t = kl_threshold(self.hist.abs_counts(), self.hist.width, levels)
        return max(lo, -t), min(hi, t)


class MSEObserver(Observer):
    name = "mse"
    uses_histogram = True

    def range(self) -> tuple[float, float]:
        lo, hi = self.observed()
        if self.count == 0 or hi - lo == 0.0:
            return lo, hi
        centres = self.hist.edges() + self.hist.width / 2
        counts = self.hist.counts.astype(np.float64)
        grid = np.linspace(0.01, 1.0, 100)
        best_lo, best_hi = lo, hi
        for _ in range(2):  # coordinate descent: the upper end, then the lower end
            if best_hi > 0:
                errs = [clipping_mse(centres, counts, best_lo, a * hi) for a in grid]
                best_hi = float(grid[int(np.argmin(errs))] * hi)
            if best_lo < 0:
                errs = [clipping_mse(centres, counts, a * lo, best_hi) for a in grid]
                best_lo = float(grid[int(np.argmin(errs))] * lo)
        return best_lo, best_hi


def clipping_mse(values: np.ndarray, counts: np.ndarray, lo: float, hi: float) -> float:
    """Expected squared int8 error of values (weighted by counts) quantized on [lo, hi]."""
    step = (hi - lo) / 255.0
    clipped = np.clip(values, lo, hi)
    inside = (values >= lo) & (values <= hi)
    err = np.where(inside, step * step / 12.0, (values - clipped) ** 2)
    return float(np.sum(counts * err))


def kl_threshold(abs_counts: np.ndarray, width: float, levels: int) -> float:
    """TensorRT's entropy threshold over a histogram of |x| (see the module docstring)."""
    hist = abs_counts.astype(np.float64)
    n = hist.size
    if n <= levels:
        return n * width
    best, best_i = math.inf, n
    step = max(1, (n - levels) // 512)  # at most ~512 candidates: bounded time per tensor
    for i in range(levels, n + 1, step):
        p = hist[:i].copy()
        p[-1] += hist[i:].sum()
        q = _merge_expand(hist[:i], p > 0, levels)
        d = _kl(p, _smooth(q))
        if d < best:
            best, best_i = d, i
    return best_i * width


def _merge_expand(p: np.ndarray, nonzero: np.ndarray, levels: int) -> np.ndarray:
    """Merge p into ``levels`` groups and spread each group's mass over its ``nonzero`` bins."""
    i = p.size
    group = (np.arange(i) * levels) // i
    mass = np.bincount(group, weights=p, minlength=levels)
    support = np.bincount(group, weights=nonzero.astype(np.float64), minlength=levels)
    per_bin = np.divide(mass, support, out=np.zeros(levels), where=support > 0)
    return np.where(nonzero, per_bin[group], 0.0)


def _smooth(q: np.ndarray, eps: float = 1e-4) -> np.ndarray:
    """Give empty bins a little mass (taken from the others) so KL stays finite (as onnxruntime)."""
    total = q.sum()
    if total == 0:
        return q
    q = q / total
    zeros = q == 0
    if not zeros.any():
        return q
    q = np.where(zeros, eps, q)
    return q / q.sum()


def _kl(p: np.ndarray, q: np.ndarray) -> float:
    ps, qs = p.sum(), q.sum()
    if ps == 0 or qs == 0:
        return math.inf
    p, q = p / ps, q / qs
    mask = p > 0
    if np.any(q[mask] == 0):
        return math.inf
    return float(np.sum(p[mask] * np.log(p[mask] / q[mask])))


def make_observer(name: str, **options) -> Observer:
    """An observer by its CLI name: minmax, percentile, entropy or mse."""
    classes = {"minmax": Observer, "percentile": PercentileObserver,
               "entropy": EntropyObserver, "mse": MSEObserver}
    if name not in classes:
        raise BadInputError(f"unknown observer {name!r}: choose one of {', '.join(OBSERVERS)}")
    return classes[name](**options)
