"""Planning time and placement quality of what the CLI plans, on the zoo, the shared models and the ST networks.

Usage: python benchmarks/plan_speed.py [--zoo-dir DIR] [--repeat N] [--markdown]

For each model (loaded and quantized once, not timed): the plan that
`gideon-deploy plan MODEL` makes (``--tile auto``, no budget), timed as the
median of --repeat runs, in CPU seconds (process time: the machine is shared)
and wall seconds. Then its placement, per pool and summed over pools:

- ``high``: the pool's activation high-water mark (what the plan needs);
- ``pool LB``: the peak of the sum of the live buffers placed in that pool.
  Once the planner has decided which buffers go to which pool, no placement
  of that schedule needs less: this is the lower bound that applies to the
  plan, pool by pool, and summed (the sum of per-pool peaks, which can occur
  at different steps);
- ``one-arena LB``: the peak of the sum of all live buffers, the bound of a
  single unbounded pool. It applies only when everything fits in one pool;
  when a plan spills, the sum of the per-pool bounds is at least this.

The zoo models are exported with `gideon-deploy zoo export` into --zoo-dir (torch needed).
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

from gideon_deploy.paths import shared_dir
from gideon_deploy.pipeline import load_int8
from gideon_deploy.plan.planner import plan_graph
from gideon_deploy.target import load_target


def models(zoo_dir: Path) -> list[Path]:
    zoo_dir.mkdir(parents=True, exist_ok=True)
    out = []
    for name in ("superpoint", "gideon"):
        path = zoo_dir / f"{name}.onnx"
        if not path.exists():
            subprocess.run([sys.executable, "-m", "gideon_deploy", "zoo", "export", name, "-o", str(path)],
                           check=True, stdout=subprocess.DEVNULL)
        out.append(path)
    out += sorted((shared_dir() / "models").glob("*.onnx"))
    out += sorted((shared_dir() / "benchmarks" / "stm32n6" / "models").glob("*.onnx"))
    return out


def timed_plan(g, target, repeat: int):
    cpu, wall, plan = [], [], None
    for _ in range(repeat):
        c0, w0 = time.process_time(), time.perf_counter()
        plan = plan_graph(g, target, tile="auto", share_io=False)   # as the CLI: io kept out of reuse
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return plan, statistics.median(cpu), statistics.median(wall)


def row(path: Path, target, repeat: int) -> dict:
    g, _ = load_int8(path)
    plan, cpu, wall = timed_plan(g, target, repeat)
    pools = {n: (u.activations_bytes, u.lower_bound_bytes) for n, u in sorted(plan.pools.items())
             if u.activations_bytes}
    high = sum(h for h, _ in pools.values())
    pool_lb = sum(lb for _, lb in pools.values())
    return {"model": path.stem, "ops": len(g.ops), "cpu_s": cpu, "wall_s": wall, "kind": plan.kind, "pools": pools,
            "high": high, "pool_lb": pool_lb, "arena_lb": plan.lower_bound_bytes, "spilled": plan.spilled_bytes}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--zoo-dir", default="/tmp/gideon-plan-bench")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--markdown", action="store_true", help="Print the table as markdown (docs/planner.md).")
    args = ap.parse_args()
    target = load_target("stm32n6")
    head = ["model", "ops", "plan CPU s", "wall s", "plan", "per pool: high / pool LB (B)", "summed high B",
            "summed pool LB B", "over pool LB", "one-arena LB B", "over one-arena LB"]
    print("| " + " | ".join(head) + " |" if args.markdown else "  ".join(head))
    if args.markdown:
        print("|" + "---|" * len(head))
    worst = 0.0
    for path in models(Path(args.zoo_dir)):
        r = row(path, target, args.repeat)
        over_pool = r["high"] / max(r["pool_lb"], 1) - 1
        over_arena = r["high"] / max(r["arena_lb"], 1) - 1
        worst = max(worst, over_pool)
        pools = "; ".join(f"{n}: {h:,} / {lb:,}" for n, (h, lb) in r["pools"].items())
        cells = [r["model"], str(r["ops"]), f"{r['cpu_s']:.3f}", f"{r['wall_s']:.3f}", r["kind"], pools,
                 f"{r['high']:,}", f"{r['pool_lb']:,}", f"{over_pool:.2%}", f"{r['arena_lb']:,}", f"{over_arena:.2%}"]
        print(("| " + " | ".join(cells) + " |") if args.markdown else "  ".join(cells), flush=True)
    print(f"\nworst placement overhead over the per-pool lower bound: {worst:.2%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
