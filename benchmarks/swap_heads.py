"""Which head limits a student's viewpoint matching: its keypoints or its descriptors?

    python benchmarks/swap_heads.py [--student gideon_default.onnx] [--teacher alike-t_192x256.onnx]
                                    [--int8] [--warps 3] [--seed 0] [--out swap.json]

Runs the student and the teacher (float32, onnxruntime) on the held-out synthetic
set of benchmarks/eval_large.py --held-out (17 photos no student trained on,
--warps illumination and viewpoint pairs each) and evaluates four extractors:
each network alone, and the two swaps, the keypoints of one with the
descriptors of the other (eval.protocol.Frame(scores of A, descriptors of B):
the usual post-processing, the threshold being A's own). If a swap that keeps
the student's descriptors but takes the teacher's keypoints comes close to the
teacher, the descriptors are not what holds the student back. Prints Rep, MMA@1,
MMA@3 and MS of the viewpoint and illumination pairs with 95 % cluster-bootstrap
intervals, and each figure as a ratio of the teacher's.

With --int8 the same question is asked of quantization: the float32 student
takes the teacher's place and the student's int8 network (our PTQ calibrated on
../shared/images/calib with the model's default observer, on our interpreter,
as eval --int8) the student's, so the swaps say whether int8 loses its figures
in the keypoints or in the descriptors.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from gideon_deploy.eval.evaluate import load_dataset
from gideon_deploy.eval.protocol import Frame, run_models
from gideon_deploy.eval.runners import OrtModel
from gideon_deploy.paths import shared_dir

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_large import MODELS, photo_sources  # noqa: E402

FIGURES = ("rep_v", "mma1_v", "mma3_v", "ms_v", "rep_i", "mma1_i", "mma3_i", "ms_i")


class Swapped:
    """An extractor: the score map of ``keypoints`` with the descriptor map of ``descriptors`` (extractors:
    image -> Frame, e.g. OrtModel or eval.int8.Int8Model)."""

    def __init__(self, keypoints, descriptors):
        self.keypoints, self.descriptors = keypoints, descriptors

    def __call__(self, img) -> Frame:
        return Frame(self.keypoints(img).scores, self.descriptors(img).descriptors)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--student", default=str(MODELS["gideon"]))
    ap.add_argument("--teacher", default=str(shared_dir() / "models" / "alike-t_192x256.onnx"))
    ap.add_argument("--warps", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--int8", action="store_true", help="float32 student against its int8 network instead")
    ap.add_argument("--out", type=Path, help="also write the rows as JSON")
    args = ap.parse_args(argv)
    names = ("int8", "float32") if args.int8 else ("student", "teacher")
    data = load_dataset(synthetic=photo_sources(True), seed=args.seed, warps=args.warps)
    if args.int8:
        from gideon_deploy.eval.int8 import Int8Model, load_int8

        teacher = OrtModel(args.student)
        teacher(data.sequences[0].images()[0])        # one run fixes its output layout, which the int8 side reads
        qgraph, params = load_int8(args.student, shared_dir() / "images" / "calib")
        student = Int8Model(qgraph, params, teacher.channels, teacher.size, teacher.layout)
        student.metadata_threshold = teacher.metadata_threshold
    else:
        student, teacher = OrtModel(args.student), OrtModel(args.teacher)
    if student.size != teacher.size:
        raise SystemExit(f"{args.student} takes {student.size}, {args.teacher} {teacher.size}: the swap needs one size")
    rows = []
    s_name, t_name = names
    for kp_name, kp, desc_name, desc in ((t_name, teacher, t_name, teacher), (s_name, student, s_name, student),
                                         (t_name, teacher, s_name, student), (s_name, student, t_name, teacher)):
        start = time.perf_counter()
        extract = kp if kp is desc else Swapped(kp, desc)
        summary = run_models(data, teacher.size, extract, "adaptive", kp.metadata_threshold).summary()
        rows.append({"keypoints": kp_name, "descriptors": desc_name, "seconds": round(time.perf_counter() - start, 1),
                     **{k: summary[k] for k in FIGURES}, "ci": {k: summary["ci"][k] for k in FIGURES}})
    base = rows[0]
    print(f"student {Path(args.student).name}, " + ("float32 against int8" if args.int8 else
          f"teacher {Path(args.teacher).name}") + "; held-out synthetic set "
          f"({summary['pairs_i']} I + {summary['pairs_v']} V pairs), "
          + ("float32 on onnxruntime, int8 on our interpreter" if args.int8 else "float32 on onnxruntime")
          + ", each keypoint source's own threshold\n")
    print("| keypoints | descriptors | " + " | ".join(FIGURES) + " |")
    print("|---|---|" + "---:|" * len(FIGURES))
    for r in rows:
        cells = [f"{r[k]:.3f} [{r['ci'][k][0]:.3f}, {r['ci'][k][1]:.3f}] ({r[k] / base[k]:.2f}x)" if base[k]
                 else f"{r[k]:.3f}" for k in FIGURES]
        print(f"| {r['keypoints']} | {r['descriptors']} | " + " | ".join(cells) + " |")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
