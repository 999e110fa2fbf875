"""Quantization-aware fine-tuning against its controls, float32 and int8, on the held-out synthetic set (docs/quantization.md).

    python benchmarks/qat_compare.py --model base=BASE.onnx --model qat=QAT.onnx --model control=CTRL.onnx
                                     [--base base] [--threshold model|T] [--warps 3] [--jobs 2]
                                     [--calib DIR] [--out DIR]

Data: eval_large.py's held-out set (17 photos the bundled Gideon never trained
on, an illumination and a viewpoint sequence of --warps changed images each,
seed 0). Every model runs in float32 (onnxruntime) and in int8 (our PTQ,
min-max, calibrated on --calib, on our interpreter), each at its metadata
threshold (``--threshold model``) or all at one --threshold T: a fine-tuning
recalibrates its threshold, and a shifted threshold alone moves Rep and MS by
a few percent; each run is pickled in --out (reused on a rerun with the same file
contents and settings) and the runs are computed --jobs at a time.

Printed, per model: the float32 and int8 figures (Rep, MMA@3, MS per kind;
95 % cluster-bootstrap intervals); the int8 change against its own float32 and
the keypoint agreement (share of int8 points within 1 px of float32's); and
the int8 change against the --base model's float32 (paired over the same
pairs): what deploying that model in int8 costs against the float32 model one
started from.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import pickle
import sys
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from eval_large import SHARED, photo_sources  # noqa: E402

FIGURES = [(kind, key, name) for kind, key in (("illumination", "i"), ("viewpoint", "v"))
           for name in ("rep", "mma3", "ms")]


def _run_path(out: Path, model: Path, variant: str, warps: int, calib: str, threshold: str) -> Path:
    settings = [variant, warps, calib] + ([] if threshold == "model" else [threshold])
    h = hashlib.sha256(model.read_bytes() + json.dumps(settings).encode()).hexdigest()[:16]
    return out / f"{model.stem}-{variant}-{h}.pkl"


def compute_run(model: str, variant: str, warps: int, calib: str, threshold: str, path: str) -> str:
    import torch

    torch.set_num_threads(1)
    from gideon_deploy.eval.evaluate import load_dataset
    from gideon_deploy.eval.int8 import Int8Model, load_int8
    from gideon_deploy.eval.protocol import run_models
    from gideon_deploy.eval.runners import OrtModel
    from gideon_deploy.eval.keypoints import parse_threshold

    dataset = load_dataset(synthetic=photo_sources(held_out=True), warps=warps)
    ref = OrtModel(model)
    thr = parse_threshold("adaptive" if threshold == "model" else threshold)
    if variant == "float32":
        runner = ref
    else:
        import numpy as np

        ref.outputs(np.zeros(ref.size, np.uint8))     # detects the output layout
        qgraph, params = load_int8(model, calib)
        runner = Int8Model(qgraph, params, ref.channels, ref.size, ref.layout)
    run = run_models(dataset, ref.size, runner, thr, ref.metadata_threshold)
    tmp = Path(path + ".tmp")
    tmp.write_bytes(pickle.dumps(run))
    tmp.replace(path)
    return path


def main(argv=None) -> int:
    from gideon_deploy.eval.evaluate import compare_rows

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="append", required=True, help="NAME=PATH (repeat)")
    ap.add_argument("--base", help="the model whose float32 the others' int8 is compared with (default: the first)")
    ap.add_argument("--threshold", default="model", help="'model' (each its metadata threshold) or one value")
    ap.add_argument("--warps", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--calib", default=str(SHARED / "images" / "calib"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/gideon-qat-compare"))
    args = ap.parse_args(argv)
    models = dict(m.split("=", 1) for m in args.model)
    base = args.base or next(iter(models))
    args.out.mkdir(parents=True, exist_ok=True)
    tasks = {(name, v): _run_path(args.out, Path(p), v, args.warps, args.calib, args.threshold)
             for name, p in models.items() for v in ("float32", "int8")}
    todo = [(models[n], v, args.warps, args.calib, args.threshold, str(p))
            for (n, v), p in tasks.items() if not p.is_file()]
    with ProcessPoolExecutor(max(1, args.jobs), mp_context=get_context("spawn")) as pool:
        for done in pool.map(compute_run, *zip(*todo)) if todo else []:
            print(f"wrote {done}", file=sys.stderr, flush=True)
    runs = {k: pickle.loads(p.read_bytes()) for k, p in tasks.items()}

    def change(a, b):
        """eval.evaluate.compare_rows of run ``a`` against the float32 run ``b``: delta_pct, delta_ci_pct, agreement."""
        row = a.summary(0)
        compare_rows(row, a, b, b.summary(0), 0)
        return row

    head = " | ".join(f"{n}({k.upper()})" for _, k, n in FIGURES)
    print(f"held-out synthetic set, {args.warps} warps, threshold {args.threshold}, calibration {args.calib}; "
          f"base = {base} ({models[base]})\n")
    print(f"| model | variant | {head} | keypoint agreement |")
    print("|---|---|" + "---:|" * (len(FIGURES) + 1))
    keys = [f"{n}_{k}" for _, k, n in FIGURES]
    for name in models:
        fp, q8 = runs[(name, "float32")], runs[(name, "int8")]
        own = change(q8, fp)
        for variant, run in (("float32", fp), ("int8", q8)):
            s = run.summary(0)
            cells = " | ".join(f"{s[k]:.3f}" for k in keys)
            agree = own["agreement"]["keypoints"] if variant == "int8" else None
            print(f"| {name} | {variant} | {cells} | {'' if agree is None else f'{agree:.3f}'} |")
        rows = [("int8 vs own float32", own)]
        if name != base:
            rows.append((f"int8 vs {base} float32", change(q8, runs[(base, "float32")])))
            rows.append((f"float32 vs {base} float32", change(fp, runs[(base, "float32")])))
        for label, ch in rows:
            cells = " | ".join(f"{ch['delta_pct'][k]:+.2f} % [{ch['delta_ci_pct'][k][0]:+.2f}, "
                               f"{ch['delta_ci_pct'][k][1]:+.2f}]" for k in keys)
            print(f"| {name} | {label} | {cells} | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
