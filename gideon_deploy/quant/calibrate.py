"""Calibration: run the float graph image by image and feed every activation to an observer.

For each calibration sample the float graph runs once (``frontend.run_float``,
asking for every float activation tensor); each tensor's values update that
tensor's observer (and a running per-channel sum, for bias correction) and
are dropped. For the input of a Softmax the lowest value of its maximum along
the softmax axis (over every position of every sample) is kept too
(``softmax_floor``): quantize.py cuts that tensor's grid below where the
integer softmax gives exactly 0. Memory is one sample's activations plus the
observers' bounded state (two floats, or a histogram of at most 2048 bins).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from ..errors import BadInputError, UnsupportedModelError
from ..ir import Graph
from .data import (IMAGE_SUFFIXES, Preprocess, count_samples, default_preprocess, iter_calibration,
                   list_samples)
from .observers import Observer, make_observer, resolve_observer

FLOAT_DTYPES = ("float32", "float64")


@dataclass
class Calibration:
    """Per-tensor ranges chosen by the observer, beside the exact observed [min, max]."""

    ranges: dict[str, tuple[float, float]]
    observed: dict[str, tuple[float, float]]
    observer: str
    samples: int
    preprocess: str
    seconds: float = 0.0
    inputs: list[dict[str, np.ndarray]] = field(default_factory=list)  # kept for the report
    channel_means: dict[str, np.ndarray] = field(default_factory=dict)  # mean over axis 1 (bias correction)
    softmax_floor: dict[str, float] = field(default_factory=dict)  # min over positions of the max along the axis


def softmax_axes(graph: Graph) -> dict[str, int]:
    """Float tensors read by a Softmax, with the (normalised) softmax axis."""
    out = {}
    for op in graph.ops:
        if op.kind == "Softmax" and op.inputs[0] in graph.tensors:
            rank = len(graph.tensor(op.inputs[0]).shape)
            out[op.inputs[0]] = int(op.attrs.get("axis", -1)) % max(rank, 1)
    return out


def float_activations(graph: Graph) -> list[str]:
    """Names of the non-constant float tensors (graph inputs and op outputs)."""
    return [t.name for t in graph.activations() if t.dtype in FLOAT_DTYPES]


def input_shape(graph: Graph) -> tuple[int, ...]:
    if len(graph.inputs) != 1:
        raise UnsupportedModelError(
            f"calibration from a folder supports one model input; {graph.name!r} has "
            f"{len(graph.inputs)} ({', '.join(graph.inputs)})")
    t = graph.tensor(graph.inputs[0])
    if t.dtype not in ("float32", "float64"):
        raise UnsupportedModelError(
            f"{graph.metadata.get('source', graph.name)}: unsupported input dtype: input {t.name!r} is "
            f"{t.dtype}; gideon-deploy "
            "quantizes models whose input is a float tensor (an image), fed as int8 after quantization")
    return tuple(t.shape)


class Progress:
    """A one-line progress bar on stderr, only when it is a terminal and not quiet."""

    def __init__(self, total: int | None, label: str, quiet: bool = False):
        self.total, self.label, self.done = total, label, 0
        self.enabled = (not quiet) and sys.stderr.isatty()

    def step(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        if self.total:
            filled = int(30 * self.done / self.total)
            bar = "#" * filled + "." * (30 - filled)
            sys.stderr.write(f"\r{self.label} [{bar}] {self.done}/{self.total}")
        else:
            sys.stderr.write(f"\r{self.label} {self.done}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.done:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _default_runner() -> Callable:
    from ..frontend import run_float

    return run_float


def calibrate(graph: Graph, source: str | Path, observer: str = "minmax", samples: int | None = None,
              preprocess: Preprocess | None = None, quiet: bool = False,
              runner: Callable | None = None, keep_inputs: int = 0,
              observer_options: Mapping | None = None) -> Calibration:
    """Observe every float activation of ``graph`` over the calibration data.

    ``runner(graph, inputs, outputs)`` returns a dict of arrays (default
    frontend.run_float). ``keep_inputs`` keeps that many preprocessed inputs
    for the quantization report (they are small: one image each). ``observer``
    "model" is the one the graph's metadata names, else minmax
    (observers.resolve_observer); the Calibration records the resolved name.
    """
    observer = resolve_observer(observer, graph.metadata)
    if samples is not None and samples <= 0:
        raise BadInputError(f"--samples must be positive, got {samples}")
    run = runner or _default_runner()
    shape = input_shape(graph)
    has_images = any(p.suffix.lower() in IMAGE_SUFFIXES for p in list_samples(source))
    pre = preprocess or (default_preprocess(shape) if has_images else None)
    names = float_activations(graph)
    observers: dict[str, Observer] = {n: make_observer(observer, **dict(observer_options or {}))
                                      for n in names}
    progress = Progress(count_samples(source, samples), "calibrating", quiet)
    kept: list[dict[str, np.ndarray]] = []
    sums: dict[str, list] = {}
    axes = {n: a for n, a in softmax_axes(graph).items() if n in observers}
    floors: dict[str, float] = {}
    count = 0
    start = time.perf_counter()
    for x in iter_calibration(source, shape, pre, samples):
        feed = {graph.inputs[0]: x}
        values = run(graph, feed, names)
        for name in names:
            observers[name].update(values[name])
            _add_channel_sum(sums, name, values[name])
        for name, axis in axes.items():
            low = float(np.asarray(values[name]).max(axis=axis).min())
            floors[name] = min(floors.get(name, low), low)
        if len(kept) < keep_inputs:
            kept.append(feed)
        del values
        count += 1
        progress.step()
    progress.close()
    seconds = time.perf_counter() - start
    return Calibration(
        ranges={n: o.range() for n, o in observers.items()},
        observed={n: o.observed() for n, o in observers.items()},
        observer=observer, samples=count,
        preprocess=pre.describe() if pre is not None else "arrays used as given",
        seconds=seconds, inputs=kept,
        channel_means={n: total / max(n_seen, 1) for n, (total, n_seen) in sums.items()},
        softmax_floor=floors)


def _add_channel_sum(sums: dict, name: str, x: np.ndarray) -> None:
    """Running per-channel (axis 1) sum and count of a tensor's values."""
    x = np.asarray(x)
    if x.ndim < 2:
        return
    axes = (0,) + tuple(range(2, x.ndim))
    total = x.sum(axis=axes, dtype=np.float64)
    count = x.size // x.shape[1]
    if name in sums:
        sums[name][0] += total
        sums[name][1] += count
    else:
        sums[name] = [total, count]
