"""The distillation loop: seeded batches, AdamW, clipping, ReduceLROnPlateau, checkpoints, ONNX export.

- Photos: every image file of the given folders, sorted by path; every 10th
  (index % 10 == 9) is held out as the validation split (at least one).
- Samples: ``augs`` augmented samples per training photo and 2 per validation
  photo (augment.augmented_sample, generator ``default_rng([seed, i, j])``, i the
  photo's index in the sorted list); the teacher's targets are computed once
  for each and cached (teacher.build_targets).
- Start: the seeded student, or (``init``) the weights of a trained student
  ONNX of the same options (warmstart.py, a fine-tuning; recorded in the summary).
- Step s draws its batch with ``default_rng([seed, 1, s])``: ``batch`` samples
  uniformly with replacement, each with a random grid-aligned square crop
  (``crop`` pixels, default 128) and one of the 8 symmetries of the square
  (augment.random_transform), applied to image and targets alike; with
  ``phase_shift`` the crop also moves 0..7 px off the 8-pixel grid. Because the
  batch depends only on (seed, step), a resumed run draws the same batches.
- Loss: uncertainty-weighted focal + relational KL (losses.py), or with
  ``balance="sum"`` their plain sum (the learned weights then stay at 1); AdamW (lr 1e-3,
  weight decay 1e-4; none on the two log-variances), gradient norm clipped at
  5.0 (student and weights together). Every ``val_every`` steps (one "epoch" of
  the scheduler) the plain sum of the two losses on the validation samples at
  full size, in eval mode, drives ReduceLROnPlateau (factor 0.5, patience 5),
  and a checkpoint is written (``checkpoint.pt`` in the checkpoint folder,
  atomically) if a folder was given. A run started with an existing checkpoint
  of the same configuration resumes from it (``steps`` may be raised).
- ``schedule="cosine"`` replaces the plateau rule by a fixed decay that no
  validation noise can move: step s (0-based) trains at
  ``lr_s = lr * (f + (1 - f) * (1 + cos(pi * s / steps)) / 2)``, f = COSINE_FLOOR,
  from ``lr`` at the first step down to ``f * lr``; validation is then only
  recorded. The decay depends on ``steps``, so with it ``steps`` is part of the
  checkpoint's key (a longer run starts afresh).
- ``cross_view`` W > 0 (losses.cross_relational_kl): the batch is drawn as
  batch/2 pairs, two different augmented samples of one photo under the same
  crop window and symmetry (draw_pair_batch), and W times the cross-view
  relational KL of each pair is added to the loss (outside the uncertainty
  weights). Validation stays the within-image losses.
- ``consensus`` tau > 0 (consensus.py): the training pool's teacher keypoints are
  filtered to those found again in at least tau of the photo's other views that
  see them; the views' maps are replayed from the samples' generators
  (sample_maps). Validation, the threshold calibration and the descriptors keep
  the teacher's own targets.
- ``qat`` (qat.py): the student trains through the int8 rounding; "teacher"
  keeps these losses, "self" replaces them by the cell KL of the logits and the
  relational KL of the descriptors against a frozen float32 copy of the start
  (``init``), in training and validation; at the end the rounded weights are
  written back (Trainer.finish). The grids' state is in the checkpoint.
- The adaptive threshold: losses.AdaptiveThreshold over every training image's
  student heatmap (the paper's EMA); at the end, by default (``threshold_rule=
  "density"``), the threshold calibrated on the validation samples to the
  teacher's keypoint density (threshold.py) replaces it in the exported
  metadata ``adaptive_threshold``; the summary holds both.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...errors import BadInputError
from ...eval.datasets import list_images, read_image
from .augment import augmented_sample, augmented_view, random_transform
from .teacher import DETECTION_THRESHOLD, Teacher, build_targets, cache_key
from .threshold import RULES, calibrated_threshold
from .warmstart import file_digest, load_student_onnx

VAL_EVERY_N = 10
VAL_AUGS = 2
CHECKPOINT = "checkpoint.pt"
BALANCES = ("uncertainty", "sum")
SCHEDULES = ("plateau", "cosine")
COSINE_FLOOR = 0.01


def cosine_lr(lr: float, step: int, steps: int) -> float:
    """The learning rate of 0-based step ``step`` of ``steps`` under schedule="cosine"."""
    import math

    t = min(max(step, 0), steps) / max(steps, 1)
    return lr * (COSINE_FLOOR + (1.0 - COSINE_FLOOR) * 0.5 * (1.0 + math.cos(math.pi * t)))


@dataclass
class DistillConfig:
    steps: int = 3000
    batch: int = 8
    seed: int = 0
    crop: int | None = 128
    augs: int = 16
    lr: float = 1e-3
    weight_decay: float = 1e-4
    clip: float = 5.0
    val_every: int = 50
    patience: int = 5
    factor: float = 0.5
    schedule: str = "plateau"               # or "cosine": a fixed decay over ``steps`` (module docstring)
    threads: int = 2
    kp_threshold: float = DETECTION_THRESHOLD
    balance: str = "uncertainty"
    warp_border: str = "constant"
    threshold_rule: str = "density"
    init: str | None = None
    qat: str | None = None                  # quantization-aware fine-tuning (qat.py): "teacher" or "self"
    qat_grids: str = "deployment"           # its activation grids: compile's on the start, or "running" extremes
    cross_view: float = 0.0                 # weight of the cross-view descriptor loss (0: off; pairs of views)
    consensus: float = 0.0                  # keep teacher keypoints repeated in this share of views (0: off)
    phase_shift: bool = False               # crops at every phase of the 8 x 8 cells (augment.random_transform)
    student: dict[str, Any] = field(default_factory=dict)
    arch: dict[str, Any] | None = None      # an architecture JSON (zoo search): the student instead of Gideon


def split_photos(dirs: list[str | Path]) -> tuple[list[Path], list[int], list[int]]:
    photos = sorted({p.resolve() for d in dirs for p in list_images(d)})
    if len(photos) < 2:
        raise BadInputError(f"--images {', '.join(map(str, dirs))}: need at least 2 photos (one is held out)")
    val = [i for i in range(len(photos)) if i % VAL_EVERY_N == VAL_EVERY_N - 1] or [len(photos) - 1]
    train = [i for i in range(len(photos)) if i not in val]
    return photos, train, val


def make_pool(teacher: Teacher, photos: list[Path], idx: list[int], augs: int, seed: int, cache_dir: Path | None,
              tag: str, progress=None, border: str = "constant") -> dict[str, np.ndarray]:
    pairs = [(i, j) for i in idx for j in range(augs)]
    loaded: dict[int, np.ndarray] = {}

    def sample(k: int) -> np.ndarray:
        i, j = pairs[k]
        if i not in loaded:
            loaded.clear()
            loaded[i] = read_image(photos[i])
        return augmented_sample(loaded[i], np.random.default_rng([seed, i, j]), teacher.size, border)

    settings = {"augs": augs, "seed": seed, "tag": tag, "size": list(teacher.size), "threshold": teacher.threshold}
    if border != "reflect":      # the earlier recipe keeps its cache names
        settings["warp_border"] = border
    key = cache_key(teacher.path, [photos[i] for i in idx], settings)
    cache = None if cache_dir is None else cache_dir / f"targets-{tag}-{key}.npz"
    return build_targets(teacher, sample, len(pairs), cache, progress)


def sample_maps(photos: list[Path], idx: list[int], augs: int, seed: int, size: tuple[int, int],
                border: str = "constant") -> np.ndarray:
    """(len(idx) * augs) x 3 x 3: make_pool's samples' maps from the base square (augment.augmented_view).

    Replays each sample's generator, so the maps belong to the cached images without storing them."""
    maps = []
    for i in idx:
        img = read_image(photos[i])
        maps += [augmented_view(img, np.random.default_rng([seed, i, j]), size, border)[1] for j in range(augs)]
    return np.stack(maps)


def keypoints_per_sample(pool: dict[str, np.ndarray]) -> float:
    """Mean count of keypoint targets per sample of a pool."""
    return float(pool["keypoints"].reshape(len(pool["images"]), -1).sum(1).mean())


def draw_batch(pool: dict[str, np.ndarray], rng: np.random.Generator, batch: int, crop: int | None,
               phase: bool = False):
    size = pool["images"].shape[1:]
    drawn = []
    for _ in range(batch):
        k = int(rng.integers(0, len(pool["images"])))
        drawn.append((k, random_transform(rng, size, crop, phase)))
    return batch_tensors(pool, drawn)


def batch_tensors(pool: dict[str, np.ndarray], drawn: list) -> tuple:
    """(images B x 1 x h x w in [0, 1], keypoints, teacher descriptors) of the (sample, Transform) list."""
    import torch

    def take(name: str, cell: int = 1) -> np.ndarray:
        return np.stack([t.apply(pool[name][k], cell=cell) for k, t in drawn]).astype(np.float32)

    x = torch.from_numpy(take("images")[:, None] / np.float32(255.0))
    return x, torch.from_numpy(take("keypoints")), torch.from_numpy(take("descriptors", cell=8))


def draw_pair_batch(pool: dict[str, np.ndarray], rng: np.random.Generator, batch: int, crop: int | None,
                    augs: int, phase: bool = False):
    """draw_batch as batch/2 pairs [a0, b0, a1, b1, ...]: two samples of one photo, one crop window and symmetry.

    Sample k of the pool is augmentation k % augs of photo k // augs (make_pool's order); its partner is
    another augmentation of the same photo, uniformly."""
    size = pool["images"].shape[1:]
    drawn = []
    for _ in range(batch // 2):
        k = int(rng.integers(0, len(pool["images"])))
        j = (k % augs + 1 + int(rng.integers(0, augs - 1))) % augs
        t = random_transform(rng, size, crop, phase)
        drawn += [(k, t), (k - k % augs + j, t)]
    return batch_tensors(pool, drawn)


def teacher_losses(out, kp, tdesc):
    """(det, desc, heatmap) of the student's outputs ``out`` against the teacher's targets."""
    from ..gideon import heatmap_from_logits
    from .losses import focal_loss, relational_kl

    heat = heatmap_from_logits(out.logits)
    return focal_loss(heat, kp), relational_kl(out.descriptors, tdesc), heat


def batch_losses(model, x, kp, tdesc):
    return teacher_losses(model.forward_train(x), kp, tdesc)


def cross_view_losses(model, x, kp, tdesc):
    """(det, desc, heatmap, cross): batch_losses plus the cross-view KL of the pairs (2m, 2m + 1)."""
    from .losses import cross_relational_kl

    out = model.forward_train(x)
    d = out.descriptors
    # before the teacher losses, as when the bundled model was trained: the graph's order fixes the last bits
    cross = cross_relational_kl(d[0::2], d[1::2], tdesc[0::2], tdesc[1::2])
    return (*teacher_losses(out, kp, tdesc), cross)


def self_losses(model, reference, x):
    """QAT against the float32 start: cell KL of the detector logits, relational KL of the descriptors."""
    import torch

    from ..gideon import heatmap_from_logits
    from .losses import cell_kl, relational_kl

    with torch.no_grad():
        ref = reference.forward_train(x)
    out = model.forward_train(x)
    return cell_kl(out.logits, ref.logits), relational_kl(out.descriptors, ref.descriptors), \
        heatmap_from_logits(out.logits)


def step_losses(model, reference, x, kp, tdesc):
    """(det, desc, heatmap): against the teacher's targets, or with a QAT ``reference`` against its outputs."""
    return batch_losses(model, x, kp, tdesc) if reference is None else self_losses(model, reference, x)


def validate(model, pool: dict[str, np.ndarray], chunk: int = 4, reference=None) -> tuple[float, float]:
    """Mean detector and descriptor losses on ``pool`` at full size (against ``reference``'s outputs if given)."""
    import torch

    was = model.training
    model.eval()
    det = desc = 0.0
    n = len(pool["images"])
    with torch.no_grad():
        for s in range(0, n, chunk):
            x = torch.from_numpy(pool["images"][s:s + chunk, None].astype(np.float32) / np.float32(255.0))
            kp = torch.from_numpy(pool["keypoints"][s:s + chunk].astype(np.float32))
            td = torch.from_numpy(pool["descriptors"][s:s + chunk].astype(np.float32))
            ld, lr, _ = step_losses(model, reference, x, kp, td)
            det += float(ld) * len(x)
            desc += float(lr) * len(x)
    model.train(was)
    return det / n, desc / n


class Trainer:
    """Student, loss weights, optimizer, scheduler and the EMA threshold; checkpointable."""

    def __init__(self, cfg: DistillConfig):
        import torch

        if cfg.balance not in BALANCES:
            raise BadInputError(f"--balance {cfg.balance}: choose one of {', '.join(BALANCES)}")
        if cfg.schedule not in SCHEDULES:
            raise BadInputError(f"--schedule {cfg.schedule}: choose one of {', '.join(SCHEDULES)}")
        if cfg.cross_view < 0:
            raise BadInputError(f"--cross-view {cfg.cross_view}: must be 0 (off) or positive")
        if cfg.cross_view > 0:
            if cfg.batch < 2 or cfg.batch % 2:
                raise BadInputError(f"--cross-view pairs the batch: --batch {cfg.batch} must be even")
            if cfg.augs < 2:
                raise BadInputError(f"--cross-view pairs two samples of a photo: --augs {cfg.augs} must be at least 2")
            if cfg.qat == "self":
                raise BadInputError("--cross-view learns from the teacher's descriptors; --qat self has no teacher")
        if not 0.0 <= cfg.consensus <= 1.0:
            raise BadInputError(f"--consensus {cfg.consensus}: a share of views, in [0, 1] (0: off)")
        if cfg.consensus > 0:
            if cfg.augs < 2:
                raise BadInputError(f"--consensus compares augmented views of a photo: --augs {cfg.augs} must be "
                                    "at least 2")
            if cfg.qat == "self":
                raise BadInputError("--consensus filters the teacher's keypoints; --qat self has no teacher")
        if cfg.threshold_rule not in RULES:
            raise BadInputError(f"--threshold-rule {cfg.threshold_rule}: choose one of {', '.join(RULES)}")
        from .. import build
        from .losses import AdaptiveThreshold, UncertaintyWeights

        self.cfg = cfg
        if cfg.arch is not None:
            from ..search.archnet import build_arch
            from ..search.space import arch_from_json

            if cfg.init is not None:
                raise BadInputError("--init loads a zoo Gideon's weights; it does not combine with --arch")
            self.model = build_arch(arch_from_json(cfg.arch), cfg.student.get("seed", cfg.seed))
        else:
            self.model = build("gideon", **cfg.student)
        self.init = None if cfg.init is None else load_student_onnx(self.model, cfg.init, cfg.student)
        self.reference = None
        if cfg.qat is not None:
            import copy

            from .qat import QAT_GRIDS, QAT_TARGETS, prepare_qat

            if cfg.qat not in QAT_TARGETS:
                raise BadInputError(f"--qat {cfg.qat}: choose one of {', '.join(QAT_TARGETS)}")
            if cfg.qat == "self":
                if cfg.init is None:
                    raise BadInputError("--qat self tunes a trained student to its own float32 outputs; "
                                        "give it with --init")
                self.reference = copy.deepcopy(self.model).eval().requires_grad_(False)
            if cfg.qat_grids not in QAT_GRIDS:
                raise BadInputError(f"--qat-grids {cfg.qat_grids}: choose one of {', '.join(QAT_GRIDS)}")
            prepare_qat(self.model, self._deployment_grids() if cfg.qat_grids == "deployment" else None)
        self.model.train()
        self.weights = UncertaintyWeights(2)
        self.opt = torch.optim.AdamW([
            {"params": list(self.model.parameters()), "weight_decay": cfg.weight_decay},
            {"params": list(self.weights.parameters()), "weight_decay": 0.0}], lr=cfg.lr)
        self.sched = torch.optim.lr_scheduler.ReduceLROnPlateau(self.opt, mode="min", factor=cfg.factor,
                                                                patience=cfg.patience)
        self.ema = AdaptiveThreshold()
        self.step = 0
        self.history: list[dict] = []

    def _deployment_grids(self) -> dict:
        """The int8 grids `compile` gives the start's activations (bundled calibration photos)."""
        import tempfile

        from ...quant import default_calibration_source
        from . import student_onnx
        from .qat import deployment_grids

        arch = None
        if self.cfg.arch is not None:
            from ..search.space import arch_from_json

            arch = arch_from_json(self.cfg.arch)
        data, _ = student_onnx(self.model, self.cfg.student, None, {"teacher": "qat-start"}, arch)
        with tempfile.TemporaryDirectory() as d:
            path = Path(d) / "start.onnx"
            path.write_bytes(data)
            return deployment_grids(self.model, path, default_calibration_source())

    def train_step(self, pool, rng) -> dict:
        import torch

        cross = None
        if self.cfg.cross_view > 0:
            x, kp, td = draw_pair_batch(pool, rng, self.cfg.batch, self.cfg.crop, self.cfg.augs, self.cfg.phase_shift)
            ld, lr, heat, cross = cross_view_losses(self.model, x, kp, td)
        else:
            x, kp, td = draw_batch(pool, rng, self.cfg.batch, self.cfg.crop, self.cfg.phase_shift)
            ld, lr, heat = step_losses(self.model, self.reference, x, kp, td)
        loss = self.weights(ld, lr) if self.cfg.balance == "uncertainty" else ld + lr
        if cross is not None:
            loss = loss + self.cfg.cross_view * cross
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        params = list(self.model.parameters()) + list(self.weights.parameters())
        torch.nn.utils.clip_grad_norm_(params, self.cfg.clip)
        self.opt.step()
        self.ema.update_batch(heat)
        self.step += 1
        info = {"loss": float(loss.detach()), "det": float(ld.detach()), "desc": float(lr.detach())}
        if cross is not None:
            info["cross"] = float(cross.detach())
        return info

    def state(self, key: str) -> dict:
        state = {"key": key, "step": self.step, "model": self.model.state_dict(),
                 "weights": self.weights.state_dict(), "opt": self.opt.state_dict(),
                 "sched": self.sched.state_dict(), "ema": self.ema.level, "history": self.history}
        if self.cfg.qat is not None:
            from .qat import observer_state

            state["qat_ranges"] = observer_state(self.model)
        return state

    def finish(self) -> None:
        """Eval mode; a QAT student gets its int8-rounded weights and computes in float32 again."""
        self.model.eval()
        if self.cfg.qat is not None:
            from .qat import release_qat, snap_weights

            release_qat(self.model)
            snap_weights(self.model)

    def load(self, state: dict) -> None:
        self.model.load_state_dict(state["model"])
        self.weights.load_state_dict(state["weights"])
        self.opt.load_state_dict(state["opt"])
        self.sched.load_state_dict(state["sched"])
        self.ema.level = state["ema"]
        self.step = int(state["step"])
        self.history = list(state["history"])
        if self.cfg.qat is not None:
            from .qat import load_observer_state

            load_observer_state(self.model, state["qat_ranges"])


def config_key(cfg: DistillConfig, teacher: Path, photos: list[Path]) -> str:
    d = asdict(cfg)
    for k in ("threads", "threshold_rule"):            # neither changes the trained weights
        d.pop(k)
    if d["schedule"] == "plateau":                      # nor do steps under the plateau rule; keys stay
        d.pop("schedule")
        d.pop("steps")
    if d["arch"] is None:                               # keys of the Gideon students stay as they were
        d.pop("arch")
    if d["qat"] is None:                                # keys of runs without QAT stay as they were
        d.pop("qat")
        d.pop("qat_grids")
    if not d["cross_view"]:                             # keys of runs without it stay as they were
        d.pop("cross_view")
    if not d["consensus"]:
        d.pop("consensus")
    if not d["phase_shift"]:
        d.pop("phase_shift")
    if d["init"] is None:
        d.pop("init")
    else:                                               # the starting weights by content, not by path
        d["init"] = file_digest(Path(cfg.init))
    return run_key(d, teacher, photos)


def run_key(settings: dict, teacher: Path, photos: list[Path]) -> str:
    """The checkpoint key of a training run: its weight-changing settings, the teacher and photo names."""
    return json.dumps({**settings, "teacher": teacher.name, "photos": [p.name for p in photos]}, sort_keys=True)


def save_checkpoint(folder: Path, state: dict, name: str = CHECKPOINT) -> None:
    import torch

    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / (name + ".tmp")
    torch.save(state, tmp)
    tmp.replace(folder / name)


def load_checkpoint(folder: Path | None, key: str, name: str = CHECKPOINT,
                    what: str = "teacher, photos, student options, seed, batch or crop") -> dict | None:
    import torch

    path = None if folder is None else folder / name
    if path is None or not path.is_file():
        return None
    state = torch.load(path, map_location="cpu", weights_only=False)
    if state.get("key") != key:
        raise BadInputError(f"--checkpoint {folder}: {name} is from another configuration "
                            f"({what}); use another folder")
    return state


Progress = Callable[[str, int, int, dict], None]


def run_training(teacher: Teacher, images: list[str | Path], cfg: DistillConfig, checkpoint: Path | None,
                 progress: Progress | None = None, cache: Path | None = None) -> tuple[Trainer, dict]:
    """Train (or resume) to cfg.steps; returns the trainer and a summary.

    Teacher targets are cached in ``cache`` (default: the checkpoint folder)."""
    import torch

    torch.set_num_threads(max(1, cfg.threads))
    photos, train_idx, val_idx = split_photos(images)
    cb = (lambda what: (lambda i, n: progress(what, i, n, {}))) if progress else (lambda what: None)
    cache = cache or checkpoint
    trainer = Trainer(cfg)           # first: bad options or a bad --init fail before the teacher runs
    pool = make_pool(teacher, photos, train_idx, cfg.augs, cfg.seed, cache, "train", cb("teacher targets"),
                     cfg.warp_border)
    val = make_pool(teacher, photos, val_idx, VAL_AUGS, cfg.seed, cache, "val", cb("teacher targets (val)"),
                    cfg.warp_border)
    teacher_per_sample = keypoints_per_sample(pool)
    if cfg.consensus > 0:            # training targets only: validation and the threshold keep the teacher's
        from .consensus import filter_pool

        maps = sample_maps(photos, train_idx, cfg.augs, cfg.seed, teacher.size, cfg.warp_border)
        pool = {**pool, "keypoints": filter_pool(pool["keypoints"], maps, cfg.augs, cfg.consensus)}
    key = config_key(cfg, teacher.path, photos)
    state = load_checkpoint(checkpoint, key)
    if state is not None:
        trainer.load(state)
    start, t0 = trainer.step, time.perf_counter()
    last: dict = {}
    while trainer.step < cfg.steps:
        if cfg.schedule == "cosine":
            for g in trainer.opt.param_groups:
                g["lr"] = cosine_lr(cfg.lr, trainer.step, cfg.steps)
        last = trainer.train_step(pool, np.random.default_rng([cfg.seed, 1, trainer.step]))
        if trainer.step % cfg.val_every == 0 or trainer.step == cfg.steps:
            vd, vr = validate(trainer.model, val, reference=trainer.reference)
            if cfg.schedule == "plateau":
                trainer.sched.step(vd + vr)
            trainer.history.append({"step": trainer.step, "val_det": vd, "val_desc": vr, "val": vd + vr,
                                    "lr": trainer.opt.param_groups[0]["lr"], **last})
            if checkpoint is not None:
                save_checkpoint(checkpoint, trainer.state(key))
        if progress:
            progress("training", trainer.step, cfg.steps, last)
    trainer.finish()
    calibration = calibrated_threshold(trainer.model, val)
    ema = trainer.ema.threshold
    summary = {"photos": len(photos), "train_photos": len(train_idx), "val_photos": len(val_idx),
               "train_samples": int(len(pool["images"])), "val_samples": int(len(val["images"])),
               "steps": trainer.step, "steps_this_run": trainer.step - start,
               "seconds_this_run": round(time.perf_counter() - t0, 1),
               "teacher_keypoints_per_sample": teacher_per_sample,
               "training_keypoints_per_sample": keypoints_per_sample(pool),
               "history": trainer.history, "init": trainer.init, "ema_threshold": ema, "threshold_calibration": calibration,
               "adaptive_threshold": calibration["threshold"] if cfg.threshold_rule == "density" else ema}
    return trainer, summary
