"""The paper's int8 ablation (Tables 2 and 4) with our own tool: distil, quantize, evaluate.

    python benchmarks/distill_ablation.py [--steps 150] [--batch 8] [--teacher ...] [--work /tmp/gideon-ablation]
        [--kp-threshold 0.005] [--balance uncertainty|sum] [--only V,V] [--json OUT.json]
    python benchmarks/distill_ablation.py --merge A.json B.json ...   # one table from saved rows

Distils each variant with the same short schedule (zoo.distill, teacher
alike-t by default, photos ../shared/images/train + calib, the same seed and
the same cached teacher targets for all), then evaluates it with
eval.evaluate: float32 on onnxruntime and int8 with our PTQ
(gideon_deploy.quant.quantize_model via ``--int8 CALIB``, calibrated on
../shared/images/calib) on our int8 interpreter, on the shared pairs and on
synthetic pairs from the pairs' first images (never trained on), at the
model's adaptive threshold from its metadata. Prints a markdown table: per
variant the float32 and int8 mean repeatability and correctness (the mean of the
illumination and viewpoint figures over both datasets' pairs, weighted by pair
count), their relative change float32 -> int8, and the descriptor standard
deviation ratio (std / (1/sqrt(D))) in float32 and int8.

Variants: BatchNorm/Affine x ReLU/PWL at 64-d, and Affine+ReLU at 16 and 256.
Checkpoints go to --work (resumable); nothing is written into the project.
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from gideon_deploy.paths import shared_dir

VARIANTS = [
    ("affine", "relu", 64), ("batchnorm", "relu", 64), ("affine", "pwl", 64), ("batchnorm", "pwl", 64),
    ("affine", "relu", 16), ("affine", "relu", 256),
]


def synthetic_source(work: Path, pairs: Path) -> Path:
    src = work / "synthetic_src"
    src.mkdir(parents=True, exist_ok=True)
    for d in sorted(p for p in pairs.iterdir() if p.is_dir()):
        link = src / f"{d.name}.png"
        if not link.exists():
            os.symlink(d / "1.png", link)
    return src


def mean_metric(results: list[dict], row: str, metric: str) -> float | None:
    num = den = 0.0
    for r in results:
        for kind, key in (("illumination", f"{metric}_i"), ("viewpoint", f"{metric}_v")):
            v, n = r[row].get(key), r["pairs"][kind]
            if v is not None and n:
                num += v * n
                den += n
    return None if den == 0 else num / den


def mean_std_ratio(results: list[dict], row: str) -> float:
    return sum(r[row]["desc_std_ratio"] for r in results) / len(results)


def run_variant(args, norm: str, act: str, dim: int, datasets: list, calib: Path) -> dict:
    from gideon_deploy.eval.evaluate import evaluate
    from gideon_deploy.zoo.distill import DistillConfig, distill

    name = f"{norm}-{act}-{dim}"
    out = args.work / f"{name}.onnx"
    t0 = time.perf_counter()
    cfg = DistillConfig(steps=args.steps, batch=args.batch, crop=128, augs=args.augs, val_every=args.val_every,
                        seed=args.seed, threads=1, kp_threshold=args.kp_threshold, balance=args.balance)
    s = distill(args.teacher, args.images, out, student={"norm": norm, "act": act, "desc_dim": str(dim)},
                config=cfg, checkpoint=args.work / name, cache=args.work / "targets")
    t1 = time.perf_counter()
    results = [evaluate(out, ds, int8=calib, orb=False) for ds in datasets]
    row = {"variant": name, "train_s": round(t1 - t0, 1), "eval_s": round(time.perf_counter() - t1, 1),
           "threshold": s["adaptive_threshold"], "val": s["history"][-1]["val"] if s["history"] else None}
    for m in ("rep", "cor"):
        f, q = mean_metric(results, "float32", m), mean_metric(results, "int8", m)
        row[f"{m}_fp32"], row[f"{m}_int8"] = f, q
        row[f"{m}_delta_pct"] = None if not f or q is None else 100.0 * (q - f) / f
    row["std_ratio_fp32"], row["std_ratio_int8"] = mean_std_ratio(results, "float32"), mean_std_ratio(results, "int8")
    return row


def fmt(v, pct=False) -> str:
    if v is None:
        return "-"
    return f"{v:+.1f}%" if pct else f"{v:.3f}"


def print_table(rows: list[dict], args) -> None:
    print(f"Distilled from {Path(args.teacher).name}, {args.steps} steps x batch {args.batch} (128x128 crops), "
          f"seed {args.seed}, teacher keypoints >= {args.kp_threshold}, {args.balance} balance; evaluated on the shared pairs + synthetic pairs of their first images; "
          "int8 = our PTQ (quant.quantize_model, calib ../shared/images/calib) on our interpreter.\n")
    print("| variant | val loss | Rep fp32 | Rep int8 | dRep | Cor fp32 | Cor int8 | dCor | std ratio fp32 | "
          "std ratio int8 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['variant']} | {fmt(r['val'])} | {fmt(r['rep_fp32'])} | {fmt(r['rep_int8'])} | "
              f"{fmt(r['rep_delta_pct'], True)} | {fmt(r['cor_fp32'])} | {fmt(r['cor_int8'])} | "
              f"{fmt(r['cor_delta_pct'], True)} | {fmt(r['std_ratio_fp32'])} | {fmt(r['std_ratio_int8'])} |")


def main() -> None:
    from gideon_deploy.eval.evaluate import load_dataset

    shared = shared_dir()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--augs", type=int, default=8)
    ap.add_argument("--val-every", type=int, default=25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--teacher", default=str(shared / "models" / "alike-t_192x256.onnx"))
    ap.add_argument("--work", type=Path, default=Path("/tmp/gideon-ablation"))
    ap.add_argument("--only", help="comma list of variant names (norm-act-dim) to run")
    ap.add_argument("--kp-threshold", type=float, default=0.005, help="teacher keypoint threshold (zoo distill)")
    ap.add_argument("--balance", default="uncertainty", choices=["uncertainty", "sum"], help="loss balance")
    ap.add_argument("--json", type=Path, help="also write the rows as JSON")
    ap.add_argument("--merge", type=Path, nargs="+", help="print one table from these --json files (no training)")
    args = ap.parse_args()
    if args.merge:
        rows = [r for f in args.merge for r in json.loads(f.read_text())]
        order = {f"{n}-{a}-{d}": i for i, (n, a, d) in enumerate(VARIANTS)}
        print_table(sorted(rows, key=lambda r: order.get(r["variant"], len(order))), args)
        return
    args.images = [str(shared / "images" / "train"), str(shared / "images" / "calib")]
    args.work.mkdir(parents=True, exist_ok=True)
    pairs = shared / "images" / "pairs"
    datasets = [load_dataset(pairs=pairs), load_dataset(synthetic=synthetic_source(args.work, pairs))]
    only = None if not args.only else set(args.only.split(","))
    rows = []
    for norm, act, dim in VARIANTS:
        if only and f"{norm}-{act}-{dim}" not in only:
            continue
        rows.append(run_variant(args, norm, act, dim, datasets, shared / "images" / "calib"))
        print(json.dumps(rows[-1], sort_keys=True), flush=True)
    print_table(rows, args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
