"""The paper's int8 ablation (Tables 2 and 4) with our own tool: distil, quantize, evaluate.

    python benchmarks/distill_ablation.py [--steps 150] [--batch 8] [--teacher ...] [--work /tmp/gideon-ablation]
        [--kp-threshold 0.005] [--balance uncertainty|sum] [--warp-border constant|reflect]
        [--cache DIR] [--warps 3] [--only V,V] [--json OUT.json]
        [--lr 1e-3] [--schedule plateau|cosine] [--cross-view W] [--consensus TAU] [--init-dir DIR]
    python benchmarks/distill_ablation.py --merge A.json B.json ...   # one table from saved rows

Distils each variant with the same schedule (zoo.distill, teacher alike-t by
default, photos ../shared/images/train + calib, the same seed and the same
cached teacher targets for all; --cache names a folder of targets made by an
earlier run with the same settings, e.g. the bundled model's checkpoint
folder), then evaluates it with eval.evaluate: float32 on onnxruntime and int8
with our PTQ (gideon_deploy.quant.quantize_model via ``--int8 CALIB``,
calibrated on ../shared/images/calib) on our int8 interpreter, on the held-out
synthetic set of benchmarks/eval_large.py (the 17 photos no student trained
on, --warps illumination and viewpoint pairs each), at the model's threshold
from its metadata. Prints two markdown tables: per variant the float32 figures
(Rep, MMA@3, MS, Cor per kind) and the int8 change of each with its paired
bootstrapped 95 % interval, the keypoint agreement with float32 and the
descriptor standard deviation ratio (std / (1/sqrt(D))) in float32 and int8.

--init-dir DIR fine-tunes instead: each variant starts from DIR/NAME.onnx, the
student an earlier run wrote (zoo distill --init), so a second stage (e.g.
--cross-view and --consensus, the bundled model's last stages) can follow a
first one.

Variants: BatchNorm/Affine x ReLU/PWL at 64-d, and Affine+ReLU at 16 and 256.
Checkpoints go to --work (resumable); nothing is written into the project.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from gideon_deploy.paths import shared_dir

VARIANTS = [
    ("affine", "relu", 64), ("batchnorm", "relu", 64), ("affine", "pwl", 64), ("batchnorm", "pwl", 64),
    ("affine", "relu", 16), ("affine", "relu", 256),
]

FIGURES = ("rep_i", "rep_v", "mma3_i", "mma3_v", "ms_i", "ms_v", "cor_i", "cor_v")


def run_variant(args, norm: str, act: str, dim: int, dataset, calib: Path) -> dict:
    from gideon_deploy.eval.evaluate import evaluate
    from gideon_deploy.zoo.distill import DistillConfig, distill

    name = f"{norm}-{act}-{dim}"
    out = args.work / f"{name}.onnx"
    t0 = time.perf_counter()
    cfg = DistillConfig(steps=args.steps, batch=args.batch, crop=128, augs=args.augs, val_every=args.val_every,
                        seed=args.seed, threads=1, kp_threshold=args.kp_threshold, balance=args.balance,
                        warp_border=args.warp_border, lr=args.lr, schedule=args.schedule,
                        cross_view=args.cross_view, consensus=args.consensus,
                        init=None if args.init_dir is None else str(args.init_dir / f"{name}.onnx"))
    s = distill(args.teacher, args.images, out, student={"norm": norm, "act": act, "desc_dim": str(dim)},
                config=cfg, checkpoint=args.work / name, cache=args.cache or args.work / "targets")
    t1 = time.perf_counter()
    res = evaluate(out, dataset, int8=calib, orb=False)
    f, q = res["float32"], res["int8"]
    row = {"variant": name, "train_s": round(t1 - t0, 1), "eval_s": round(time.perf_counter() - t1, 1),
           "steps": s["steps"], "threshold": s["adaptive_threshold"],
           "val": s["history"][-1]["val"] if s["history"] else None,
           "agreement": q["agreement"]["keypoints"], "agreement_ci": q["agreement"]["keypoints_ci"],
           "std_ratio_fp32": f["desc_std_ratio"], "std_ratio_int8": q["desc_std_ratio"]}
    for k in FIGURES:
        row[f"{k}_fp32"], row[f"{k}_int8"] = f[k], q[k]
        row[f"{k}_delta_pct"], row[f"{k}_delta_ci"] = q["delta_pct"][k], q["delta_ci_pct"][k]
    return row


def fmt(v, pct=False) -> str:
    if v is None:
        return "-"
    return f"{v:+.1f}%" if pct else f"{v:.3f}"


def fmt_change(r: dict, k: str) -> str:
    d, ci = r[f"{k}_delta_pct"], r[f"{k}_delta_ci"]
    return "-" if d is None else f"{d:+.1f} [{ci[0]:+.1f}, {ci[1]:+.1f}]" if ci else f"{d:+.1f}"


def print_table(rows: list[dict], args) -> None:
    if args.merge:   # the rows do not record their runs' settings: do not print this command's defaults as theirs
        print(f"Rows of {', '.join(str(f) for f in args.merge)}, with the settings of the runs that wrote them; "
              "evaluated on the held-out synthetic set (benchmarks/eval_large.py --held-out).\n")
    else:
        print_settings(args)
    print_rows(rows)


def print_settings(args) -> None:
    print(f"Distilled from {Path(args.teacher).name}, batch {args.batch} (128x128 crops), seed {args.seed}, "
          f"teacher keypoints >= {args.kp_threshold}, {args.balance} balance, {args.warp_border} warp border, "
          f"lr {args.lr} ({args.schedule}), cross-view {args.cross_view}, consensus {args.consensus}; "
          "evaluated on the held-out synthetic set (benchmarks/eval_large.py --held-out); int8 = our PTQ "
          "(quant.quantize_model, calib ../shared/images/calib) on our interpreter.\n")


def print_rows(rows: list[dict]) -> None:
    head = " | ".join(k.replace("_i", " (I)").replace("_v", " (V)") for k in FIGURES)
    print(f"| variant | steps | val loss | threshold | {head} | std ratio |")
    print("|---|---:|---:|---:|" + "---:|" * len(FIGURES) + "---:|")
    for r in rows:
        print(f"| {r['variant']} | {r['steps']} | {fmt(r['val'])} | {r['threshold']:.3f} | "
              + " | ".join(fmt(r[f"{k}_fp32"]) for k in FIGURES) + f" | {fmt(r['std_ratio_fp32'])} |")
    print("\nint8 against float32, change in % [paired 95 % interval]:\n")
    print(f"| variant | {head} | keypoint agreement | std ratio int8 |")
    print("|---|" + "---:|" * len(FIGURES) + "---:|---:|")
    for r in rows:
        agree = "-" if r["agreement"] is None else f"{r['agreement']:.3f}"
        print(f"| {r['variant']} | " + " | ".join(fmt_change(r, k) for k in FIGURES)
              + f" | {agree} | {fmt(r['std_ratio_int8'])} |")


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
    ap.add_argument("--warp-border", default="constant", choices=["constant", "reflect"])
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--schedule", default="plateau", choices=["plateau", "cosine"])
    ap.add_argument("--cross-view", type=float, default=0.0, help="cross-view descriptor loss weight (zoo distill)")
    ap.add_argument("--consensus", type=float, default=0.0, help="homographic consensus of the teacher keypoints")
    ap.add_argument("--init-dir", type=Path, help="start each variant from NAME.onnx in this folder")
    ap.add_argument("--cache", type=Path, help="folder of cached teacher targets (same settings)")
    ap.add_argument("--warps", type=int, default=3, help="pairs per photo and kind in the evaluation")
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
    from eval_large import photo_sources  # benchmarks/ is on sys.path

    dataset = load_dataset(synthetic=photo_sources(held_out=True), warps=args.warps)
    only = None if not args.only else set(args.only.split(","))
    rows = []
    for norm, act, dim in VARIANTS:
        if only and f"{norm}-{act}-{dim}" not in only:
            continue
        rows.append(run_variant(args, norm, act, dim, dataset, shared / "images" / "calib"))
        print(json.dumps(rows[-1], sort_keys=True), flush=True)
    print_table(rows, args)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
