"""Sub-cell localisation and teacher agreement of distilled students (zoo.distill.diagnose).

    python benchmarks/distill_diagnose.py MODEL.onnx [MODEL.onnx ...] [--teacher alike-t_192x256.onnx]

Images: the 8 reference images of ../shared/images/pairs (never trained on),
grey, resized to 192 x 256. Prints per model the top-4 sub-cell share of its 300
best detections (uniform: 0.063) and its agreement with the teacher's keypoints
(score >= 0.2) within 2 px over its 100 best; and, on the synthetic viewpoint
pairs of the same images (eval's, seed 0: warped with black fill), the share
of the 300 best detections in the warped image that lie within 4 px of the fill.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from gideon_deploy.eval.adapters import resize_image, to_grey
from gideon_deploy.eval.datasets import VIEWPOINT, read_image, synthetic_sequences
from gideon_deploy.eval.keypoints import detect_keypoints
from gideon_deploy.eval.protocol import sequence_images
from gideon_deploy.eval.runners import OrtModel
from gideon_deploy.paths import shared_dir
from gideon_deploy.zoo.distill.diagnose import subcell_share, teacher_agreement



def synthetic_source(work: Path, pairs: Path) -> Path:
    """A folder of links NAME.png -> pairs/NAME/1.png (the pairs' reference images)."""
    src = work / "synthetic_src"
    src.mkdir(parents=True, exist_ok=True)
    for d in sorted(p for p in pairs.iterdir() if p.is_dir()):
        link = src / f"{d.name}.png"
        if not link.exists():
            link.symlink_to(d / "1.png")
    return src


def border_share(model: str, pairs: Path) -> float:
    import cv2

    m = OrtModel(model)
    with tempfile.TemporaryDirectory() as d:
        seqs = [s for s in synthetic_sequences(synthetic_source(Path(d), pairs), 0).sequences if s.kind == VIEWPOINT]
        shares = []
        for seq in seqs:
            imgs, _ = sequence_images(seq, m.size)
            dist = cv2.distanceTransform((to_grey(imgs[1]) > 0).astype(np.uint8), cv2.DIST_L2, 3)
            xy = detect_keypoints(m(imgs[1]).scores, 1).xy()[:300].astype(np.int64)
            shares.append(float((dist[xy[:, 1], xy[:, 0]] < 4).mean()))
    return float(np.mean(shares))


def main() -> None:
    shared = shared_dir()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+")
    ap.add_argument("--teacher", default=str(shared / "models" / "alike-t_192x256.onnx"))
    args = ap.parse_args()
    images = [resize_image(to_grey(read_image(p)), (192, 256))
              for p in sorted((shared / "images" / "pairs").glob("*/1.png"))]
    print("| model | top-4 sub-cell share | teacher agreement | at the warp's black fill |\n|---|---:|---:|---:|")
    for m in args.models:
        print(f"| {m} | {subcell_share(m, images):.3f} | {teacher_agreement(m, args.teacher, images):.3f} | "
              f"{border_share(m, shared / 'images' / 'pairs'):.3f} |", flush=True)


if __name__ == "__main__":
    main()
