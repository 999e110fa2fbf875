"""Fit the latency model on ST's published STM32N6570-DK measurements.

Rows: the 15 model-zoo networks of ../shared/benchmarks/stm32n6/models.csv and
the 8 single-layer networks of single_layer.csv, each with its QDQ ONNX file and
its measured inference time. Free parameters (fitted in log space, so every
one stays positive): the MAC efficiency of the four convolution classes, the
output-element throughput of convolution epochs and of streaming epochs
(pool/element-wise), the input-element throughput of all epochs and of pool
epochs (the pooling unit reading its input), the fixed cost per hardware
epoch, and a speed factor for rows measured with ST Edge AI 2.x (the README:
4.0.0 is 3..10% faster).
Everything else is fixed in cost.toml with its source.

Objective: mean squared log ratio of predicted to measured time (a relative
error, so small and large networks weigh alike), plus the priors of PRIORS
(weight x squared log distance from a sourced value), minimised by Nelder-Mead
from several deterministic starting points. Honesty about over-fitting: the
fit is repeated with every third zoo model (sorted by name) held back and the
error on those rows is reported, and a leave-one-out pass predicts every row
from a fit that never saw it: each zoo model and each single layer from a fit
without that row, each check row from the fit without its network (so not its
4.0.0 twin either).

Check rows (``kind == "check"``, never fitted): networks of models.csv that
published.csv also lists measured with another tool version (``CHECK_ROWS``:
the same architecture, resolution and dataset from the older zoo README).
They test the version term directly: the same network, two tool versions.
The error tables per tool version and per family are in fit_report.py.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .model import Clocks, Coefficients, EpochFeatures, epoch_cost, estimate_features

PARAMS = (  # name, start, lower, upper
    ("mac_efficiency.conv3x3", 0.3, 0.005, 1.0),
    ("mac_efficiency.conv1x1", 0.2, 0.005, 1.0),
    ("mac_efficiency.depthwise", 0.03, 0.001, 1.0),
    ("mac_efficiency.strided", 0.2, 0.005, 1.0),
    ("out_elems_per_cycle.conv", 1.0, 0.05, 16.0),
    ("out_elems_per_cycle.stream", 2.0, 0.05, 32.0),
    ("in_elems_per_cycle", 2.0, 0.05, 64.0),
    ("epoch_overhead_us", 20.0, 0.5, 200.0),
    ("tool_version_factor.2", 1.05, 0.7, 1.5),
    ("pool_in_elems_per_cycle", 1.0, 0.05, 64.0),
)

# Priors, added to the objective as weight * log(value / centre)^2 (a soft pull, not a bound):
# the pooling unit's input rate is set by few rows (the 1x1 single layer's pool epoch and
# EfficientNet-LC's global pools), so it is pulled toward 1 element per cycle, the streaming
# rate of ST's single-layer runs (../shared/design/STM32N6.md, "Published performance").
PRIORS = {"pool_in_elems_per_cycle": (1.0, 0.01)}


# Rows reported in the table but kept out of every fit, with the reason.
EXCLUDED = {
    "ssd_mobilenet_v2_fpnlite_035_416_cocoperson":
        "ST reports 4570 KiB of internal RAM, more than the chip's 4264 KiB of SRAM "
        "(published.csv flags it): the measured run cannot have been the on-chip schedule the row describes",
}


# models.csv name -> (published.csv variant_file, dataset): the same network measured with ST Edge AI 2.0.0
CHECK_ROWS = {
    "mobilenet_v2_035_128_fft_food101": ("mobilenet_v2_0.35_128_fft_int8.tflite", "food-101"),
    "mobilenet_v2_035_128_fft_person": ("mobilenet_v2_0.35_128_fft_int8.tflite", "person"),
    "mobilenet_v1_025_224_fft_food101": ("mobilenet_v1_0.25_224_fft_int8.tflite", "food-101"),
}


@dataclass(frozen=True)
class Row:
    name: str
    kind: str              # "model" (models.csv), "layer" (single_layer.csv) or "check" (published.csv)
    onnx: Path
    measured_ms: float
    tool_version: str
    features: tuple[EpochFeatures, ...] = ()


def read_rows(bench_dir: Path) -> list[Row]:
    rows = []
    for kind, table, folder in (("model", "models.csv", "models"),
                                ("layer", "single_layer.csv", "models_single_layer")):
        with open(bench_dir / table, newline="") as f:
            for rec in csv.DictReader(f):
                rows.append(Row(rec["name"], kind, bench_dir / folder / rec["onnx_file"],
                                float(rec["inference_ms"]), rec["stedgeai_version"]))
    onnx = {r.name: r.onnx for r in rows}
    with open(bench_dir / "published.csv", newline="") as f:
        for rec in csv.DictReader(f):
            for name, key in sorted(CHECK_ROWS.items()):
                if (rec["variant_file"], rec["dataset"]) == key and name in onnx:
                    rows.append(Row(f"{name} @ {rec['stedgeai_version']}", "check", onnx[name],
                                    float(rec["inference_ms"]), rec["stedgeai_version"]))
    order = {"layer": 0, "model": 1, "check": 2}
    return sorted(rows, key=lambda r: (order[r.kind], r.name))


def with_coefficients(base: Coefficients, x: np.ndarray) -> Coefficients:
    """A copy of ``base`` with the fitted parameters set from vector ``x``."""
    values = dict(zip((p[0] for p in PARAMS), x))
    eff = dict(base.mac_efficiency)
    rates = dict(base.out_elems_per_cycle)
    for cls in ("conv3x3", "conv1x1", "depthwise", "strided"):
        eff[cls] = values[f"mac_efficiency.{cls}"]
        rates[cls] = values["out_elems_per_cycle.conv"]
    for cls in ("pool", "eltwise"):
        rates[cls] = values["out_elems_per_cycle.stream"]
    versions = dict(base.tool_version_factor, **{"2": values["tool_version_factor.2"], "4": 1.0})
    return replace(base, mac_efficiency=eff, out_elems_per_cycle=rates,
                   in_elems_per_cycle=values["in_elems_per_cycle"],
                   pool_in_elems_per_cycle=values["pool_in_elems_per_cycle"],
                   epoch_overhead_us=values["epoch_overhead_us"], tool_version_factor=versions)


def predict(rows: list[Row], coeffs: Coefficients, clocks: Clocks) -> np.ndarray:
    """Predicted ms per row through the model itself (estimate_features)."""
    return np.array([estimate_features(list(r.features), coeffs, clocks, "fit", r.tool_version).latency_ms
                     for r in rows])


CLASSES = ("conv3x3", "conv1x1", "depthwise", "strided", "pool", "eltwise")


@dataclass(frozen=True)
class _Arrays:
    """The features of many rows as flat arrays, for a fast vectorised objective."""

    row: np.ndarray        # row index of each NPU epoch
    cls: np.ndarray        # class index into CLASSES
    macs: np.ndarray
    elems: np.ndarray
    ins: np.ndarray
    memory_us: np.ndarray
    splits: np.ndarray
    cpu_us: np.ndarray     # per row: software epochs (do not depend on the fitted parameters)
    version2: np.ndarray   # per row: measured with ST Edge AI 2.x


def _arrays(rows: list[Row], base: Coefficients, clocks: Clocks) -> _Arrays:
    row, cls, macs, elems, ins, mem, splits = [], [], [], [], [], [], []
    cpu = np.zeros(len(rows))
    for i, r in enumerate(rows):
        for f in r.features:
            if f.engine == "npu":
                row.append(i); cls.append(CLASSES.index(f.op_class)); macs.append(f.macs)
                elems.append(f.out_elements); ins.append(f.in_elements); splits.append(f.splits)
                mem.append(f.flash_bytes * base.flash_us_per_kib / 1024 + f.psram_bytes * base.psram_us_per_kib / 1024)
            elif f.engine == "cpu":
                cpu[i] += epoch_cost(f, base, clocks).time_us
    return _Arrays(np.array(row), np.array(cls), np.array(macs, float), np.array(elems, float),
                   np.array(ins, float), np.array(mem), np.array(splits, float), cpu,
                   np.array([r.tool_version.split(".")[0] == "2" for r in rows]))


def predict_fast(a: _Arrays, c: Coefficients, clocks: Clocks) -> np.ndarray:
    """The same numbers as ``predict`` (model.epoch_cost), vectorised; a test keeps them equal."""
    eff = np.array([c.mac_efficiency.get(k, 1.0) for k in CLASSES])[a.cls]
    rate = np.array([c.out_elems_per_cycle[k] for k in CLASSES])[a.cls]
    mac_cycles = np.where(a.macs > 0, a.macs / (c.peak_macs_per_cycle * eff), 0.0)
    in_rate = np.array([c.in_rate(k) for k in CLASSES])[a.cls]
    compute_us = np.maximum(np.maximum(mac_cycles, a.elems / rate), a.ins / in_rate) / clocks.npu_mhz
    overhead_us = a.splits * c.epoch_overhead_us * c.reference_npu_mhz / clocks.npu_mhz
    t = np.maximum(compute_us, a.memory_us) + overhead_us
    total = np.bincount(a.row, weights=t, minlength=len(a.cpu_us)) + a.cpu_us
    factor = np.where(a.version2, c.tool_version_factor.get("2", 1.0), c.tool_version_factor.get("4", 1.0))
    return total * factor / 1000.0


def _objective(rows: list[Row], base: Coefficients, clocks: Clocks):
    lo = np.log([p[2] for p in PARAMS])
    hi = np.log([p[3] for p in PARAMS])
    measured = np.array([r.measured_ms for r in rows])
    arrays = _arrays(rows, base, clocks)
    centre = np.log([PRIORS.get(p[0], (p[1], 0.0))[0] for p in PARAMS])
    weight = np.array([PRIORS.get(p[0], (p[1], 0.0))[1] for p in PARAMS])

    def f(z: np.ndarray) -> float:
        x = np.exp(np.clip(z, lo, hi))
        pred = predict_fast(arrays, with_coefficients(base, x), clocks)
        penalty = float(np.sum((z - np.clip(z, lo, hi)) ** 2))
        prior = float(np.sum(weight * (z - centre) ** 2))
        return float(np.mean(np.log(pred / measured) ** 2)) + penalty + prior
    return f, lo, hi


def nelder_mead(f, x0: np.ndarray, step: float = 0.5, iterations: int = 1500, tol: float = 1e-10):
    """Plain Nelder-Mead (reflection 1, expansion 2, contraction 0.5, shrink 0.5)."""
    n = len(x0)
    simplex = [x0.copy()] + [x0 + step * np.eye(n)[i] for i in range(n)]
    values = [f(x) for x in simplex]
    for _ in range(iterations):
        order = np.argsort(values, kind="stable")
        simplex = [simplex[i] for i in order]
        values = [values[i] for i in order]
        if values[-1] - values[0] < tol:
            break
        centroid = np.mean(simplex[:-1], axis=0)
        reflected = centroid + (centroid - simplex[-1])
        fr = f(reflected)
        if fr < values[0]:
            expanded = centroid + 2.0 * (centroid - simplex[-1])
            fe = f(expanded)
            simplex[-1], values[-1] = (expanded, fe) if fe < fr else (reflected, fr)
        elif fr < values[-2]:
            simplex[-1], values[-1] = reflected, fr
        else:
            contracted = centroid + 0.5 * (simplex[-1] - centroid)
            fc = f(contracted)
            if fc < values[-1]:
                simplex[-1], values[-1] = contracted, fc
            else:
                simplex = [simplex[0]] + [simplex[0] + 0.5 * (x - simplex[0]) for x in simplex[1:]]
                values = [values[0]] + [f(x) for x in simplex[1:]]
    best = int(np.argmin(values))
    return simplex[best], values[best]


def fit(rows: list[Row], base: Coefficients, clocks: Clocks, restarts: int = 3) -> Coefficients:
    """Coefficients minimising the mean squared log error on ``rows``."""
    f, lo, hi = _objective(rows, base, clocks)
    z = np.log([p[1] for p in PARAMS])
    best_z, best_v = z, f(z)
    for attempt in range(restarts):
        z, v = nelder_mead(f, best_z, step=0.7 / (attempt + 1))
        if v < best_v:
            best_z, best_v = z, v
    return with_coefficients(base, np.exp(np.clip(best_z, lo, hi)))


def mape(pred: np.ndarray, measured: np.ndarray) -> float:
    return float(np.mean(np.abs(pred - measured) / measured) * 100.0)


def held_out(rows: list[Row]) -> tuple[list[Row], list[Row]]:
    """Every third zoo model (sorted by name) is held back; single layers always train."""
    models = [r for r in rows if r.kind == "model"]
    test = {r.name for i, r in enumerate(models) if i % 3 == 2}
    return ([r for r in rows if r.name.split(" @ ")[0] not in test],   # a held-back model's check rows too
            [r for r in rows if r.name in test])


@dataclass
class FitReport:
    coefficients: Coefficients
    rows: list[Row]
    predicted_all: np.ndarray     # from the fit on all rows
    predicted_split: np.ndarray   # from the fit on the training split
    predicted_loo: np.ndarray     # every fitted row from a fit without it; a check row: without its network
    test_names: set[str]
    fit_checks: bool = False      # the check rows were fitted too (an experiment, never written)

    def summary(self) -> dict[str, float]:
        meas = np.array([r.measured_ms for r in self.rows])
        used = np.array([r.name not in EXCLUDED and r.kind != "check" for r in self.rows])
        is_model = np.array([r.kind == "model" for r in self.rows]) & used
        is_layer = np.array([r.kind == "layer" for r in self.rows]) & used
        is_test = np.array([r.name in self.test_names for r in self.rows])
        train = used & ~is_test
        return {
            "mape_fit_all_rows": mape(self.predicted_all[used], meas[used]),
            "mape_fit_all_models": mape(self.predicted_all[is_model], meas[is_model]),
            "mape_split_train": mape(self.predicted_split[train], meas[train]),
            "mape_split_heldout": mape(self.predicted_split[is_test], meas[is_test]),
            "mape_leave_one_out_models": mape(self.predicted_loo[is_model], meas[is_model]),
            "mape_leave_one_out_single_layers": mape(self.predicted_loo[is_layer], meas[is_layer]),
        }


def run_fit(rows: list[Row], base: Coefficients, clocks: Clocks, leave_one_out: bool = True,
            fit_checks: bool = False) -> FitReport:
    """The fit on all rows, the held-out split and leave-one-out (the same fit, 3 restarts, each time).

    ``fit_checks`` fits the check rows too (leaving a model out then also
    leaves out its check rows), to show what the same-network pairs do to it.
    """
    usable = [r for r in rows if r.name not in EXCLUDED and (fit_checks or r.kind != "check")]
    coeffs = fit(usable, base, clocks)
    train, test = held_out(usable)
    split = fit(train, base, clocks)
    loo = np.full(len(rows), math.nan)
    if leave_one_out:
        for i, r in enumerate(rows):
            if r.kind == "check" or r.name in EXCLUDED:
                continue
            c = fit([x for x in usable if x.name.split(" @ ")[0] != r.name], base, clocks)
            for j, x in enumerate(rows):   # the row itself and its check rows (the same network)
                if j == i or (x.kind == "check" and x.name.split(" @ ")[0] == r.name):
                    loo[j] = predict([x], c, clocks)[0]
    return FitReport(coeffs, rows, predict(rows, coeffs, clocks), predict(rows, split, clocks),
                     loo, {r.name for r in test}, fit_checks)
