"""The distillation's learning-rate schedules: the plateau rule and the fixed cosine decay.

Oracle: the cosine decay written out here from its definition (train.py's docstring),
lr_s = lr * (0.01 + 0.99 * (1 + cos(pi * s / steps)) / 2) for 0-based step s.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_USAGE, BadInputError
from tests.conftest import MODELS

from gideon_deploy.zoo.distill import DistillConfig  # noqa: E402
from gideon_deploy.zoo.distill.teacher import Teacher  # noqa: E402
from gideon_deploy.zoo.distill.train import Trainer, config_key, cosine_lr, run_training  # noqa: E402

pytestmark = pytest.mark.torch
TEACHER = MODELS / "alike-t_192x256.onnx"
TINY = {"blocks": "conv", "channels": 16}


def expected(lr: float, s: int, steps: int) -> float:
    return lr * (0.01 + 0.99 * (1.0 + math.cos(math.pi * s / steps)) / 2.0)


def test_cosine_decay_runs_from_lr_to_one_percent():
    assert cosine_lr(1e-3, 0, 100) == pytest.approx(1e-3, rel=1e-12)
    assert cosine_lr(1e-3, 50, 100) == pytest.approx(1e-3 * (0.01 + 0.99 / 2), rel=1e-12)
    assert cosine_lr(1e-3, 100, 100) == pytest.approx(1e-5, rel=1e-12)
    lrs = [cosine_lr(2e-3, s, 37) for s in range(38)]
    assert all(a > b for a, b in zip(lrs, lrs[1:]))
    assert lrs == pytest.approx([expected(2e-3, s, 37) for s in range(38)], rel=1e-12)


def test_checkpoint_keys_plateau_ignores_steps_cosine_does_not():
    photos = [Path("/x/a.png"), Path("/x/b.png")]
    key = lambda **kw: config_key(DistillConfig(student=dict(TINY), **kw), TEACHER, photos)  # noqa: E731
    assert key(steps=3) == key(steps=9) == key(steps=3, schedule="plateau")   # resume to more steps
    assert key(steps=3, schedule="cosine") != key(steps=9, schedule="cosine")  # the decay is over steps
    assert key(steps=3, schedule="cosine") != key(steps=3)


def test_cosine_training_follows_the_decay_whatever_validation_says(photos, tmp_path):
    # patience 0 and factor 0.1: under the plateau rule any validation without progress would cut the lr
    cfg = DistillConfig(steps=6, batch=2, crop=64, augs=1, val_every=2, student=dict(TINY), schedule="cosine",
                        patience=0, factor=0.1, lr=2e-3)
    trainer, summary = run_training(Teacher(TEACHER), [photos], cfg, None, cache=tmp_path)
    hist = summary["history"]
    assert [h["step"] for h in hist] == [2, 4, 6]
    for h in hist:   # recorded after step h["step"]: the lr its last (0-based h["step"] - 1) step used
        assert h["lr"] == pytest.approx(expected(2e-3, h["step"] - 1, 6), rel=1e-9)
    assert [g["lr"] for g in trainer.opt.param_groups] == pytest.approx([expected(2e-3, 5, 6)] * 2, rel=1e-9)


def test_bad_schedule_is_refused():
    with pytest.raises(BadInputError, match="--schedule"):
        Trainer(DistillConfig(schedule="step", student=dict(TINY)))
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", ".",
                                  "--schedule", "linear", "-o", "o.onnx"])
    assert r.exit_code == EXIT_USAGE and "--schedule" in r.output
