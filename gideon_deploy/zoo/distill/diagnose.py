"""Diagnostics of a distilled student: does it localise inside its cells, and does it find the teacher's points?

Both take grey uint8 images of the model's input size and run the models on
onnxruntime (eval.runners.OrtModel); detections are the post-processing's
(eval.keypoints.detect_keypoints: NMS radius 4, border 4, ranked by score) at
the lowest nonzero level, so only the ranking matters, not a threshold.

- ``subcell_share(model, images, top=300, k=4)``: of the ``top`` best detections
  per image, the share that falls on the ``k`` most frequent of the 64 positions
  (y mod 8, x mod 8) inside an 8 x 8 cell. A detector that localises spreads them
  (uniform: k/64 = 0.063); one that has only learnt which cell holds a point puts
  them on a few fixed positions (a lattice), which repeat under an illumination
  change and fail under a viewpoint change.
- ``teacher_agreement(student, teacher, images, top=100, radius=2, threshold=0.2)``:
  the share of the student's ``top`` best detections that lie within ``radius``
  pixels (Chebyshev) of a teacher keypoint (zoo.distill.teacher: the teacher
  heatmap's NMS survivors scoring at least ``threshold``), averaged over images.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ...eval.keypoints import detect_keypoints
from ...eval.runners import OrtModel
from .teacher import CELL, Teacher


def _best(model: OrtModel, img: np.ndarray, top: int) -> np.ndarray:
    """Integer (x, y) of the ``top`` best detections."""
    return detect_keypoints(model(img).scores, 1).xy()[:top].astype(np.int64)


def subcell_share(model: str | Path, images: list[np.ndarray], top: int = 300, k: int = 4) -> float:
    m = OrtModel(model)
    counts = np.zeros(CELL * CELL, np.int64)
    for img in images:
        xy = _best(m, img, top)
        np.add.at(counts, (xy[:, 1] % CELL) * CELL + xy[:, 0] % CELL, 1)
    total = int(counts.sum())
    return 0.0 if total == 0 else float(np.sort(counts)[-k:].sum()) / total


def teacher_agreement(student: str | Path, teacher: str | Path | Teacher, images: list[np.ndarray],
                      top: int = 100, radius: int = 2, threshold: float = 0.2) -> float:
    t = teacher if isinstance(teacher, Teacher) else Teacher(teacher, threshold=threshold)
    m = OrtModel(student)
    shares = []
    for img in images:
        keys = t.targets(img)[0].astype(bool)
        near = np.zeros_like(keys)
        h, w = keys.shape
        padded = np.pad(keys, radius)
        for dy in range(2 * radius + 1):
            for dx in range(2 * radius + 1):
                near |= padded[dy:dy + h, dx:dx + w]
        xy = _best(m, img, top)
        if len(xy):
            shares.append(float(near[xy[:, 1], xy[:, 0]].mean()))
    return float(np.mean(shares)) if shares else 0.0
