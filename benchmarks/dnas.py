"""The architecture search's figures (issue 18, docs/search.md): cost-table fidelity, a real search, a sweep.

    python benchmarks/dnas.py cost [--n 20] [--seed 0]
    python benchmarks/dnas.py search [--latency-ms 9] [--steps 600] [--work /tmp/gideon-dnas]
    python benchmarks/dnas.py sweep [--targets 7,8,9] [--steps 600] [--distill-steps 300] [--no-distill] [--work ...]

cost: the search's predicted cost (the cost table summed as costtable.py says)
against `estimate` (pipeline.load_int8 + plan_and_estimate, what the CLI runs)
on ``--n`` sub-networks of the default space drawn uniformly with the seed, at
192x256: per network and the mean / max absolute difference in % of latency,
peak activations and weights. Also the expected cost under a random logit
matrix against the mean of the table prices of 2000 networks sampled from it.

search: `zoo search` (teacher alike-t, photos ../shared/images/train, crop 96,
batch 4, 4 augmentations, seed 0, one torch thread) with its wall time, then
`gideon-deploy compile` of the found architecture's ONNX (with the budgets
--max-latency-ms, --max-activations 827KB, --max-weights 601KB): its latency,
peak and weights next to the search's expectation.

sweep: a search per latency target, then each found architecture and the zoo
Gideon distilled with the same budget (zoo distill, --distill-steps, batch 8,
crop 128, the same photos and seed; a larger --distill-steps resumes the
checkpoints of a shorter run), compiled without budgets for their figures, then
evaluated: the validation losses
against the teacher (focal detection, relational KL) and the float32 Rep /
MMA@3 on the held-out synthetic set of benchmarks/eval_large.py.
Everything goes to --work (resumable: the searches and distillations checkpoint).
"""
from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import time
from pathlib import Path

from gideon_deploy.paths import shared_dir

SHARED = shared_dir()
TEACHER = SHARED / "models" / "alike-t_192x256.onnx"
PHOTOS = SHARED / "images" / "train"


def pct(a: float, b: float) -> float:
    return 100.0 * abs(a / b - 1.0) if b else 0.0


def part_cost(args) -> dict:
    import numpy as np
    import torch

    from gideon_deploy.target import load_target
    from gideon_deploy.zoo.search.costtable import build_table, measure_arch
    from gideon_deploy.zoo.search.space import Space
    from gideon_deploy.zoo.search.supernet import ExpectedCost

    torch.set_num_threads(1)
    space, target = Space(), load_target("stm32n6")
    t0 = time.perf_counter()
    table = build_table(space, target, cache=args.work / "cost")
    t_table = time.perf_counter() - t0
    rng, n = random.Random(args.seed), len(space.candidates())
    rows = []
    for _ in range(args.n):
        arch = space.arch([rng.randrange(n) for _ in range(space.slots)])
        p, m = table.price(arch), measure_arch(arch, target)
        rows.append({"blocks": ",".join(o if w is None else f"{o}/{w}" for o, w in arch.blocks),
                     **{f"{k}_table": p[k] for k in ("latency_ms", "peak_bytes", "weights_bytes")},
                     **{f"{k}_estimate": m[k] for k in ("latency_ms", "peak_bytes", "weights_bytes")},
                     "plan": m["plan"]})
    print("| blocks | latency table / estimate (ms) | peak table / estimate (B) | weights table / estimate (B) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['blocks']} | {r['latency_ms_table']:.3f} / {r['latency_ms_estimate']:.3f} | "
              f"{r['peak_bytes_table']:,} / {r['peak_bytes_estimate']:,} | "
              f"{r['weights_bytes_table']:,} / {r['weights_bytes_estimate']:,} |")
    out = {"networks": len(rows), "table_seconds": round(t_table, 1)}
    for k in ("latency_ms", "peak_bytes", "weights_bytes"):
        d = [pct(r[f"{k}_table"], r[f"{k}_estimate"]) for r in rows]
        out[f"{k}_mean_abs_pct"], out[f"{k}_max_abs_pct"] = float(np.mean(d)), float(np.max(d))
    # the expectation against sampling
    cost = ExpectedCost(table)
    alpha = torch.randn(space.slots, n, generator=torch.Generator().manual_seed(args.seed))
    p = torch.softmax(alpha, -1).double()
    exp = cost(p)
    g = np.random.default_rng(args.seed)
    ps = [p[s].numpy() / p[s].numpy().sum() for s in range(space.slots)]
    draws = [[int(g.choice(n, p=ps[s])) for s in range(space.slots)] for _ in range(2000)]
    mc = np.mean([table.price(space.arch(d))["latency_ms"] for d in draws])
    out["expected_latency_ms"], out["sampled_mean_latency_ms"] = float(exp["latency_ms"]), float(mc)
    print(json.dumps(out, indent=1, sort_keys=True))
    return out


def compile_check(onnx_path: Path, build: Path, latency_ms: float | None, budgets: bool = True) -> dict:
    """`gideon-deploy compile` of the ONNX (with the budgets, or without them: figures only)."""
    cmd = [sys.executable, "-m", "gideon_deploy", "compile", str(onnx_path), "-o", str(build)]
    if budgets:
        cmd += ["--max-activations", "827KB", "--max-weights", "601KB"]
    if budgets and latency_ms is not None:
        cmd += ["--max-latency-ms", str(latency_ms)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return {"exit_code": r.returncode, "message": (r.stdout + r.stderr).strip().splitlines()[-1:]}
    s = json.loads((build / "summary.json").read_text())
    return {"exit_code": 0, "latency_ms": s["latency_ms"], "peak_bytes": s["activations_peak_bytes"],
            "weights_bytes": s["weights_bytes"]}


def run_search(args, target: float, tag: str) -> dict:
    from gideon_deploy.zoo.search import search_architecture
    from gideon_deploy.zoo.search.archnet import export_arch
    from gideon_deploy.zoo.search.search import SearchConfig

    out = args.work / f"arch-{tag}.json"
    cfg = SearchConfig(steps=args.steps, batch=4, crop=96, augs=4, seed=args.seed, latency_ms=target, threads=1)
    t0 = time.perf_counter()
    s = search_architecture(TEACHER, [PHOTOS], out, config=cfg, checkpoint=args.work / f"ck-{tag}",
                            cache=args.work / "cost")
    wall = time.perf_counter() - t0
    onnx_path = args.work / f"arch-{tag}.onnx"
    export_arch(s["arch"], onnx_path)
    comp = compile_check(onnx_path, args.work / f"build-{tag}", target)
    row = {"target_ms": target, "blocks": ",".join(o if w is None else f"{o}/{w}" for o, w in s["arch"].blocks),
           "wall_s": round(wall, 1), "search_s": s["seconds_this_run"], "steps": s["steps"],
           "repaired": s["repaired"], "expected": s["expected"], "estimate": s["estimate"], "compile": comp,
           "supernet_val": {"det": s.get("val_det"), "desc": s.get("val_desc")}, "arch_json": str(out)}
    if comp.get("exit_code") == 0:
        row["agreement_pct"] = {k: 100.0 * (comp[k] / s["expected"][k] - 1.0)
                                for k in ("latency_ms", "peak_bytes", "weights_bytes")}
    print(json.dumps(row, sort_keys=True), flush=True)
    return row


def distill_eval(args, tag: str, arch_json: Path | None, dataset) -> dict:
    from gideon_deploy.eval.evaluate import evaluate
    from gideon_deploy.zoo.distill import DistillConfig, distill
    from gideon_deploy.zoo.search.space import load_arch

    out = args.work / f"student-{tag}.onnx"
    cfg = DistillConfig(steps=args.distill_steps, batch=8, crop=128, augs=8, val_every=50, seed=args.seed, threads=1)
    t0 = time.perf_counter()
    s = distill(TEACHER, [PHOTOS], out, config=cfg, checkpoint=args.work / f"dck-{tag}",
                cache=args.work / "targets", arch=None if arch_json is None else load_arch(arch_json))
    res = evaluate(out, dataset, orb=False)["float32"]
    h = s["history"][-1]
    row = {"student": tag, "train_s": round(time.perf_counter() - t0, 1), "val_det": h["val_det"],
           "val_desc": h["val_desc"], **{k: res[k] for k in ("rep_i", "rep_v", "mma3_i", "mma3_v")},
           "compile": compile_check(out, args.work / f"sbuild-{tag}", None, budgets=False)}
    print(json.dumps(row, sort_keys=True), flush=True)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=["cost", "search", "sweep"])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latency-ms", type=float, default=9.0)
    ap.add_argument("--targets", default="7,8,9")
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--distill-steps", type=int, default=300)
    ap.add_argument("--no-distill", action="store_true", help="sweep: the searches only")
    ap.add_argument("--work", type=Path, default=Path("/tmp/gideon-dnas"))
    ap.add_argument("--json", type=Path, help="also write the result as JSON")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    import torch

    torch.set_num_threads(1)
    if args.part == "cost":
        result = part_cost(args)
    elif args.part == "search":
        result = run_search(args, args.latency_ms, f"{args.latency_ms:g}ms")
    else:
        from gideon_deploy.eval.evaluate import load_dataset

        sys.path.insert(0, str(Path(__file__).parent))
        from eval_large import photo_sources

        searches = [run_search(args, float(t), f"{float(t):g}ms") for t in args.targets.split(",")]
        if args.no_distill:
            if args.json:
                args.json.write_text(json.dumps({"searches": searches}, indent=1, sort_keys=True, default=str))
            return
        dataset = load_dataset(synthetic=photo_sources(held_out=True), warps=3)
        students = [distill_eval(args, "zoo-gideon", None, dataset)]
        students += [distill_eval(args, f"{r['target_ms']:g}ms", Path(r["arch_json"]), dataset) for r in searches]
        result = {"searches": searches, "students": students}
        print("| student | blocks | latency (ms) | peak (B) | weights (B) | val det | val desc | Rep i/v | MMA@3 i/v |")
        print("|---|---|---|---|---|---|---|---|---|")
        blocks = {f"{r['target_ms']:g}ms": r["blocks"] for r in searches}
        for st in students:
            c = st["compile"]
            figs = " | ".join(f"{c[k]:,}" if c.get("exit_code") == 0 else "-"
                              for k in ("latency_ms", "peak_bytes", "weights_bytes"))
            print(f"| {st['student']} | {blocks.get(st['student'], 'zoo default')} | {figs} | {st['val_det']:.4f} | "
                  f"{st['val_desc']:.4f} | {st['rep_i']:.3f} / {st['rep_v']:.3f} | "
                  f"{st['mma3_i']:.3f} / {st['mma3_v']:.3f} |")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, sort_keys=True, default=str))


if __name__ == "__main__":
    main()
