"""The evaluation loop: frames -> ranked detections -> per-pair metrics -> the table's four numbers.

An extractor maps a model-sized image to a ``Frame`` (score levels and a
descriptor map) or directly to ``Detections`` (ORB). For every sequence the
images are resized to the model size (homographies adjusted), the threshold
level is fixed or adaptive (see keypoints.py), and each pair (1, k) gives a
repeatability (best 300 shared-view points) and a correctness (best 1000).
The table's numbers are means over the pairs of each kind; a kind with no
pair is ``None``. Descriptor spread is the mean over frames (best 1000
points of each frame) of the measured std, with its ratio to 1/sqrt(D).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .adapters import adjust_homography, resize_image
from .datasets import ILLUMINATION, VIEWPOINT, Dataset, Sequence
from .keypoints import (Keypoints, ScoreMap, adaptive_level, detect_keypoints, sample_descriptors,
                        threshold_level)
from .metrics import (CORRECT_KEEP, REPEAT_KEEP, correctness, descriptor_spread, repeatability,
                      shared_view_mask)


@dataclass(frozen=True)
class Frame:
    """One image's network output in post-processing form."""

    scores: ScoreMap
    descriptors: np.ndarray   # D x h x w, float or integer (q - zero_point)


@dataclass(frozen=True)
class Detections:
    """Ranked keypoints (best first) with their descriptors."""

    xy: np.ndarray            # N x 2 float64 (x, y)
    desc: np.ndarray          # N x D float32 (L2-normalised) or N x B uint8 (binary)
    metric: str = "l2"

    def take(self, index) -> "Detections":
        return Detections(self.xy[index], self.desc[index], self.metric)

    def __len__(self) -> int:
        return int(self.xy.shape[0])


@dataclass(frozen=True)
class PairResult:
    sequence: str
    kind: str
    index: int
    repeatability: float
    correct: bool
    corner_error: float
    points: tuple[int, int]
    matches: int


def frame_detections(frame: Frame, min_level: int, shape: tuple[int, int]) -> Detections:
    kps: Keypoints = detect_keypoints(frame.scores, min_level)
    desc = sample_descriptors(frame.descriptors, kps, shape)
    return Detections(kps.xy(), desc)


def evaluate_pair(det1: Detections, det2: Detections, H: np.ndarray, shape: tuple[int, int],
                  sequence: str = "", kind: str = "", index: int = 0) -> PairResult:
    """Both metrics for one pair of model-sized images of the same shape."""
    s1 = det1.take(shared_view_mask(det1.xy, H, shape))
    s2 = det2.take(shared_view_mask(det2.xy, np.linalg.inv(H), shape))
    rep = repeatability(s1.xy[:REPEAT_KEEP], s2.xy[:REPEAT_KEEP], H)
    c1, c2 = s1.take(slice(0, CORRECT_KEEP)), s2.take(slice(0, CORRECT_KEEP))
    cor = correctness(c1.xy, c1.desc, c2.xy, c2.desc, H, shape, metric=det1.metric)
    return PairResult(sequence, kind, index, rep.score, cor.correct, cor.error,
                      (len(s1), len(s2)), cor.matches)


def sequence_level(frames: list[Frame], threshold, metadata_threshold: float | None) -> list[int]:
    """The level threshold of each frame: fixed, the model's trained one, or the sequence EMA."""
    if threshold == "adaptive" and metadata_threshold is None:
        level = adaptive_level(f.scores.levels for f in frames)
        return [level] * len(frames)
    t = metadata_threshold if threshold == "adaptive" else float(threshold)
    return [threshold_level(t, f.scores) for f in frames]


def sequence_images(seq: Sequence, size: tuple[int, int]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The sequence's images resized to ``size`` and its homographies adjusted to match."""
    imgs = seq.images()
    ref_shape = imgs[0].shape[:2]
    hs = [adjust_homography(H, ref_shape, img.shape[:2], size)
          for H, img in zip(seq.homographies, imgs[1:])]
    return [resize_image(img, size) for img in imgs], hs


@dataclass
class Run:
    """Per-pair results, descriptor spread and timing of one evaluated variant."""

    pairs: list[PairResult]
    spreads: list[tuple[int, float]]
    seconds: float
    frames: int

    def summary(self) -> dict:
        out: dict = {}
        for kind, key in ((ILLUMINATION, "i"), (VIEWPOINT, "v")):
            sel = [p for p in self.pairs if p.kind == kind]
            out[f"rep_{key}"] = float(np.mean([p.repeatability for p in sel])) if sel else None
            out[f"cor_{key}"] = float(np.mean([p.correct for p in sel])) if sel else None
            out[f"pairs_{key}"] = len(sel)
        if self.spreads:
            dim = self.spreads[0][0]
            measured = float(np.mean([s for _, s in self.spreads]))
            out["desc_dim"] = dim
            out["desc_std"] = measured
            out["desc_std_theory"] = 1.0 / float(np.sqrt(dim))
            out["desc_std_ratio"] = measured * float(np.sqrt(dim))
        out["seconds"] = round(self.seconds, 3)
        out["ms_per_frame"] = round(1000.0 * self.seconds / max(self.frames, 1), 1)
        return out


def run_models(dataset: Dataset, size: tuple[int, int], extract: Callable[[np.ndarray], Frame],
               threshold, metadata_threshold: float | None = None,
               progress: Callable[[str], None] | None = None) -> Run:
    """Evaluate a network variant (an extractor of Frames) over a dataset."""
    start = time.perf_counter()
    pairs, spreads, nframes = [], [], 0
    for seq in dataset.sequences:
        imgs, hs = sequence_images(seq, size)
        frames = [extract(img) for img in imgs]
        nframes += len(frames)
        levels = sequence_level(frames, threshold, metadata_threshold)
        dets = [frame_detections(f, lv, size) for f, lv in zip(frames, levels)]
        spreads += _spreads(dets)
        for k, H, det in zip(seq.indices, hs, dets[1:]):
            pairs.append(evaluate_pair(dets[0], det, H, size, seq.name, seq.kind, k))
        if progress:
            progress(seq.name)
    return Run(pairs, spreads, time.perf_counter() - start, nframes)


def run_detector(dataset: Dataset, size: tuple[int, int],
                 detect: Callable[[np.ndarray], Detections]) -> Run:
    """Evaluate a classical detector that gives Detections directly (ORB)."""
    start = time.perf_counter()
    pairs, nframes = [], 0
    for seq in dataset.sequences:
        imgs, hs = sequence_images(seq, size)
        dets = [detect(img) for img in imgs]
        nframes += len(dets)
        for k, H, det in zip(seq.indices, hs, dets[1:]):
            pairs.append(evaluate_pair(dets[0], det, H, size, seq.name, seq.kind, k))
    return Run(pairs, [], time.perf_counter() - start, nframes)


def _spreads(dets: list[Detections]) -> list[tuple[int, float]]:
    out = []
    for d in dets:
        if len(d) >= 2:
            s = descriptor_spread(d.desc[:CORRECT_KEEP])
            out.append((s.dim, s.measured))
    return out
