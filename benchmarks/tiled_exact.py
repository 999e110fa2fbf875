"""Check tiled == untiled, bit for bit, on every model: the zoo, ../shared/models, the ST networks.

Usage: python benchmarks/tiled_exact.py [--zoo-dir DIR] [--modes on,auto] [MODEL.onnx ...]

For each model and tile mode that tiles: run_int8 (whole tensors, model order)
against plan.execute.run_planned (the plan's order, segments band by band in
line buffers of the planned size) on one seeded random input; prints equal /
DIFFERENT per output and the peak of each plan.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from gideon_deploy.interp.int8 import run_int8
from gideon_deploy.intparams import derive_params
from gideon_deploy.plan.execute import run_planned
from gideon_deploy.pipeline import load_int8
from gideon_deploy.plan.planner import plan_graph
from gideon_deploy.target import load_target

sys.path.insert(0, str(Path(__file__).resolve().parent))
from plan_speed import models  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("paths", nargs="*")
    ap.add_argument("--zoo-dir", default="/tmp/gideon-plan-bench")
    ap.add_argument("--modes", default="on,auto")
    args = ap.parse_args()
    target = load_target("stm32n6")
    paths = [Path(p) for p in args.paths] or models(Path(args.zoo_dir))
    failures = 0
    for path in paths:
        g, _ = load_int8(path, samples=2)
        params = derive_params(g)
        t = g.tensors[g.inputs[0]]
        info = np.iinfo(t.dtype)
        x = {t.name: np.random.default_rng(0).integers(info.min, info.max + 1, size=t.shape).astype(t.dtype)}
        ref = run_int8(g, params, x)
        for mode in args.modes.split(","):
            plan = plan_graph(g, target, tile=mode)
            if not plan.tiled:
                print(f"{path.stem:<46} {mode:<4} not tiled", flush=True)
                continue
            t0 = time.perf_counter()
            out = run_planned(g, params, plan, x)
            same = all(np.array_equal(out[k], ref[k]) for k in ref)
            failures += not same
            print(f"{path.stem:<46} {mode:<4} {'equal' if same else 'DIFFERENT':<9} "
                  f"{len(plan.segments)} segments, peak {plan.activations_peak_bytes:,} B "
                  f"(untiled {plan.untiled_lower_bound_bytes:,} B), {time.perf_counter() - t0:.1f} s", flush=True)
    print(f"{failures} plan(s) differ")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
