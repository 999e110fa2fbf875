"""Plan the 15 ST model-zoo networks and compare our activation peak with ST's internal RAM.

Usage: python benchmarks/plan_st_models.py [--json FILE] [NAME ...]

For each model (QDQ ONNX from ../shared/benchmarks/stm32n6/models.csv) it prints
the untiled peak (chosen order, best-fit placement), the peak with --tile on,
the better of the two, the lower bound, the placement overhead and ST's
internal RAM (KiB = 1024 B), plus the model's own-order peak.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time

from gideon_deploy.paths import shared_dir
from gideon_deploy.pipeline import load_int8
from gideon_deploy.plan.planner import plan_graph
from gideon_deploy.target import load_target


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*")
    ap.add_argument("--json")
    args = ap.parse_args()
    bench = shared_dir() / "benchmarks" / "stm32n6"
    rows = list(csv.DictReader(open(bench / "models.csv")))
    target = load_target("stm32n6")
    results = []
    print(f"{'model':<46} {'ST KiB':>8} {'off KiB':>8} {'on KiB':>8} {'best KiB':>8} {'best/ST':>7} "
          f"{'LB KiB':>8} {'ovh':>6} {'onnx-order KiB':>14} {'plan s':>6}")
    for row in rows:
        if args.names and row["name"] not in args.names:
            continue
        qgraph, _ = load_int8(bench / "models" / row["onnx_file"])
        t0 = time.perf_counter()
        off = plan_graph(qgraph, target, tile="off")
        seconds = time.perf_counter() - t0
        on = plan_graph(qgraph, target, tile="on")
        best = min(off, on, key=lambda p: p.activations_peak_bytes)
        st = float(row["internal_ram_kib"])
        res = {"name": row["name"], "st_internal_ram_kib": st,
               "untiled_kib": off.activations_peak_bytes / 1024, "tiled_kib": on.activations_peak_bytes / 1024,
               "best_kib": best.activations_peak_bytes / 1024, "best_mode": best.tile_mode,
               "lower_bound_kib": off.lower_bound_bytes / 1024,
               "overhead": off.activations_peak_bytes / max(off.lower_bound_bytes, 1) - 1,
               "onnx_order_kib": off.onnx_order_peak_bytes / 1024, "order_exact": off.order_exact,
               "plan_seconds": seconds, "ops": len(qgraph.ops)}
        results.append(res)
        print(f"{row['name']:<46} {st:>8.1f} {res['untiled_kib']:>8.1f} {res['tiled_kib']:>8.1f} "
              f"{res['best_kib']:>8.1f} {res['best_kib'] / st:>7.2f} {res['lower_bound_kib']:>8.1f} "
              f"{res['overhead']:>6.2%} {res['onnx_order_kib']:>14.1f} {seconds:>6.2f}", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=2, sort_keys=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
