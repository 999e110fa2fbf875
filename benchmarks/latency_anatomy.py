"""What the ST networks' epochs look like, beside the latency model's leave-one-out error.

Usage: python benchmarks/latency_anatomy.py --bench DIR [--no-loo]   (about 10 s of CPU)

For every zoo network and check row of DIR (../shared/benchmarks/stm32n6, as for
`gideon-deploy fit-latency`): the leave-one-out error of the kept model
(gideon_deploy/cost/fit.py), its hardware epochs, the epochs on 1x1 maps (the
squeeze-excite and classifier vectors) and where the model puts the time (with
the fitted coefficients of cost_fit.toml): MAC-bound, bound by the element
rates (output or input elements per cycle), bound by weight streaming from
flash, the fixed cost per epoch, and the Cortex-M55 epochs; then the
depthwise share of the time, the share of convolutions with fewer than 16
output channels and ST's published weight image over our int8 weights+biases.

The second table lists the networks published.csv gives at ST Edge AI 2.0.0
and at 3.0.0/4.0.0 (int8, on chip, same name, resolution and dataset): the
measured gap in ms and as a ratio. It is the evidence that the 2.0.0 term is
not one factor (docs/latency.md, "Why three families stay off").

The third table (docs/latency.md, "Third round"): for every 2.0.0 row (and the
4.0.0 twins of the check rows), the time
the kept model lacks without its 2.x factor (measured minus the prediction at
4.x rates: gap = t - sum of the epochs, factor 1), the same model with the
weight streaming not overlapping compute (compute + flash instead of their max,
the kept coefficients), the gap per hardware epoch,
the Cortex-M55 epochs, and the gap put on the Transposes or on the Muls of two
activations in Cortex-M55 cycles per element (gap x f_cpu / elements). The
fourth: for the check-row networks, ST's published weight flash at 2.0.0 and
at 4.0.0, the difference in bytes per output channel of our Conv layers, and
the time that difference takes to stream from flash (cost.toml's us/KiB).
"""
from __future__ import annotations

import argparse
import csv
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np

from gideon_deploy import pipeline
from gideon_deploy.cost import clocks_of
from gideon_deploy.cost.coeffs import load_coefficients
from gideon_deploy.cost.epochs import group_epochs
from gideon_deploy.cost.fit import CHECK_ROWS, EXCLUDED, run_fit
from gideon_deploy.cost.model import epoch_cost, estimate_features
from gideon_deploy.target import load_target
from latency_variants import published_weight_bytes   # the script beside this one

BOUNDS = ("MACs", "element rate", "flash", "epoch overhead", "Cortex-M55")
# published.csv spells some networks differently per tool version: one name for both
ALIASES = {"DeepLabv3 MobileNetV2 a0.5 s16 ASPPv2": "DeepLabv3 MobileNetV2 0.5 16 ASPPv2",
           "ST YOLOX-nano d033_w025": "ST YOLOX nano 0.33/0.25",
           "ST YOLOX-nano d050_w040": "ST YOLOX nano 0.5/0.4"}
DATASETS = {"person": "cocoperson", "coco_person": "cocoperson"}


def time_by_bound(feature, c, clocks) -> tuple[str, float]:
    """The time of one epoch and the term that bounds it (the terms of model.epoch_cost)."""
    cost = epoch_cost(feature, c, clocks)
    if feature.engine != "npu":
        return ("Cortex-M55" if feature.engine == "cpu" else "free"), cost.time_us
    if cost.bound == "overhead":
        return "epoch overhead", cost.time_us
    if cost.bound == "memory":
        return "flash", cost.time_us
    eff = c.mac_efficiency.get(feature.op_class, 1.0)
    mac = feature.macs / (c.peak_macs_per_cycle * eff) if feature.macs else 0.0
    rate = max(feature.out_elements / c.out_elems_per_cycle[feature.op_class],
               feature.in_elements / c.in_elems_per_cycle)
    return ("MACs" if mac >= rate else "element rate"), cost.time_us


def conv_channels(graph) -> list[int]:
    return [graph.tensors[op.inputs[1]].shape[0] for epoch in group_epochs(graph) for op in epoch.ops[:1]
            if epoch.engine == "npu" and op.kind == "Conv"]


def vector_epochs(graph) -> int:
    """Epochs whose first output is a 1x1 map (N, C, 1, 1) or a vector."""
    n = 0
    for epoch in group_epochs(graph):
        shape = graph.tensors[epoch.ops[0].outputs[0]].shape
        n += epoch.engine == "npu" and int(np.prod(shape[2:], dtype=np.int64)) <= 1
    return n


def anatomy(bench: Path, loo: bool) -> list[list[str]]:
    target = load_target("stm32n6")
    coeffs, clocks = load_coefficients(target), clocks_of(target, "dk-overdrive")
    all_rows = pipeline.benchmark_rows(bench)
    rows = [r for r in all_rows if r.kind != "layer" and r.name not in EXCLUDED]
    report = run_fit(all_rows, pipeline.latency_fit_start(target), clocks, loo)
    loo_of = {r.name: p for r, p in zip(report.rows, report.predicted_loo if loo else report.predicted_all)}
    published = published_weight_bytes(bench)
    out, graphs = [], {}
    for r in rows:
        graph = graphs.setdefault(r.onnx, pipeline.load_int8(r.onnx)[0])
        share: dict[str, float] = defaultdict(float)
        dw = 0.0
        for f in r.features:
            bound, t = time_by_bound(f, coeffs, clocks)
            share[bound] += t
            dw += t if f.op_class == "depthwise" else 0.0
        total = sum(share.values())
        channels = np.array(conv_channels(graph))
        weights = sum(f.weight_bytes for f in r.features)
        image = published.get(r.name)
        out.append([r.name, r.tool_version, f"{r.measured_ms:.2f}",
                    f"{100 * (loo_of[r.name] - r.measured_ms) / r.measured_ms:+.1f}",
                    str(sum(f.splits for f in r.features if f.engine == "npu")), str(vector_epochs(graph))]
                   + [f"{100 * share[b] / total:.0f}" for b in BOUNDS]
                   + [f"{100 * dw / total:.0f}", f"{100 * np.mean(channels < 16):.0f}",
                      f"{image / weights:.2f}" if image else "-"])
    return out


def version_pairs(bench: Path) -> list[list[str]]:
    """(network, resolution, dataset, 2.0.0 ms, later ms, tool, gap ms, ratio) from published.csv."""
    by_key: dict[tuple, dict[str, float]] = defaultdict(dict)
    with open(bench / "published.csv", newline="") as f:
        for rec in csv.DictReader(f):
            fmt, ext = rec["quant_format"], rec["external_ram_kib"] or "0"
            if not fmt.startswith("int8") or "mixed" in fmt or float(ext) > 0 or rec["source_type"] != "st_model_zoo":
                continue
            name = ALIASES.get(rec["model"], rec["model"])
            data = rec["dataset"].lower().replace("-", "").replace("_", "")
            key = (name, rec["input_resolution"], DATASETS.get(rec["dataset"].lower(), data))
            by_key[key].setdefault(rec["stedgeai_version"][:5], float(rec["inference_ms"]))
    out = []
    for (name, res, data), times in sorted(by_key.items()):
        later = next((v for v in ("4.0.0", "3.0.0") if v in times), None)
        if "2.0.0" in times and later:
            old, new = times["2.0.0"], times[later]
            out.append([name, res, data, f"{old:.2f}", f"{new:.2f}", later, f"{old - new:+.2f}", f"{old / new:.2f}"])
    return out


def gap_2x(bench: Path) -> list[list[str]]:
    """Per 2.0.0 row (and check-row twin): the kept model's missing time at 4.x rates and where it could sit (module docstring)."""
    target = load_target("stm32n6")
    coeffs, clocks = load_coefficients(target), clocks_of(target, "dk-overdrive")
    out = []
    for r in pipeline.benchmark_rows(bench):
        if not (r.tool_version.startswith("2.0") or r.name in CHECK_ROWS) or r.name in EXCLUDED:
            continue
        gap = r.measured_ms - estimate_features(list(r.features), coeffs, clocks, "gap", "4").latency_ms
        serial = sum(epoch_cost(replace(f, flash_bytes=0, psram_bytes=0), coeffs, clocks).time_us
                     + (f.flash_bytes * coeffs.flash_us_per_kib + f.psram_bytes * coeffs.psram_us_per_kib) / 1024
                     if f.engine == "npu" else epoch_cost(f, coeffs, clocks).time_us for f in r.features) / 1000
        epochs = sum(f.splits for f in r.features if f.engine == "npu")
        transposed = sum(f.out_elements for f in r.features if f.kind == "Transpose")
        muls = sum(f.in_elements for f in r.features if f.kind == "Mul" and f.in_elements > f.out_elements)
        per = [f"{gap * 1000 * clocks.cpu_mhz / n:.1f}" if n else "-" for n in (transposed, muls)]
        out.append([r.name, r.tool_version, f"{r.measured_ms:.2f}", f"{r.measured_ms - gap:.2f}", f"{gap:+.2f}",
                    f"{r.measured_ms / (r.measured_ms - gap):.2f}", f"{serial:.2f}",
                    f"{100 * (serial - r.measured_ms) / r.measured_ms:+.1f}", str(epochs), f"{1000 * gap / epochs:.1f}",
                    str(sum(f.engine == "cpu" for f in r.features)), str(transposed), per[0], str(muls), per[1]])
    return out


def image_per_channel(bench: Path) -> list[list[str]]:
    """The check-row networks: ST's weight flash at 2.0.0 and 4.0.0 and the difference per output channel."""
    target = load_target("stm32n6")
    flash_us_per_kib = load_coefficients(target).flash_us_per_kib
    later = published_weight_bytes(bench)
    out = []
    with open(bench / "published.csv", newline="") as f:
        for rec in csv.DictReader(f):
            for name, key in sorted(CHECK_ROWS.items()):
                if (rec["variant_file"], rec["dataset"]) != key or not rec["stedgeai_version"].startswith("2.0"):
                    continue
                graph = pipeline.load_int8(bench / "models" / f"{name}.onnx")[0]
                channels = sum(graph.tensors[op.inputs[1]].shape[0] for op in graph.ops if op.kind == "Conv")
                extra = float(rec["weights_flash_kib"]) * 1024 - later[name]
                out.append([name, rec["weights_flash_kib"], f"{later[name] / 1024:.2f}", f"{extra / 1024:.1f}",
                            str(channels), f"{extra / channels:.1f}", f"{extra / 1024 * flash_us_per_kib / 1000:.2f}"])
    return out


def markdown(head: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" if i == 0 else "---:" for i in range(len(head))) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--bench", type=Path, required=True, help="ST's measurements (as for fit-latency)")
    ap.add_argument("--no-loo", dest="loo", action="store_false", help="errors of the fit on all rows (faster)")
    args = ap.parse_args()
    head = ["network", "tool", "measured ms", "LOO error %", "HW epochs", "epochs on 1x1 maps"] + \
        [f"% time {b}" for b in BOUNDS] + ["% time depthwise", "% convs < 16 ch", "ST weights / ours"]
    print(markdown(head, anatomy(args.bench, args.loo)))
    print()
    print(markdown(["network", "input", "dataset", "2.0.0 ms", "later ms", "later tool", "gap ms", "ratio"],
                   version_pairs(args.bench)))
    print()
    print(markdown(["row (2.0.0, and the check rows' 4.0.0 twins)", "tool", "measured ms", "kept model at 4.x ms", "gap ms", "ratio",
                    "streaming not overlapped ms", "its error %", "HW epochs",
                    "gap per HW epoch us", "Cortex-M55 epochs", "Transpose elements", "gap cycles per Transpose element",
                    "Mul (two activations) elements", "gap cycles per Mul element"], gap_2x(args.bench)))
    print()
    print(markdown(["network", "weight flash 2.0.0 KiB", "weight flash 4.0.0 KiB", "difference KiB",
                    "output channels (Conv)", "bytes per channel", "ms to stream"], image_per_channel(args.bench)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
