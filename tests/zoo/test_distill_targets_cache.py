"""The teacher-target cache (zoo/distill/teacher.build_targets): concurrent writers and failed writes.

Two distillations that share a cache folder (benchmarks/dnas.py --jobs 2, or two
`zoo distill` runs with the same --checkpoint cache) compute the same targets at
the same time; both must finish and leave one complete file. A stand-in teacher
(targets derived from the image) keeps the test about the cache alone.
"""
from __future__ import annotations

import threading

import numpy as np
import pytest

from gideon_deploy.zoo.distill import teacher as teacher_mod


class ImageTeacher:
    """targets(img): keypoints where the image is bright, constant 4-d descriptors at 1/8."""

    def __init__(self):
        self.calls = 0

    def targets(self, img):
        self.calls += 1
        return (img > 127).astype(np.uint8), np.ones((4, img.shape[0] // 8, img.shape[1] // 8), np.float16)


def sample(i: int) -> np.ndarray:
    return np.full((16, 16), 60 * i, np.uint8)


def test_two_runs_writing_one_cache_at_once_both_finish(tmp_path, monkeypatch):
    real_savez = np.savez
    both_written = threading.Barrier(2, timeout=30)

    def savez(f, **arrays):
        real_savez(f, **arrays)
        both_written.wait()          # both runs have written before either renames

    monkeypatch.setattr(teacher_mod.np, "savez", savez)
    cache = tmp_path / "targets-train-0123456789abcdef.npz"
    results, errors = [], []

    def run():
        try:
            results.append(teacher_mod.build_targets(ImageTeacher(), sample, 4, cache))
        except BaseException as e:  # noqa: BLE001 - the test reports any failure of either run
            errors.append(e)

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert errors == [] and len(results) == 2
    assert [p.name for p in tmp_path.iterdir()] == [cache.name]      # no temporary file left behind
    monkeypatch.undo()
    reader = ImageTeacher()
    cached = teacher_mod.build_targets(reader, sample, 4, cache)
    assert reader.calls == 0                                          # read from the cache, not recomputed
    for key in ("images", "keypoints", "descriptors"):
        np.testing.assert_array_equal(cached[key], results[0][key])
    assert cached["images"][:, 0, 0].tolist() == [0, 60, 120, 180]


def test_a_failed_write_leaves_no_file(tmp_path, monkeypatch):
    def savez(f, **arrays):
        f.write(b"partial")
        raise OSError("disk full")

    monkeypatch.setattr(teacher_mod.np, "savez", savez)
    cache = tmp_path / "targets-val-0123456789abcdef.npz"
    with pytest.raises(OSError, match="disk full"):
        teacher_mod.build_targets(ImageTeacher(), sample, 2, cache)
    assert list(tmp_path.iterdir()) == []
