"""Plan the 15 ST model-zoo networks and compare our activation peak with ST's internal RAM.

Usage: python benchmarks/plan_st_models.py [--json FILE] [--markdown] [NAME ...]

For each model (QDQ ONNX from ../shared/benchmarks/stm32n6/models.csv): the
activation peak (KiB = 1024 B, summed over pools) of the untiled plan
(``--tile off``), of the default plan (``--tile auto``, no budget: untiled,
the Pads folded, in-place ops, the stem streamed when that lowers the peak)
and of ``--tile on``; ST's published internal RAM; the latency model's
estimate of the untiled and the default plan; the default plan's CPU seconds.

``--savings`` prints a second table: what each memory saving of the default
plan takes off, one added at a time. Each column is the lower bound (peak of
the sum of live buffers, the order chosen by the planner) of the untiled
schedule: with the Pads kept (``import_qdq(fold_pads=False)``) and no buffer
shared but views; the Pads folded; concat inputs written in place (where
that lowers the peak); element-wise ops written over a dying input; then the
default plan's peak (the stem streamed where that lowers it).
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time

from gideon_deploy.cost import estimate
from gideon_deploy.frontend.onnx_import import load_model
from gideon_deploy.paths import shared_dir
from gideon_deploy.pipeline import load_int8
from gideon_deploy.plan.planner import plan_graph
from gideon_deploy.plan.schedule import Schedule
from gideon_deploy.quant import import_qdq
from gideon_deploy.target import load_target

SAVINGS_HEAD = ["model", "ST KiB", "Pads kept, no sharing", "+ Pad fold", "+ in-place concat", "+ in-place element-wise",
                "+ stem streamed (default)"]

HEAD = ["model", "ST KiB", "off KiB", "default KiB", "on KiB", "default/ST", "default plan", "off ms", "default ms",
        "plan CPU s", "io kept KiB"]


def measure(row, bench, target) -> dict:
    qgraph, _ = load_int8(bench / "models" / row["onnx_file"])
    off = plan_graph(qgraph, target, tile="off")
    t0 = time.process_time()
    default = plan_graph(qgraph, target, tile="auto")
    seconds = time.process_time() - t0
    on = plan_graph(qgraph, target, tile="on")
    kept = plan_graph(qgraph, target, tile="auto", share_io=False)
    st = float(row["internal_ram_kib"])
    return {"name": row["name"], "st_internal_ram_kib": st, "untiled_kib": off.activations_peak_bytes / 1024,
            "default_kib": default.activations_peak_bytes / 1024, "tiled_kib": on.activations_peak_bytes / 1024,
            "default_mode": default.kind, "untiled_ms": estimate(qgraph, off, target).latency_ms,
            "default_ms": estimate(qgraph, default, target).latency_ms, "plan_cpu_seconds": seconds,
            "io_kept_kib": kept.activations_peak_bytes / 1024, "ops": len(qgraph.ops)}


def savings(row, bench, target, default_kib: float) -> list[float]:
    """KiB after each saving (module docstring)."""
    path = bench / "models" / row["onnx_file"]
    align = target.activation_pools()[0].alignment
    kept, folded = import_qdq(load_model(path), fold_pads=False), load_int8(path)[0]
    peaks = [Schedule(kept, (), align, None, inplace=False, elementwise=False).peak,
             Schedule(folded, (), align, None, inplace=False, elementwise=False).peak]
    concat = min(peaks[-1], Schedule(folded, (), align, None, inplace=True, elementwise=False).peak)
    both = min(Schedule(folded, (), align, None, inplace=i).peak for i in (True, False))
    return [p / 1024 for p in peaks + [concat, both]] + [default_kib]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--json")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--savings", action="store_true", help="Also print what each memory saving takes off.")
    args = ap.parse_args()
    bench = shared_dir() / "benchmarks" / "stm32n6"
    rows = list(csv.DictReader(open(bench / "models.csv")))
    target = load_target("stm32n6")
    results = []
    print(("| " + " | ".join(HEAD) + " |\n|" + "---|" * len(HEAD)) if args.markdown else "  ".join(HEAD))
    for row in rows:
        if args.names and row["name"] not in args.names:
            continue
        r = measure(row, bench, target)
        results.append(r)
        cells = [r["name"], f"{r['st_internal_ram_kib']:.1f}", f"{r['untiled_kib']:.1f}", f"{r['default_kib']:.1f}",
                 f"{r['tiled_kib']:.1f}", f"{r['default_kib'] / r['st_internal_ram_kib']:.2f}", r["default_mode"],
                 f"{r['untiled_ms']:.3f}", f"{r['default_ms']:.3f}", f"{r['plan_cpu_seconds']:.2f}", f"{r['io_kept_kib']:.1f}"]
        print(("| " + " | ".join(cells) + " |") if args.markdown else "  ".join(cells), flush=True)
    if args.savings:
        print("\n| " + " | ".join(SAVINGS_HEAD) + " |\n|" + "---|" * len(SAVINGS_HEAD))
        for row in rows:
            r = next((r for r in results if r["name"] == row["name"]), None)
            if r is not None:
                kib = savings(row, bench, target, r["default_kib"])
                print("| " + " | ".join([r["name"], f"{r['st_internal_ram_kib']:.1f}"] + [f"{k:.1f}" for k in kib])
                      + " |", flush=True)
    above = [r["name"] for r in results if r["default_kib"] > r["st_internal_ram_kib"]]
    slower = [r["name"] for r in results if r["default_ms"] > r["untiled_ms"] + 1e-9]
    kept_above = [r["name"] for r in results if r["io_kept_kib"] > r["st_internal_ram_kib"]]
    print(f"\ndefault plan above ST's internal RAM: {len(above)} of {len(results)} {above}; "
          f"slower than untiled in the latency model: {len(slower)} {slower}; "
          f"with inputs and outputs kept out of reuse (compile's default): {len(kept_above)} above {kept_above}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, sort_keys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
