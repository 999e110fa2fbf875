"""How far float32 agrees with itself under changes far smaller than int8's (issue 17's floor).

    python benchmarks/agreement_floor.py [--models gideon,alike-t] [--warps 3] [--held-out] [--limit N]
                                         [--draws 3]

The int8 targets of issue 17 (keypoint agreement >= 0.95, every figure within
2 %) compare int8 with float32. This script asks what the same comparison gives
when the change is not quantization but something a user would call nothing:

- ``dither``: every input pixel moved by -1, 0 or +1 grey level (eval/perturb.py,
  the row `eval --noise-floor` adds): the noise of the camera's last bit. One
  row per noise draw (--draws; draw 0 is eval's), since one draw is one sample.
- ``fp16-weights``: every float initializer rounded to float16 and back (11
  significant bits, against int8's 8 per channel); activations stay float32.

Each variant runs on onnxruntime through the evaluation's own pipeline (the same
data, threshold, top-1000 and matching as eval_large.py), and is compared with
the clean float32 row by eval.evaluate.compare_rows: the change of every figure
with its paired 95 % interval, and the keypoint/match agreement
(eval/agreement.py: share of the variant's points within 1 px of a float32
point). If such a variant already lands below 0.95, the agreement target is a
property of the float network's heatmap (how many of its points sit on flat or
near-threshold peaks), not of any quantization scheme.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import onnx
from onnx import numpy_helper

from gideon_deploy.eval.evaluate import compare_rows
from gideon_deploy.eval.keypoints import parse_threshold
from gideon_deploy.eval.perturb import Dithered
from gideon_deploy.eval.protocol import run_models
from gideon_deploy.eval.runners import OrtModel

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_large import MODELS, data_arguments, load_data  # noqa: E402

FIGURES = ("rep_i", "rep_v", "mma3_i", "mma3_v", "ms_i", "ms_v")


def fp16_weights(src: Path, dst: Path) -> Path:
    """``src`` with every float32 initializer rounded to float16 and back (still a float32 model)."""
    m = onnx.load(str(src))
    for init in m.graph.initializer:
        if init.data_type == onnx.TensorProto.FLOAT:
            a = numpy_helper.to_array(init)
            init.CopyFrom(numpy_helper.from_array(a.astype(np.float16).astype(np.float32), init.name))
    onnx.save(m, str(dst))
    return dst


def one_model(name: str, path: Path, data, work: Path, draws: int, seed: int = 0) -> list[str]:
    thr = parse_threshold("adaptive")
    clean = OrtModel(path)
    base = run_models(data, clean.size, clean, thr, clean.metadata_threshold)
    base_row = base.summary(seed)
    variants = {**{f"dither (draw {k})": Dithered(clean, k) for k in range(draws)},
                "fp16-weights": OrtModel(fp16_weights(path, work / f"{name}_fp16w.onnx"))}
    lines = [f"### {name}: {data.name}, float32 against float32 changed", "",
             "| variant | " + " | ".join(f"{k} change [95 % CI]" for k in FIGURES) + " | keypoint agreement [95 % CI] "
             "| match agreement |", "|---|" + "---|" * (len(FIGURES) + 2)]
    for vname, extractor in variants.items():
        run = run_models(data, clean.size, extractor, thr, clean.metadata_threshold)
        row = run.summary(seed)
        compare_rows(row, run, base, base_row, seed)
        cells = []
        for k in FIGURES:
            d, ci = row["delta_pct"][k], row["delta_ci_pct"][k]
            cells.append("-" if d is None else f"{d:+.2f} %" + ("" if ci is None else f" [{ci[0]:+.2f}, {ci[1]:+.2f}]"))
        a = row["agreement"]
        ci = a["keypoints_ci"]
        lines.append(f"| {vname} | " + " | ".join(cells) + f" | {a['keypoints']:.3f} [{ci[0]:.3f}, {ci[1]:.3f}] "
                     f"| {a['matches']:.3f} |")
    return lines + [""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    data_arguments(ap)
    ap.add_argument("--draws", type=int, default=3, help="noise draws of the dither variant")
    args = ap.parse_args(argv)
    data = load_data(args)
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.models.split(","):
            print("\n".join(one_model(name, MODELS[name], data, Path(tmp), args.draws)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
