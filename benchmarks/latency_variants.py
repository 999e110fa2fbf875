"""Latency-model variants for the ST Edge AI 2.x rows, scored like `gideon-deploy fit-latency`.

Usage: python benchmarks/latency_variants.py --bench DIR [--target T] [--families] [NAME ...]
(about 15 s of CPU per variant; --target: a copy of targets/stm32n6 with other
Cortex-M55 cycles, to see how a variant moves with them)

Each variant changes one term of the model (gideon_deploy/cost/model.py),
refits every coefficient on the usable rows (fit.py's Nelder-Mead in log space,
3 restarts) and predicts every zoo network and every single layer from a fit
without it and every check row from the fit without its network
(leave-one-out), and the held-back zoo networks (fit.held_out) from the fit
without them. Printed per variant: the fit's MAPE on all rows, the held-back
MAPE, the leave-one-out MAPE over the zoo networks and over the single
layers, the leave-one-out bias per tool version (zoo networks, check rows,
single layers), the leave-one-out errors of the networks docs/latency.md
discusses, how many families (fit_report.family) are biased by more than
10 % and the worst; --families adds every family's bias and the fitted
values of the fit on all rows. The variants (docs/latency.md, "What separates the
ST Edge AI 2.x rows" and "Why three families stay off"):

- factor:         2.x times a fitted factor, one input rate for all epochs (the kept model until
                  the third round)
- overhead:       2.x with its own fitted fixed cost per hardware epoch, no factor
- add fitted:     2.x plus a fitted constant per inference, no factor
- add pairs:      2.x plus 0.534 ms, the mean gap of published.csv's 7 ImageNet and food-101 MobileNet
                  pairs (0.533 ms with the person pair), no factor
- software ops:   2.x runs Transpose and the reshapes as Cortex-M55 epochs, and a factor
- weight image:   2.x streams ST's published weight-flash size (scaled per epoch), and a factor
- check rows:     the factor, with the check rows fitted too
- no controller:  every 2.0.0 epoch lasts at least a fitted CPU programming time (ST: 10..60 us
                  per hardware epoch without the epoch controller), no factor
- no controller+factor: the same and a factor
- 2.0 Mul on M55: 2.0.0 runs a Mul of two activations (squeeze-excite) as a Cortex-M55 epoch, and a factor
- channels 16:    MACs of every convolution with its channels rounded up to 16, and a factor
- 4 starts:       the kept model, Nelder-Mead from 4 starting output rates of the streaming
                  epochs (0.6, 2, 8, 30 per cycle), the best kept

Second round (docs/latency.md, "Version and op terms instead of one factor"):
every variant below fits the check rows too, with a ridge of 0.01 x the squared log
distance of each new term from its start (EXTRA), and names its terms:
overhead2 (per hardware epoch at 2.x, on top of the shared one), add2 / add4 (ms
per inference at 2.x / at 4.x), row_us (us per output row of every hardware
epoch: the line setup, STM32N6.md's line buffer), row2_us (the same, extra at
2.x), cpu_over / cpu_over2 (us per Cortex-M55 epoch, at all versions / extra at
2.x: 2.0.0's CPU-driven runtime) and cpu_scale (times cost.toml's Cortex-M55 cycles).
"v: ..." have no factor; "factor+..." keep the 2.x factor and add the terms;
"factor+cpu, checks not fitted" and "factor+cpu scale" leave the check rows out;
"factor+rows+cpu, ridge 0.001" and "..., no ridge" weaken the ridge.

Third round (docs/latency.md, "Third round"), the "tall..." variants and the 2.0.0 software ones:
- tall:     a kernel taller than 3 rows is ceil(kh/3) hardware epochs at 2.x, each streaming
            the whole output (single_layer.csv: the 7x7 layer at 2.2.0 ran 3 epochs of
            0.149..0.169 ms for 131072 outputs each), one epoch at 4.x (the 5x5 layer at
            4.0.0: 1 epoch, 0.161 ms); the 2.x factor as in the kept model
- "factor 2.0", "2.0 ...": the version terms apply to the 2.0.x rows only (the 2.2.0 layer's
            per-epoch times are 4.0.0's output rate)
- inference: add2, a fitted fixed cost per inference at 2.0.0 (the MobileNet pairs: +0.46..0.60 ms)
- image:    a 2.0.0 row streams ST's published weight image of its row (models.csv, and
            published.csv for the check rows), the bytes above our int8 weights+biases shared
            over the convolution epochs by output channel (27..30 bytes per output channel in the
            MobileNet pairs)
- controller: program2 as in "no controller"
- software: 2.0.0 runs every Transpose (the SSD heads' NHWC reshapes) and every Mul of two
            activations (squeeze-excite) on the Cortex-M55 at sw2 fitted cycles per element
- serial:   at 2.x an epoch costs compute + flash streaming (no overlap), not their max
- pool input: pool epochs read their input at pool_in elements per cycle (fitted, ridge 0.01
            toward 1 per cycle; "0.95": fixed at the 1x1 layer's measured pool epoch, 131072
            inputs in 0.138 ms); "factor+pool input" is the kept model (reproduces fit-latency)
- runtime:  add4s, a fitted fixed cost per inference at every version (ST's note on the
            depthwise layer: 54 % of its 31 us is fixed software control)
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gideon_deploy import pipeline
from gideon_deploy.cost import clocks_of
from gideon_deploy.cost.epochs import group_epochs
from gideon_deploy.cost.fit import CHECK_ROWS, CLASSES, EXCLUDED, PARAMS, _arrays, held_out, nelder_mead, with_coefficients
from gideon_deploy.cost.fit_report import family
from gideon_deploy.target import load_target

PAIR_GAP_MS = 0.534   # published.csv: 2.0.0 minus 4.0.0 on the same MobileNets (0.46..0.60 ms, 7 pairs)
SOFTWARE = ("Transpose", "Reshape", "Squeeze", "Unsqueeze", "Flatten")
EXTRA = {"overhead2": (20.0, 0.5, 200.0), "add2": (0.3, 0.01, 3.0), "program2": (20.0, 1.0, 200.0),
         # the second round's terms (docs/latency.md, "Version terms instead of a factor")
         "add4": (0.02, 0.001, 3.0),       # ms per inference at 4.x (runtime start, cache maintenance)
         "row_us": (0.1, 0.001, 5.0),      # us per output row of every hardware epoch (line setup)
         "row2_us": (0.1, 0.001, 5.0),     # us per output row at 2.x on top of row_us
         "cpu_over": (5.0, 0.5, 200.0),    # us per Cortex-M55 epoch (cost.toml's 5 us fitted instead)
         "cpu_over2": (20.0, 0.5, 400.0),  # us per Cortex-M55 epoch at 2.x
         "cpu_scale": (1.0, 0.2, 5.0),     # times the Cortex-M55 cycles of cost.toml
         "sw2": (20.0, 1.0, 400.0),
         "pool_in": (1.0, 0.05, 64.0),     # input elements per cycle of a pool epoch that reads its input
         "add4s": (0.017, 0.001, 0.2)}     # ms per inference at every version (ST's note: 54 % of 31 us)        # Cortex-M55 cycles per element of 2.0.0's software layout/broadcast ops     # times the Cortex-M55 cycles of cost.toml
REPORTED = ("st_efficientnet_lc_v1_128_tfs_food101", "st_fdmobilenet_v1_128_tfs_food101",
            "st_ssd_mobilenet_v1_025_224_cocoperson", "st_yolox_nano_d100_w025_480_stperson")


@dataclass(frozen=True)
class Variant:
    name: str
    factor: bool = True            # 2.x rows times the fitted tool_version_factor.2
    extra: str | None = None       # one more fitted parameter (EXTRA)
    extras: tuple[str, ...] = ()   # more fitted parameters (EXTRA)
    ridge: float = 0.0             # weight of sum((log p - log start)^2) over the extras
    add_ms: float = 0.0            # fixed ms added to every 2.x row
    fit_checks: bool = False
    transform: str | None = None   # how the rows' features change (rows_for)
    stream_starts: tuple[float, ...] = (2.0,)
    version_prefix: str = "2"      # the rows the 2.x terms apply to ("2.0": ST Edge AI 2.0.x only)
    serial: bool = False           # at 2.x weight streaming does not overlap compute: compute + memory
    pool_in: float | None = None   # a fixed input rate of pool epochs (elements per cycle), not fitted


VARIANTS = (
    Variant("factor"), Variant("overhead", factor=False, extra="overhead2"),
    Variant("add fitted", factor=False, extra="add2"), Variant("add pairs", factor=False, add_ms=PAIR_GAP_MS),
    Variant("software ops", transform="software"), Variant("weight image", transform="weight image"),
    Variant("check rows", fit_checks=True), Variant("no controller", factor=False, extra="program2"),
    Variant("no controller+factor", extra="program2"), Variant("2.0 Mul on M55", transform="mul"),
    Variant("channels 16", transform="channels"), Variant("4 starts", stream_starts=(0.6, 2.0, 8.0, 30.0)),
    # second round: version and op terms instead of the factor, the check rows fitted, ridge on the new terms
    Variant("v: epoch+inference", factor=False, fit_checks=True, extras=("overhead2", "add2", "add4"), ridge=0.01),
    Variant("v: +rows", factor=False, fit_checks=True, extras=("overhead2", "add2", "add4", "row_us"), ridge=0.01),
    Variant("v: +rows2", factor=False, fit_checks=True,
            extras=("overhead2", "add2", "add4", "row_us", "row2_us"), ridge=0.01),
    Variant("v: +rows+cpu", factor=False, fit_checks=True,
            extras=("overhead2", "add2", "add4", "row_us", "cpu_over", "cpu_over2"), ridge=0.01),
    Variant("v: +rows+cpu scale", factor=False, fit_checks=True,
            extras=("overhead2", "add2", "add4", "row_us", "cpu_over", "cpu_over2", "cpu_scale"), ridge=0.01),
    Variant("v: controller+rows", factor=False, fit_checks=True,
            extras=("program2", "add2", "add4", "row_us"), ridge=0.01),
    Variant("factor+rows", fit_checks=True, extras=("row_us",), ridge=0.01),
    Variant("factor+inference", fit_checks=True, extras=("add2", "add4"), ridge=0.01),
    Variant("factor+epoch+inference", fit_checks=True, extras=("overhead2", "add2", "add4"), ridge=0.01),
    Variant("factor+cpu", fit_checks=True, extras=("cpu_over", "cpu_over2", "cpu_scale"), ridge=0.01),
    Variant("factor+inference+cpu", fit_checks=True, extras=("add2", "add4", "cpu_over", "cpu_over2", "cpu_scale"),
            ridge=0.01),
    Variant("factor+cpu, checks not fitted", extras=("cpu_over", "cpu_over2", "cpu_scale"), ridge=0.01),
    Variant("factor+cpu scale", extras=("cpu_scale",), ridge=0.01),
    Variant("factor+rows+cpu", fit_checks=True, extras=("row_us", "cpu_over", "cpu_over2", "cpu_scale"), ridge=0.01),
    Variant("factor+rows+cpu, ridge 0.001", fit_checks=True, extras=("row_us", "cpu_over", "cpu_over2", "cpu_scale"),
            ridge=0.001),
    Variant("factor+rows+cpu, no ridge", fit_checks=True, extras=("row_us", "cpu_over", "cpu_over2", "cpu_scale")),
    Variant("factor+all", fit_checks=True,
            extras=("overhead2", "add2", "add4", "row_us", "cpu_over", "cpu_over2", "cpu_scale"), ridge=0.01),
    # third round (docs/latency.md, "Third round"): tall kernels per tool version, the 2.x terms on 2.0.x only,
    # the additive 2.0.0 offset the same-network pairs show, and 2.0.0's published weight image streamed
    Variant("tall", transform="tall"),
    Variant("tall, factor 2.0", transform="tall", version_prefix="2.0"),
    Variant("tall, 2.0 inference", factor=False, fit_checks=True, transform="tall", version_prefix="2.0",
            extras=("add2",), ridge=0.01),
    Variant("tall, 2.0 image+inference", factor=False, fit_checks=True, transform="tall+image2",
            version_prefix="2.0", extras=("add2",), ridge=0.01),
    Variant("tall, factor 2.0+inference", fit_checks=True, transform="tall", version_prefix="2.0",
            extras=("add2",), ridge=0.01),
    Variant("tall, factor 2.0+image", transform="tall+image2", version_prefix="2.0"),
    Variant("tall, factor 2.0+image+inference", fit_checks=True, transform="tall+image2", version_prefix="2.0",
            extras=("add2",), ridge=0.01),
    Variant("tall, 2.0 software+inference", factor=False, fit_checks=True, transform="tall+sw2",
            version_prefix="2.0", extras=("add2", "sw2"), ridge=0.01),
    Variant("tall, factor 2.0+software+inference", fit_checks=True, transform="tall+sw2",
            version_prefix="2.0", extras=("add2", "sw2"), ridge=0.01),
    Variant("2.0 software+inference", factor=False, fit_checks=True, transform="sw2",
            version_prefix="2.0", extras=("add2", "sw2"), ridge=0.01),
    Variant("factor 2.0+software", transform="sw2", version_prefix="2.0", extras=("sw2",), ridge=0.01),
    Variant("serial", serial=True),
    Variant("tall, serial 2.0", transform="tall", version_prefix="2.0", serial=True),
    Variant("tall, serial 2.0, checks fitted", transform="tall", version_prefix="2.0", serial=True, fit_checks=True),
    Variant("tall, serial 2.0, no factor", factor=False, transform="tall", version_prefix="2.0", serial=True),
    Variant("tall, serial 2.0+image", transform="tall+image2", version_prefix="2.0", serial=True),
    Variant("factor+pool input", extras=("pool_in",), ridge=0.01),
    Variant("factor+pool input, no ridge", extras=("pool_in",)),
    Variant("tall, factor 2.0+pool input", transform="tall", version_prefix="2.0", extras=("pool_in",)),
    Variant("serial+pool input", serial=True, extras=("pool_in",)),
    Variant("factor+pool input, check rows fitted", fit_checks=True, extras=("pool_in",)),
    Variant("factor+pool input 0.95", pool_in=0.95),
    Variant("factor+pool input, 4 starts", extras=("pool_in",), ridge=0.01, stream_starts=(0.6, 2.0, 8.0, 30.0)),
    Variant("factor+runtime", extras=("add4s",), ridge=0.01),
    Variant("factor+pool input+runtime", extras=("pool_in", "add4s"), ridge=0.01),
    Variant("tall, factor 2.0+pool input+runtime", transform="tall", version_prefix="2.0",
            extras=("pool_in", "add4s"), ridge=0.01),
    Variant("tall, 2.0 image+inference+controller", factor=False, fit_checks=True, transform="tall+image2",
            version_prefix="2.0", extras=("add2", "program2"), ridge=0.01),
)


def _up(x: int, g: int) -> int:
    return -(-x // g) * g


def _channel_padded(row, graph, granule: int = 16):
    """The row with every convolution's MACs counted on channels rounded up to ``granule``."""
    feats = []
    for epoch, f in zip(group_epochs(graph), row.features):
        op = epoch.ops[0]
        if epoch.engine == "npu" and op.kind == "Conv":
            cout, cin = graph.tensors[op.inputs[1]].shape[:2]
            grow = _up(cout, granule) / cout * (1.0 if int(op.attrs.get("group", 1)) > 1 else _up(cin, granule) / cin)
            f = replace(f, macs=int(round(f.macs * grow)))
        feats.append(f)
    return replace(row, features=tuple(feats))


OUT_ROWS: dict[Path, list[int]] = {}   # per model file: output rows (H) of each epoch (out_rows)


def out_rows(graph) -> list[int]:
    """Per epoch, the rows of its largest output (NCHW: H; a vector: 1): the lines the NPU streams."""
    heights = []
    for epoch in group_epochs(graph):
        shapes = [graph.tensors[o].shape for op in epoch.ops for o in op.outputs]
        big = max(shapes, key=lambda s: int(np.prod(s)) if len(s) else 1)
        heights.append(int(big[2]) if len(big) == 4 else 1)
    return heights


def _cpu_cycles(f, base) -> float:
    """The Cortex-M55 cycles of a software epoch (model.epoch_cost without its fixed cost)."""
    if f.engine != "cpu":
        return 0.0
    per = base.cpu_cycles_per_element.get(f.kind, base.cpu_cycles_per_element["default"])
    return per * max(f.out_elements, f.in_elements)


def published_weight_bytes(bench: Path) -> dict[str, float]:
    """ST's published weight-flash size per zoo network of models.csv, in bytes."""
    with open(bench / "models.csv", newline="") as f:
        return {rec["name"]: float(rec["weights_flash_kib"]) * 1024 for rec in csv.DictReader(f)}


def published_image_2(bench: Path) -> dict[str, float]:
    """ST's weight-flash figure (bytes) of every 2.0.0 row: models.csv's 2.0.0 networks and the check rows."""
    out = {name: b for name, b in published_weight_bytes(bench).items()}
    with open(bench / "published.csv", newline="") as f:
        for rec in csv.DictReader(f):
            for name, key in CHECK_ROWS.items():
                if (rec["variant_file"], rec["dataset"]) == key and rec["stedgeai_version"].startswith("2.0"):
                    out[f"{name} @ {rec['stedgeai_version']}"] = float(rec["weights_flash_kib"]) * 1024
    return out


def _tall(row, graph):
    """Kernels taller than 3 rows: ceil(kh/3) epochs at 2.x, each streaming the whole output
    (single_layer.csv, 7x7 at 2.2.0: 3 epochs of 0.149..0.169 ms for 131072 outputs each);
    one epoch at 4.x (the 5x5 layer at 4.0.0: 1 epoch, 0.161 ms, the time of a 3x3)."""
    v2 = row.tool_version.startswith("2")
    feats = [(replace(f, out_elements=f.out_elements * f.splits) if v2 else replace(f, splits=1))
             if f.engine == "npu" and f.splits > 1 else f for f in row.features]
    return replace(row, features=tuple(feats))


def _image2(row, graph, image: float):
    """A 2.0.0 row streams ST's published weight image: the bytes above our int8 weights+biases
    shared over the convolution epochs by output channel (per-channel data: the MobileNet pairs
    differ by 27..30 bytes per output channel between 2.0.0 and 4.0.0)."""
    ours = sum(f.flash_bytes for f in row.features)
    couts = [graph.tensors[e.ops[0].inputs[1]].shape[0] if e.engine == "npu" and e.ops[0].kind in ("Conv", "Gemm")
             else 0 for e in group_epochs(graph)]
    extra, total = max(0.0, image - ours), sum(couts)
    feats = [replace(f, flash_bytes=int(round(f.flash_bytes + extra * c / total))) if c else f
             for f, c in zip(row.features, couts)]
    return replace(row, features=tuple(feats))


def _software2(row):
    """2.0.0 runs the layout changes (Transpose: the NHWC box/score reshapes of the SSD heads) and the
    broadcast Mul of two activations (squeeze-excite) as Cortex-M55 epochs, at the fitted cycles sw2."""
    feats = [replace(f, engine="cpu", op_class="cpu", kind="SW2")
             if f.engine == "npu" and (f.kind == "Transpose" or (f.kind == "Mul" and f.in_elements > f.out_elements))
             else f for f in row.features]
    return replace(row, features=tuple(feats))


def rows_for(rows, transform: str | None, bench: Path):
    if transform is None:
        return rows
    if "+" in transform or transform in ("tall", "image2", "sw2"):
        graphs, image = {}, published_image_2(bench)
        for part in transform.split("+"):
            out = []
            for r in rows:
                g = graphs.setdefault(r.onnx, pipeline.load_int8(r.onnx)[0]) if part in ("tall", "image2") else None
                if part == "tall":
                    r = _tall(r, g)
                elif part == "image2" and r.tool_version.startswith("2.0") and r.name in image:
                    r = _image2(r, g, image[r.name])
                elif part == "sw2" and r.tool_version.startswith("2.0"):
                    r = _software2(r)
                out.append(r)
            rows = rows_for(out, None if part in ("tall", "image2", "sw2") else part, bench)
        return rows
    published = published_weight_bytes(bench)
    out, graphs = [], {}
    for r in rows:
        if transform == "channels":
            out.append(_channel_padded(r, graphs.setdefault(r.onnx, pipeline.load_int8(r.onnx)[0])))
            continue
        if not r.tool_version.startswith("2"):
            out.append(r)
            continue
        feats = list(r.features)
        if transform == "software":
            feats = [replace(f, engine="cpu", op_class="cpu") if f.kind in SOFTWARE else f for f in feats]
        elif transform == "mul" and r.tool_version.startswith("2.0"):
            feats = [replace(f, engine="cpu", op_class="cpu") if f.kind == "Mul" and f.engine == "npu" else f
                     for f in feats]
        elif transform == "weight image":
            ours = sum(f.flash_bytes for f in feats)
            if r.name in published and ours:
                k = published[r.name] / ours
                feats = [replace(f, flash_bytes=int(f.flash_bytes * k)) for f in feats]
        out.append(replace(r, features=tuple(feats)))
    return out


class Model:
    """The vectorised model of fit.predict_fast, with the variant's term; parameters in log space."""

    def __init__(self, rows, base, clocks, v: Variant):
        self.v, self.base, self.clocks = v, base, clocks
        # the pool input rate is the variants' "pool_in" term (the kept model's since the third round)
        self.params = [p for p in PARAMS if (v.factor or p[0] != "tool_version_factor.2")
                       and p[0] != "pool_in_elems_per_cycle"]
        for name in ((v.extra,) if v.extra else ()) + v.extras:
            self.params.append((name,) + EXTRA[name])
        self.names = [p[0] for p in self.params]
        self.lo, self.hi = np.log([p[2] for p in self.params]), np.log([p[3] for p in self.params])
        self.a = _arrays(rows, base, clocks)
        self.v20 = np.array([r.tool_version.startswith("2.0") for r in rows])
        self.a = replace(self.a, version2=np.array([r.tool_version.startswith(v.version_prefix) for r in rows]))
        self.rows_out = np.array([h for r in rows for f, h in zip(r.features, OUT_ROWS[r.onnx])
                                  if f.engine == "npu"], float)
        self.cpu_cycles_us = np.array([sum(_cpu_cycles(f, base) for f in r.features) for r in rows]) / clocks.cpu_mhz
        self.cpu_epochs = np.array([sum(f.engine == "cpu" for f in r.features) for r in rows], float)
        self.sw2_elems = np.array([sum(max(f.out_elements, f.in_elements) for f in r.features if f.kind == "SW2")
                                   for r in rows], float)
        self.z0 = np.log([p[1] for p in self.params])
        self.ridged = np.array([p[0] in v.extras for p in self.params])

    def values(self, z):
        return dict(zip(self.names, np.exp(np.clip(z, self.lo, self.hi))))

    def predict(self, z) -> np.ndarray:
        a, vals = self.a, self.values(z)
        c = with_coefficients(self.base, np.array([vals.get(p[0], 1.0) for p in PARAMS]))
        eff = np.array([c.mac_efficiency.get(k, 1.0) for k in CLASSES])[a.cls]
        rate = np.array([c.out_elems_per_cycle[k] for k in CLASSES])[a.cls]
        mac = np.where(a.macs > 0, a.macs / (c.peak_macs_per_cycle * eff), 0.0)
        in_rate = np.where(a.cls == CLASSES.index("pool"), vals.get("pool_in", self.v.pool_in or c.in_elems_per_cycle), c.in_elems_per_cycle)
        compute = np.maximum(np.maximum(mac, a.elems / rate), a.ins / in_rate) / self.clocks.npu_mhz
        per_epoch = np.where(a.version2[a.row], vals.get("overhead2", c.epoch_overhead_us), c.epoch_overhead_us)
        overlap = np.maximum(compute, a.memory_us)
        if self.v.serial:
            overlap = np.where(a.version2[a.row], compute + a.memory_us, overlap)
        t = overlap + a.splits * per_epoch
        if "program2" in vals:      # the CPU programs each epoch while the NPU runs the previous one
            t = np.where(self.v20[a.row], np.maximum(t, a.splits * vals["program2"]), t)
        v2 = a.version2[a.row]
        t = t + a.splits * self.rows_out * (vals.get("row_us", 0.0) + np.where(v2, vals.get("row2_us", 0.0), 0.0))
        cpu = a.cpu_us
        if "cpu_over" in vals or "cpu_scale" in vals or "cpu_over2" in vals:
            over = np.where(a.version2, vals.get("cpu_over2", 0.0), 0.0) + vals.get("cpu_over", self.base.cpu_epoch_overhead_us)
            cpu = self.cpu_cycles_us * vals.get("cpu_scale", 1.0) + self.cpu_epochs * over
        if "sw2" in vals:           # on top of the default cycles the SW2 epochs already cost in cpu
            cpu = cpu + self.sw2_elems * (vals["sw2"] - self.base.cpu_cycles_per_element["default"]) / self.clocks.cpu_mhz
        total = (np.bincount(a.row, weights=t, minlength=len(a.cpu_us)) + cpu) / 1000.0
        factor = vals.get("tool_version_factor.2", 1.0)
        return np.where(a.version2, total * factor + vals.get("add2", 0.0) + self.v.add_ms,
                        total + vals.get("add4", 0.0)) + vals.get("add4s", 0.0)

    def fit(self, measured: np.ndarray):
        def f(z):
            return float(np.mean(np.log(self.predict(z) / measured) ** 2)) + \
                float(np.sum((z - np.clip(z, self.lo, self.hi)) ** 2)) + \
                self.v.ridge * float(np.sum(((z - self.z0) * self.ridged) ** 2))
        best = None
        for s in self.v.stream_starts:
            z = np.log([s if p[0] == "out_elems_per_cycle.stream" else p[1] for p in self.params])
            cur = (z, f(z))
            for attempt in range(3):
                z, val = nelder_mead(f, cur[0], step=0.7 / (attempt + 1))
                if val < cur[1]:
                    cur = (z, val)
            best = cur if best is None or cur[1] < best[1] else best
        return best[0]


def fit_predict(train, test, base, clocks, v: Variant, fitted: dict | None = None) -> np.ndarray:
    model = Model(train, base, clocks, v)
    z = model.fit(np.array([r.measured_ms for r in train]))
    if fitted is not None:
        fitted.update(model.values(z))
    return Model(test, base, clocks, v).predict(z)


def score(rows, base, clocks, v: Variant) -> dict:
    usable = [r for r in rows if r.name not in EXCLUDED and (v.fit_checks or r.kind != "check")]
    values: dict[str, float] = {}
    fitted = fit_predict(usable, usable, base, clocks, v, values)
    err_all = fitted / np.array([r.measured_ms for r in usable]) - 1
    train, test_split = held_out(usable)
    split = fit_predict(train, test_split, base, clocks, v) / np.array([r.measured_ms for r in test_split]) - 1
    loo: dict[str, tuple[float, str]] = {}
    fams: dict[str, list[float]] = {}
    for r in usable:
        if r.kind not in ("model", "layer"):
            continue
        test = [r] + [x for x in rows if x.kind == "check" and x.name.split(" @ ")[0] == r.name]
        pred = fit_predict([x for x in usable if x.name.split(" @ ")[0] != r.name], test, base, clocks, v)
        for x, p in zip(test, pred):
            group = "check" if x.kind == "check" else ("L" if x.kind == "layer" else "") + x.tool_version[:3]
            loo[x.name] = (p / x.measured_ms - 1, group)
            fams.setdefault(family(x) + (" (check)" if x.kind == "check" else ""), []).append(p / x.measured_ms - 1)
    groups = ("2.0", "4.0", "check", "L4.0", "L2.2")
    bias = {k: 100 * float(np.mean([e for e, g in loo.values() if g == k])) for k in groups}
    models = [e for e, g in loo.values() if g in ("2.0", "4.0")]
    layers = [e for e, g in loo.values() if g.startswith("L")]
    fam_bias = {k: 100 * float(np.mean(e)) for k, e in fams.items()}
    worst = max(fam_bias, key=lambda k: abs(fam_bias[k]))
    return {"fit": 100 * float(np.mean(np.abs(err_all))), "loo": 100 * float(np.mean(np.abs(models))),
            "split": 100 * float(np.mean(np.abs(split))), "loo_layers": 100 * float(np.mean(np.abs(layers))),
            "bias": bias, "rows": {n: 100 * loo[n][0] for n in REPORTED if n in loo},
            "families": fam_bias, "values": values, "over10": sum(abs(b) > 10 for b in fam_bias.values()),
            "worst": f"{worst} {fam_bias[worst]:+.1f} %"}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", type=Path, required=True,
                    help="ST's measurements (a folder like ../shared/benchmarks/stm32n6, as for fit-latency)")
    ap.add_argument("names", nargs="*", help="variants to run (default: all)")
    ap.add_argument("--target", default="stm32n6",
                    help="target name or target.toml (a copy with other Cortex-M55 cycles: the sensitivity)")
    ap.add_argument("--families", action="store_true", help="print every family's leave-one-out bias too")
    args = ap.parse_args()
    target = load_target(args.target)
    base = pipeline.latency_fit_start(target)
    clocks = clocks_of(target, "dk-overdrive")
    rows = pipeline.benchmark_rows(args.bench)
    for r in rows:
        if r.onnx not in OUT_ROWS:
            OUT_ROWS[r.onnx] = out_rows(pipeline.load_int8(r.onnx)[0])
    chosen = [v for v in VARIANTS if not args.names or v.name in args.names]
    print("| variant | fit, all rows | held-back zoo | LOO zoo | LOO layers | bias 2.0.0 | bias 4.0.0 | "
          "bias check rows | bias layers 4.0.0 | bias layer 2.2.0 | EfficientNet-LC | ST FD-MobileNet | "
          "ST SSD-MobileNetV1 | YOLOX-nano | families > 10 % | worst family |")
    print("|---|" + "---:|" * 15 + "---|")
    for v in chosen:
        s = score(rows_for(rows, v.transform, args.bench), base, clocks, v)
        cells = [f"{s[k]:.1f} %" for k in ("fit", "split", "loo", "loo_layers")]
        cells += [f"{s['bias'][k]:+.1f} %" for k in ("2.0", "4.0", "check", "L4.0", "L2.2")]
        cells += [f"{s['rows'].get(n, math.nan):+.1f} %" for n in REPORTED] + [str(s["over10"]), s["worst"]]
        print(f"| {v.name} | " + " | ".join(cells) + " |", flush=True)
        if args.families:
            print("  " + "; ".join(f"{k} {b:+.1f}" for k, b in sorted(s["families"].items())), flush=True)
            print("  fit on all rows: " + ", ".join(f"{k} {x:.4g}" for k, x in s["values"].items()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
