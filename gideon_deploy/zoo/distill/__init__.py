"""Distillation of a Gideon student from a teacher ONNX (the paper's section 2), see docs/distill.md.

API:
- ``distill(teacher, images, output, *, student=None, config=None, checkpoint=None, progress=None) -> dict``:
  train (or resume) and write the student ONNX with its adaptive threshold in the
  metadata; returns a summary (steps, seconds, validation history, threshold, figures).
- ``pretrained_path()`` / ``export_pretrained(output, **options)``: the bundled
  distilled default model (zoo/weights/gideon_default.onnx).
- Losses and the EMA threshold: ``losses``; augmentation: ``augment``; teacher
  targets: ``teacher``; the loop: ``train``.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

from ...errors import BadInputError
from .pretrained import export_pretrained, pretrained_path
from .train import DistillConfig, Progress

__all__ = ["DistillConfig", "distill", "export_pretrained", "pretrained_path", "student_onnx"]

MIN_THRESHOLD = 2.0 ** -16


def student_onnx(module, options: dict[str, Any], adaptive_threshold: float | None,
                 provenance: dict[str, Any], arch=None) -> tuple[bytes, dict]:
    """ONNX bytes of a trained student: the zoo's export plus ``weights``/``distill`` metadata
    (``arch``: a searched architecture, space.Arch, exported by zoo/search/archnet.py)."""
    import onnx

    from .. import onnx_model
    from ..onnx_export import set_metadata

    thr = None if adaptive_threshold is None else max(MIN_THRESHOLD, float(adaptive_threshold))
    if arch is not None:
        from ..search.archnet import arch_metadata, arch_onnx
        from ..stats import activation_figures, conv_figures

        meta = arch_metadata(arch, "trained")
        if thr is not None:
            meta["adaptive_threshold"] = repr(thr)
        data = arch_onnx(arch, module, meta)
        fig = {"model": "gideon-arch", "height": arch.height, "width": arch.width,
               **conv_figures(module, arch.height, arch.width), **activation_figures(onnx.load_from_string(data))}
    else:
        data, fig = onnx_model("gideon", module=module, adaptive_threshold=thr, **options)
    model = onnx.load_from_string(data)
    meta = {p.key: p.value for p in model.metadata_props}
    meta["weights"] = f"distilled from {provenance['teacher']}"
    meta["distill"] = json.dumps(provenance, sort_keys=True)
    set_metadata(model, meta)
    return model.SerializeToString(), fig


def distill(teacher: str | Path, images: list[str | Path], output: str | Path, *,
            student: dict[str, Any] | None = None, config: DistillConfig | None = None,
            checkpoint: str | Path | None = None, heatmap_output: str | None = None,
            desc_output: str | None = None, progress: Progress | None = None,
            cache: str | Path | None = None, arch=None) -> dict:
    """Distil a Gideon (options ``student``, as for zoo export) from ``teacher``; write ``output``.

    ``checkpoint``: folder of the resumable checkpoint and (unless ``cache`` is
    given) of the cached teacher targets; without either the targets are cached
    in ``gideon-distill-cache`` in the temp directory and nothing is checkpointed.
    ``arch``: a searched architecture (zoo/search/space.Arch, from ``zoo search``) as the student;
    then ``student`` may only hold the seed.
    """
    from ...fileio import check_output_path, write_atomically
    from ..options import parse_options
    from .teacher import Teacher
    from .train import run_training

    from ...imageio import optional_import

    optional_import("cv2", "eval", "the distillation (its augmentation warps with OpenCV)")
    if not images:
        raise BadInputError("--images: give at least one folder of training photos")
    check_output_path(output)
    options = {k: v for k, v in (student or {}).items() if v is not None}
    if "weights" in options:
        raise BadInputError("--weights: distillation starts from the seeded student; leave it out")
    if arch is not None and set(options) - {"seed"}:
        raise BadInputError(f"--arch: the architecture file fixes the student; leave out "
                            f"{', '.join('--' + k.replace('_', '-') for k in sorted(set(options) - {'seed'}))}")
    parse_options("gideon", **options)
    cfg = config or DistillConfig()
    options.setdefault("seed", cfg.seed)
    cfg.student = options
    cfg.arch = None if arch is None else arch.to_json()
    if cfg.steps < 1 or cfg.batch < 1:
        raise BadInputError(f"--steps {cfg.steps} / --batch {cfg.batch}: both must be positive")
    t = Teacher(teacher, heatmap_output, desc_output, cfg.kp_threshold)
    folder = None if checkpoint is None else Path(checkpoint)
    targets = Path(cache) if cache is not None else folder or Path(tempfile.gettempdir()) / "gideon-distill-cache"
    trainer, summary = run_training(t, images, cfg, folder, progress, targets)
    provenance = {"teacher": t.path.name, "images": sorted(Path(d).name for d in images),
                  "steps": summary["steps"], "batch": cfg.batch, "crop": cfg.crop, "seed": cfg.seed,
                  "augs": cfg.augs, "kp_threshold": cfg.kp_threshold, "balance": cfg.balance, "lr": cfg.lr,
                  "warp_border": cfg.warp_border, "threshold_rule": cfg.threshold_rule,
                  "threshold_calibration": summary["threshold_calibration"], "ema_threshold": summary["ema_threshold"]}
    if summary["init"] is not None:
        provenance["init"] = summary["init"]
    if cfg.schedule != "plateau":
        provenance["schedule"] = cfg.schedule
    if cfg.cross_view:
        provenance["cross_view"] = cfg.cross_view
    if cfg.phase_shift:
        provenance["phase_shift"] = True
    if cfg.consensus:
        provenance["consensus"] = cfg.consensus
        provenance["training_keypoints_per_sample"] = round(summary["training_keypoints_per_sample"], 2)
    if cfg.qat is not None:
        provenance["qat"] = cfg.qat
        provenance["qat_grids"] = cfg.qat_grids
    data, fig = student_onnx(trainer.model, options, summary["adaptive_threshold"], provenance, arch)
    fig["path"] = str(write_atomically(output, data))
    fig["bytes"] = len(data)
    summary["figures"] = fig
    summary["teacher"] = t.path.name
    summary["teacher_family"] = t.family
    return summary
