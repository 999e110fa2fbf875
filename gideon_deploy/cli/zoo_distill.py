"""`gideon-deploy zoo distill --teacher T.onnx --images DIR [DIR...] [student options] -o OUT.onnx`."""
from __future__ import annotations

import sys

import click

from ..zoo.options import parse_options
from .options import COUNT, NON_NEGATIVE, UNIT_INTERVAL, as_usage_error

STUDENT_OPTIONS = ("norm", "act", "desc_dim", "blocks", "channels", "height", "width")


class _Bar:
    """A one-line progress bar on stderr: phase, bar, count, and the last losses."""

    def __init__(self) -> None:
        self.phase = None

    def __call__(self, phase: str, i: int, n: int, info: dict) -> None:
        if 0 < i < n and i % max(1, n // 200) and phase == self.phase:
            return
        if phase != self.phase and self.phase is not None:
            sys.stderr.write("\n")
        self.phase = phase
        width = 30
        filled = width * i // max(n, 1)
        extra = "  ".join(f"{k} {v:.4f}" for k, v in sorted(info.items()))
        sys.stderr.write(f"\r{phase:<24} [{'#' * filled}{'.' * (width - filled)}] {i}/{n}  {extra}")
        if i >= n:
            sys.stderr.write("\n")
            self.phase = None
        sys.stderr.flush()


def _split_dirs(values: tuple[str, ...]) -> list[str]:
    return [p for v in values for p in v.split(",") if p]


@click.command("distill")
@click.option("--teacher", required=True, help="Teacher ONNX (SuperPoint-style or ALIKE-style outputs).")
@click.option("--images", required=True, multiple=True,
              help="Folder of training photos (repeatable, or comma-separated).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Student .onnx to write.")
@click.option("--norm", help="Student norm: affine (default) or batchnorm.")
@click.option("--act", help="Student activation: relu (default) or pwl.")
@click.option("--desc-dim", help="Student descriptor size, 8..512 (default 64).")
@click.option("--blocks", help="Student body blocks (default inception,residual,inception,residual).")
@click.option("--channels", help="Student body width (default 96).")
@click.option("--height", help="Input height; must equal the teacher's (default 192).")
@click.option("--width", help="Input width; must equal the teacher's (default 256).")
@click.option("--steps", type=COUNT, default=3000, show_default=True, help="Training steps (in total, on resume).")
@click.option("--batch", type=COUNT, default=8, show_default=True, help="Samples per step.")
@click.option("--crop", type=NON_NEGATIVE, default=128, show_default=True,
              help="Square training crop in pixels (multiple of 8); 0: the full image.")
@click.option("--augs", type=COUNT, default=16, show_default=True,
              help="Augmented samples per training photo (teacher targets cached once each).")
@click.option("--val-every", type=COUNT, default=50, show_default=True,
              help="Steps between validations (scheduler epochs) and checkpoints.")
@click.option("--kp-threshold", type=UNIT_INTERVAL, default=0.005, show_default=True,
              help="Teacher keypoints: NMS survivors of the teacher heatmap at or above this score.")
@click.option("--balance", type=click.Choice(["uncertainty", "sum"]), default="uncertainty", show_default=True,
              help="Detection + descriptor loss: learned uncertainty weights (the paper) or the plain sum.")
@click.option("--warp-border", type=click.Choice(["constant", "reflect"]), default="constant", show_default=True,
              help="Fill outside a warped training photo: black (as the evaluation's viewpoint pairs) or reflected.")
@click.option("--threshold-rule", type=click.Choice(["density", "ema"]), default="density", show_default=True,
              help="Exported threshold: calibrated to the teacher's keypoints per validation frame, or the paper's EMA.")
@click.option("--lr", type=click.FloatRange(min=0, min_open=True), default=1e-3, show_default=True,
              help="AdamW learning rate at the start (the schedule lowers it).")
@click.option("--schedule", type=click.Choice(["plateau", "cosine"]), default="plateau", show_default=True,
              help="Learning rate: halved when the validation loss stalls (ReduceLROnPlateau), or a fixed "
                   "cosine decay over --steps to 1 % (validation only recorded; no resume to more steps).")
@click.option("--init", type=click.Path(dir_okay=False),
              help="Start from this trained student ONNX (same options; fine-tuning) instead of seeded weights.")
@click.option("--qat", type=click.Choice(["teacher", "self"]),
              help="Quantization-aware fine-tuning through int8 rounding, on the teacher's targets or (self, "
                   "with --init) on the start's own float32 outputs; the written weights are int8-rounded.")
@click.option("--qat-grids", type=click.Choice(["deployment", "running"]), default="deployment", show_default=True,
              help="QAT activation grids: those compile gives the start (bundled calibration photos), "
                   "or each tensor's running extremes in training.")
@click.option("--cross-view", type=click.FloatRange(min=0), default=0.0, show_default=True,
              help="Weight of the cross-view descriptor loss: the batch as pairs of two augmented views of a photo, "
                   "the student's cross-similarities trained to the teacher's (0: off).")
@click.option("--phase-shift", is_flag=True, help="Move each training crop by 0..7 more pixels per axis, so the "
                                                 "student sees every photo at every phase of its 8x8 cells.")
@click.option("--consensus", type=click.FloatRange(min=0, max=1), default=0.0, show_default=True,
              help="Train only on the teacher keypoints found again (3 px) in at least this share of the other "
                   "augmented views of their photo that see them (homographic consensus; 0: off).")
@click.option("--seed", type=NON_NEGATIVE, default=0, show_default=True, help="Seed of the student and the data.")
@click.option("--threads", type=COUNT, default=2, show_default=True, help="torch threads.")
@click.option("--checkpoint", type=click.Path(file_okay=False),
              help="Folder for the checkpoint and the cached teacher targets (resumes from it).")
@click.option("--heatmap-output", help="Teacher detector output name (default: detected).")
@click.option("--desc-output", help="Teacher descriptor output name (default: detected).")
@click.option("--arch", "arch_path", type=click.Path(dir_okay=False),
              help="Architecture JSON from `zoo search`: the student (instead of the student options).")
def distill_cmd(teacher, images, output, steps, batch, crop, augs, val_every, kp_threshold, balance, warp_border,
                threshold_rule, lr, schedule, init, qat, qat_grids, cross_view, consensus, phase_shift, seed, threads,
                checkpoint, heatmap_output, desc_output, arch_path,
                **student) -> None:
    """Distil a Gideon student from TEACHER on the CPU (the paper's losses); writes its ONNX."""
    from ..zoo.distill import DistillConfig, distill

    cfg = DistillConfig(steps=steps, batch=batch, seed=seed, crop=crop or None, augs=augs,
                        val_every=val_every, threads=threads, kp_threshold=kp_threshold,
                        balance=balance, warp_border=warp_border, threshold_rule=threshold_rule,
                        init=init, lr=lr, schedule=schedule, qat=qat, qat_grids=qat_grids,
                        cross_view=cross_view, consensus=consensus,
                        phase_shift=phase_shift)
    options = {k: student[k] for k in STUDENT_OPTIONS if student.get(k) is not None}
    as_usage_error(parse_options, "gideon", **options)
    arch = None
    if arch_path is not None:
        from ..zoo.search.space import load_arch

        if options:
            raise click.UsageError(f"--arch fixes the student: leave out "
                                   f"{', '.join('--' + k.replace('_', '-') for k in sorted(options))}")
        arch = load_arch(arch_path)
    s = distill(teacher, _split_dirs(images), output, student=options, config=cfg, checkpoint=checkpoint,
                heatmap_output=heatmap_output, desc_output=desc_output, progress=_Bar(), arch=arch)
    fig = s["figures"]
    click.echo(f"wrote {fig['path']} ({fig['bytes']:,} bytes): {fig['model']} distilled from {s['teacher']} "
               f"({s['teacher_family']} family)")
    click.echo(f"  photos {s['train_photos']} train + {s['val_photos']} validation; samples "
               f"{s['train_samples']} + {s['val_samples']}; teacher keypoints/sample "
               f"{s['teacher_keypoints_per_sample']:.1f}"
               + (f", {s['training_keypoints_per_sample']:.1f} after --consensus {consensus}" if consensus else ""))
    click.echo(f"  steps {s['steps']} ({s['steps_this_run']} this run, {s['seconds_this_run']:.0f} s)")
    if s["history"]:
        h = s["history"][-1]
        click.echo(f"  validation det {h['val_det']:.4f} desc {h['val_desc']:.4f} lr {h['lr']:.2e}")
    thr, cal = s["adaptive_threshold"], s["threshold_calibration"]
    click.echo(f"  adaptive threshold {thr:.5f} ({threshold_rule}; EMA {s['ema_threshold'] or 0:.5f}, teacher "
               f"keypoints per validation frame {cal['target_per_frame']:.1f}, kept at the calibrated one "
               f"{cal['kept_per_frame']:.1f})" if thr is not None else "  adaptive threshold: none")
