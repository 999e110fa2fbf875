"""The teacher: any keypoint ONNX on onnxruntime, turned into cached distillation targets.

The output layout is found by eval.adapters (SuperPoint-style: 65-channel cells or a
full-resolution heatmap with descriptors at 1/8; ALIKE-style: a full-resolution
score map and full-resolution descriptors); the image is fed as eval feeds it
(eval.adapters.prepare_input: grey replicated to RGB for 3-channel models, twice
for 2-channel ones). Per augmented sample the targets are:

- ``keypoints``: H x W uint8, 1 at the teacher heatmap's NMS survivors (radius 4,
  eval.keypoints.nms_mask, the post-processing's tie rule) scoring >= the
  threshold (0.005, the paper's, by default; ``--kp-threshold``);
- ``descriptors``: the teacher descriptors on the student's 1/8 grid, float16,
  L2-normalised. A map of cell c < 8 (ALIKE: c = 1) is average-pooled over
  (8/c) x (8/c) blocks (the mean descriptor of each 8 x 8 cell) and renormalised;
  a map already at 1/8 is only renormalised.

``build_targets`` computes them once for a list of samples and caches them in an
.npz named by a hash of the teacher file, the photos and the augmentation
settings, so a resumed or repeated run reuses them. The file is written under a
name of its own in the same folder and renamed into place, so runs that share a
cache folder and compute the same targets at once each finish (the last rename
wins, with the same bytes) and no reader sees a partial file.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Callable

import numpy as np

from ...errors import BadInputError, UnsupportedModelError
from ...eval.adapters import decode_heatmap, descriptor_map
from ...eval.keypoints import fixed_point_scores, nms_mask, threshold_level
from ...eval.runners import OrtModel

DETECTION_THRESHOLD = 0.005
NMS_RADIUS = 4
CELL = 8
CACHE_VERSION = 1


class Teacher:
    """A teacher ONNX model: grey uint8 image (its input size) -> (keypoints, 1/8 descriptors)."""

    def __init__(self, path: str | Path, heatmap_output: str | None = None, desc_output: str | None = None,
                 threshold: float = DETECTION_THRESHOLD):
        self.path = Path(path)
        if not 0.0 < threshold < 1.0:
            raise BadInputError(f"--kp-threshold {threshold}: the teacher keypoint threshold must lie in (0, 1)")
        self.threshold = float(threshold)
        if not self.path.is_file():
            raise BadInputError(f"--teacher {path}: no such file")
        self.model = OrtModel(self.path, heatmap_output=heatmap_output, desc_output=desc_output)
        self.size = self.model.size

    def targets(self, grey: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if grey.shape != self.size:
            raise BadInputError(f"teacher {self.path.name} takes {self.size[0]}x{self.size[1]}, the sample is "
                                f"{grey.shape[0]}x{grey.shape[1]}: give the student --height/--width of the teacher")
        outs = self.model.outputs(grey)
        smap = fixed_point_scores(decode_heatmap(self.model.layout, outs))
        keep = nms_mask(smap.levels, NMS_RADIUS, floor_level=smap.offset)
        keep &= smap.levels >= threshold_level(self.threshold, smap)
        desc = pool_descriptors(np.asarray(descriptor_map(self.model.layout, outs), np.float64),
                                self.model.layout.cell, self.path.name)
        return keep.astype(np.uint8), desc.astype(np.float16)

    @property
    def family(self) -> str:
        """superpoint or alike (runs the teacher once on a blank image if it has not run yet)."""
        if self.model.layout is None:
            self.model.outputs(np.zeros(self.size, np.uint8))
        return self.model.layout.family


def pool_descriptors(desc: np.ndarray, cell: int, name: str = "teacher") -> np.ndarray:
    """D x h x w descriptors of cell ``cell`` -> D x H/8 x W/8, mean-pooled and L2-normalised."""
    if cell > CELL or CELL % cell:
        raise UnsupportedModelError(f"{name}: descriptors at 1/{cell} resolution; distillation needs 1/8 "
                                    "or a finer map whose cell divides 8")
    f = CELL // cell
    d, h, w = desc.shape
    if h % f or w % f:
        raise UnsupportedModelError(f"{name}: descriptor map {h}x{w} does not tile into {f}x{f} blocks")
    pooled = desc.reshape(d, h // f, f, w // f, f).mean(axis=(2, 4))
    norm = np.sqrt((pooled ** 2).sum(axis=0, keepdims=True))
    return pooled / np.maximum(norm, 1e-12)


def cache_key(teacher: Path, photos: list[Path], settings: dict) -> str:
    h = hashlib.sha256()
    h.update(teacher.read_bytes())
    for p in photos:
        h.update(str(p.resolve()).encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    h.update(json.dumps({"version": CACHE_VERSION, **settings}, sort_keys=True).encode())
    return h.hexdigest()[:16]


def build_targets(teacher: Teacher, make_sample: Callable[[int], np.ndarray], n: int, cache: Path | None,
                  progress: Callable[[int, int], None] | None = None) -> dict[str, np.ndarray]:
    """images (n x H x W uint8), keypoints (n x H x W uint8), descriptors (n x D x H/8 x W/8 float16)."""
    if cache is not None and cache.is_file():
        with np.load(cache) as z:
            return {k: z[k] for k in ("images", "keypoints", "descriptors")}
    images, kps, descs = [], [], []
    for i in range(n):
        img = make_sample(i)
        k, d = teacher.targets(img)
        images.append(img)
        kps.append(k)
        descs.append(d)
        if progress:
            progress(i + 1, n)
    out = {"images": np.stack(images), "keypoints": np.stack(kps), "descriptors": np.stack(descs)}
    if cache is not None:
        cache.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache.parent, prefix=cache.name + ".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **out)
            os.chmod(tmp, 0o644)          # mkstemp's 0600 would hide the cache from other users
            os.replace(tmp, cache)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    return out
