"""Do a detector's keypoints move with the image? Integer shifts of 1..8 pixels (docs/distill.md).

    python benchmarks/shift_equivariance.py [--models gideon,alike-t] [--gideon FILE] [--json OUT.json]

The test of gideon_deploy/eval/shift.py: a cell detector decides where in its
8 x 8 cell a keypoint sits from features sampled every 8 pixels, so a shift by
a multiple of 8 keeps every cell's phase and any other shift changes it.

Photos: the held-out photos of benchmarks/eval_large.py --held-out (17 photos
no bundled student trained on), grey, resized to (H + 8) x (W + 8) and cut at
(dy, dx) to the model's 192 x 256 (eval.shift.shifted_crops). Detections: the
best 1000 after NMS 4 and border 4, at the model's threshold (its metadata, or
else the EMA over the photo's crops, as eval's per-sequence rule).

Figures per shift d in 1..8: eval.shift.shift_agreement within 1 px, 3 px and
at the same pixel, each the pair-weighted mean over photos and both directions
((0, d) and (d, 0)) with the 95 % cluster-bootstrap interval (eval.bootstrap,
clusters = photos, seed 0). A shift-equivariant detector scores the same for
every d; a cell detector that does not resolve its cells scores high only at
d = 8.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from gideon_deploy import imageio
from gideon_deploy.eval.bootstrap import mean_ci
from gideon_deploy.eval.datasets import list_photos
from gideon_deploy.eval.keypoints import detect_keypoints
from gideon_deploy.eval.protocol import sequence_level
from gideon_deploy.eval.runners import OrtModel
from gideon_deploy.eval.shift import shift_agreement, shifted_crops

sys.path.insert(0, str(Path(__file__).resolve().parent))
from eval_large import MODELS, photo_sources  # noqa: E402

SHIFTS = tuple(range(1, 9))
DISTANCES = {"within_1px": 1.0, "within_3px": 3.0, "same_pixel": 0.0}


def detections(model: OrtModel, images: dict) -> dict[tuple[int, int], np.ndarray]:
    """Keypoints (x, y) of every crop at eval's threshold rule (eval.protocol.sequence_level)."""
    keys = list(images)
    frames = [model(images[k]) for k in keys]
    levels = sequence_level(frames, "adaptive", model.metadata_threshold)
    return {k: detect_keypoints(f.scores, level).xy() for k, f, level in zip(keys, frames, levels)}


def measure(path: Path, photos: list[Path]) -> dict:
    model = OrtModel(path)
    rows: dict[int, list] = {d: [] for d in SHIFTS}
    for i, photo in enumerate(photos):
        grey = imageio.to_gray(imageio.read_image(photo))
        dets = detections(model, shifted_crops(grey, model.size, SHIFTS))
        for d in SHIFTS:
            for shift in ((0, d), (d, 0)):
                s = [shift_agreement(dets[(0, 0)], dets[shift], shift, model.size, r) for r in DISTANCES.values()]
                if s[0] is not None:
                    rows[d].append((i, *s))
    out = {}
    for d, r in rows.items():
        a = np.array(r, np.float64)
        clusters = a[:, 0].astype(int)
        out[d] = {"comparisons": len(a)}
        for k, name in enumerate(DISTANCES, start=1):
            out[d][name] = float(a[:, k].mean())
            out[d][name + "_ci"] = mean_ci(a[:, k], clusters)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="gideon,alike-t")
    ap.add_argument("--gideon", help="another Gideon ONNX in place of the bundled one")
    ap.add_argument("--json", help="write the figures here")
    args = ap.parse_args()
    models = dict(MODELS)
    if args.gideon:
        models["gideon"] = Path(args.gideon)
    photos = list_photos(photo_sources(True))
    t0 = time.time()
    result = {}
    for name in args.models.split(","):
        if not models[name].is_file():
            print(f"{models[name]}: missing (../shared/models?)", file=sys.stderr)
            return 2
        result[name] = measure(models[name], photos)
    print(f"{len(photos)} held-out photos; shift d pixels along x and along y; reference points expected "
          f"inside the shifted crop, share with a detection within 1 px [95 % CI] / within 3 px / at the same "
          f"pixel\n")
    names = list(result)
    print("| d | " + " | ".join(names) + " |")
    print("|---:|" + "---|" * len(names))
    for d in SHIFTS:
        cells = []
        for n in names:
            r = result[n][d]
            lo, hi = r["within_1px_ci"] or (float("nan"), float("nan"))
            cells.append(f"{r['within_1px']:.3f} [{lo:.3f}, {hi:.3f}] / {r['within_3px']:.3f} / "
                         f"{r['same_pixel']:.3f}")
        print(f"| {d} | " + " | ".join(cells) + " |")
    print(f"\ntime: {time.time() - t0:.0f} s")
    if args.json:
        Path(args.json).write_text(json.dumps({n: {str(d): v for d, v in r.items()} for n, r in result.items()},
                                              indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
