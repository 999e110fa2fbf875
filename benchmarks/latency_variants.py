"""Latency-model variants for the ST Edge AI 2.x rows, scored like `gideon-deploy fit-latency`.

Usage: python benchmarks/latency_variants.py --bench DIR [NAME ...]   (about 1.5 min of CPU)

Each variant changes one term of the model (gideon_deploy/cost/model.py),
refits every coefficient on the usable rows (fit.py's Nelder-Mead in log space,
3 restarts) and predicts every zoo network from a fit without it and every
check row from the fit without its network (leave-one-out). Printed per
variant: the fit's MAPE on all rows, the leave-one-out MAPE over the zoo
networks, the leave-one-out bias of the 2.0.0 zoo networks, of the 4.x zoo
networks and of the check rows, and the leave-one-out errors of the networks
docs/latency.md discusses. The variants (docs/latency.md, "What separates the
ST Edge AI 2.x rows" and "Why three families stay off"):

- factor:         2.x times a fitted factor (the kept model; reproduces fit-latency)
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
from gideon_deploy.cost.fit import CLASSES, EXCLUDED, PARAMS, _arrays, nelder_mead, with_coefficients
from gideon_deploy.target import load_target

PAIR_GAP_MS = 0.534   # published.csv: 2.0.0 minus 4.0.0 on the same MobileNets (0.46..0.60 ms, 7 pairs)
SOFTWARE = ("Transpose", "Reshape", "Squeeze", "Unsqueeze", "Flatten")
EXTRA = {"overhead2": (20.0, 0.5, 200.0), "add2": (0.3, 0.01, 3.0), "program2": (20.0, 1.0, 200.0)}
REPORTED = ("st_efficientnet_lc_v1_128_tfs_food101", "st_fdmobilenet_v1_128_tfs_food101",
            "st_ssd_mobilenet_v1_025_224_cocoperson", "st_yolox_nano_d100_w025_480_stperson")


@dataclass(frozen=True)
class Variant:
    name: str
    factor: bool = True            # 2.x rows times the fitted tool_version_factor.2
    extra: str | None = None       # one more fitted parameter (EXTRA)
    add_ms: float = 0.0            # fixed ms added to every 2.x row
    fit_checks: bool = False
    transform: str | None = None   # how the rows' features change (rows_for)
    stream_starts: tuple[float, ...] = (2.0,)


VARIANTS = (
    Variant("factor"), Variant("overhead", factor=False, extra="overhead2"),
    Variant("add fitted", factor=False, extra="add2"), Variant("add pairs", factor=False, add_ms=PAIR_GAP_MS),
    Variant("software ops", transform="software"), Variant("weight image", transform="weight image"),
    Variant("check rows", fit_checks=True), Variant("no controller", factor=False, extra="program2"),
    Variant("no controller+factor", extra="program2"), Variant("2.0 Mul on M55", transform="mul"),
    Variant("channels 16", transform="channels"), Variant("4 starts", stream_starts=(0.6, 2.0, 8.0, 30.0)),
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


def published_weight_bytes(bench: Path) -> dict[str, float]:
    """ST's published weight-flash size per zoo network of models.csv, in bytes."""
    with open(bench / "models.csv", newline="") as f:
        return {rec["name"]: float(rec["weights_flash_kib"]) * 1024 for rec in csv.DictReader(f)}


def rows_for(rows, transform: str | None, bench: Path):
    if transform is None:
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
        self.params = [p for p in PARAMS if v.factor or p[0] != "tool_version_factor.2"]
        if v.extra:
            self.params.append((v.extra,) + EXTRA[v.extra])
        self.names = [p[0] for p in self.params]
        self.lo, self.hi = np.log([p[2] for p in self.params]), np.log([p[3] for p in self.params])
        self.a = _arrays(rows, base, clocks)
        self.v20 = np.array([r.tool_version.startswith("2.0") for r in rows])

    def values(self, z):
        return dict(zip(self.names, np.exp(np.clip(z, self.lo, self.hi))))

    def predict(self, z) -> np.ndarray:
        a, vals = self.a, self.values(z)
        c = with_coefficients(self.base, np.array([vals.get(p[0], 1.0) for p in PARAMS]))
        eff = np.array([c.mac_efficiency.get(k, 1.0) for k in CLASSES])[a.cls]
        rate = np.array([c.out_elems_per_cycle[k] for k in CLASSES])[a.cls]
        mac = np.where(a.macs > 0, a.macs / (c.peak_macs_per_cycle * eff), 0.0)
        compute = np.maximum(np.maximum(mac, a.elems / rate), a.ins / c.in_elems_per_cycle) / self.clocks.npu_mhz
        per_epoch = np.where(a.version2[a.row], vals.get("overhead2", c.epoch_overhead_us), c.epoch_overhead_us)
        t = np.maximum(compute, a.memory_us) + a.splits * per_epoch
        if "program2" in vals:      # the CPU programs each epoch while the NPU runs the previous one
            t = np.where(self.v20[a.row], np.maximum(t, a.splits * vals["program2"]), t)
        total = (np.bincount(a.row, weights=t, minlength=len(a.cpu_us)) + a.cpu_us) / 1000.0
        factor = vals.get("tool_version_factor.2", 1.0)
        return np.where(a.version2, total * factor + vals.get("add2", 0.0) + self.v.add_ms, total)

    def fit(self, measured: np.ndarray):
        def f(z):
            return float(np.mean(np.log(self.predict(z) / measured) ** 2)) + \
                float(np.sum((z - np.clip(z, self.lo, self.hi)) ** 2))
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


def fit_predict(train, test, base, clocks, v: Variant) -> np.ndarray:
    z = Model(train, base, clocks, v).fit(np.array([r.measured_ms for r in train]))
    return Model(test, base, clocks, v).predict(z)


def score(rows, base, clocks, v: Variant) -> dict:
    usable = [r for r in rows if r.name not in EXCLUDED and (v.fit_checks or r.kind != "check")]
    fitted = fit_predict(usable, usable, base, clocks, v)
    err_all = fitted / np.array([r.measured_ms for r in usable]) - 1
    loo: dict[str, tuple[float, str]] = {}
    for r in usable:
        if r.kind != "model":
            continue
        test = [r] + [x for x in rows if x.kind == "check" and x.name.split(" @ ")[0] == r.name]
        pred = fit_predict([x for x in usable if x.name.split(" @ ")[0] != r.name], test, base, clocks, v)
        for x, p in zip(test, pred):
            loo[x.name] = (p / x.measured_ms - 1, "check" if x.kind == "check" else x.tool_version[0])
    bias = {k: 100 * float(np.mean([e for e, g in loo.values() if g == k])) for k in ("2", "4", "check")}
    models = [e for e, g in loo.values() if g != "check"]
    return {"fit": 100 * float(np.mean(np.abs(err_all))), "loo": 100 * float(np.mean(np.abs(models))),
            "bias": bias, "rows": {n: 100 * loo[n][0] for n in REPORTED if n in loo}}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", type=Path, required=True,
                    help="ST's measurements (a folder like ../shared/benchmarks/stm32n6, as for fit-latency)")
    ap.add_argument("names", nargs="*", help="variants to run (default: all)")
    args = ap.parse_args()
    target = load_target("stm32n6")
    base = pipeline.latency_fit_start(target)
    clocks = clocks_of(target, "dk-overdrive")
    rows = pipeline.benchmark_rows(args.bench)
    chosen = [v for v in VARIANTS if not args.names or v.name in args.names]
    print("| variant | fit, all rows | leave-one-out | bias 2.0.0 | bias 4.x | bias check rows | "
          "EfficientNet-LC | ST FD-MobileNet | ST SSD-MobileNetV1 | YOLOX-nano |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for v in chosen:
        s = score(rows_for(rows, v.transform, args.bench), base, clocks, v)
        cells = [f"{s['fit']:.1f} %", f"{s['loo']:.1f} %"] + [f"{s['bias'][k]:+.1f} %" for k in ("2", "4", "check")]
        cells += [f"{s['rows'].get(n, math.nan):+.1f} %" for n in REPORTED]
        print(f"| {v.name} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
