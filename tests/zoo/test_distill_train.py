"""Teacher targets on a real teacher, a tiny end-to-end distillation, resume, the CLI and --pretrained."""
from __future__ import annotations

import json
import re

import numpy as np
import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_USAGE, BadInputError
from gideon_deploy.eval.datasets import read_image
from tests.conftest import IMAGES, MODELS


from gideon_deploy.zoo.distill import DistillConfig, distill, export_pretrained, pretrained_path  # noqa: E402
from gideon_deploy.zoo.distill.augment import augmented_sample  # noqa: E402
from gideon_deploy.zoo.distill.teacher import Teacher  # noqa: E402
from gideon_deploy.zoo.distill.train import Trainer, config_key, draw_pair_batch, make_pool, validate  # noqa: E402

pytestmark = pytest.mark.torch
TEACHER = MODELS / "alike-t_192x256.onnx"
TINY = {"blocks": "conv", "channels": 16}


def test_teacher_targets_are_nms_keypoints_and_unit_grid_descriptors(shared):
    t = Teacher(TEACHER)
    img = augmented_sample(read_image(IMAGES / "calib" / "brick.png"), np.random.default_rng(0), (192, 256))
    kp, desc = t.targets(img)
    assert t.family == "alike" and Teacher(TEACHER).family == "alike"   # also before any run
    assert kp.shape == (192, 256) and set(np.unique(kp)) <= {0, 1} and kp.sum() > 20
    ys, xs = np.nonzero(kp)
    d = np.maximum(np.abs(ys[:, None] - ys[None]), np.abs(xs[:, None] - xs[None]))
    np.fill_diagonal(d, 99)
    assert d.min() > 4                                    # NMS radius 4
    assert desc.shape == (64, 24, 32) and desc.dtype == np.float16
    assert np.allclose(np.linalg.norm(desc.astype(np.float32), axis=0), 1.0, atol=2e-3)
    with pytest.raises(BadInputError, match="teacher"):
        t.targets(img[:96])



def test_kp_threshold_keeps_the_stronger_subset_and_keys_the_cache(photos, tmp_path):
    img = augmented_sample(read_image(IMAGES / "calib" / "brick.png"), np.random.default_rng(0), (192, 256))
    low, high = Teacher(TEACHER), Teacher(TEACHER, threshold=0.2)
    k_low, d_low = low.targets(img)
    k_high, d_high = high.targets(img)
    assert 0 < k_high.sum() < k_low.sum() and not (k_high & (1 - k_low)).any()   # a strict subset
    assert np.array_equal(d_low, d_high)
    make_pool(low, sorted(photos.iterdir()), [0], 1, 0, tmp_path, "train")
    make_pool(high, sorted(photos.iterdir()), [0], 1, 0, tmp_path, "train")
    assert len(list(tmp_path.glob("targets-train-*.npz"))) == 2       # one cache per threshold
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(BadInputError, match="--kp-threshold"):
            Teacher(TEACHER, threshold=bad)

def test_tiny_distillation_lowers_the_loss(photos, tmp_path):
    t = Teacher(TEACHER)
    cfg = DistillConfig(steps=12, batch=2, crop=64, augs=1, student=dict(TINY))
    pool = make_pool(t, sorted(photos.iterdir()), [0, 1], 1, 0, tmp_path, "train")
    trainer = Trainer(cfg)
    before = sum(validate(trainer.model, pool))
    for step in range(cfg.steps):
        trainer.train_step(pool, np.random.default_rng([0, 1, step]))
    after = sum(validate(trainer.model, pool))
    assert after < 0.9 * before
    assert trainer.ema.threshold is not None and 0 < trainer.ema.threshold < 1
    assert list(tmp_path.glob("targets-train-*.npz"))            # cached once



def test_plain_sum_balance_trains_and_leaves_the_uncertainty_weights(photos, tmp_path):
    import torch

    t = Teacher(TEACHER)
    pool = make_pool(t, sorted(photos.iterdir()), [0, 1], 1, 0, tmp_path, "train")
    trainer = Trainer(DistillConfig(steps=1, batch=2, crop=64, augs=1, balance="sum", student=dict(TINY)))
    x = trainer.train_step(pool, np.random.default_rng([0, 1, 0]))
    assert x["loss"] == pytest.approx(x["det"] + x["desc"], rel=1e-6)
    assert torch.equal(trainer.weights.log_vars.detach(), torch.zeros(2))
    with pytest.raises(BadInputError, match="--balance"):
        Trainer(DistillConfig(balance="max", student=dict(TINY)))

def test_cross_view_pairs_two_views_of_one_photo_under_one_crop():
    augs, (h, w) = 3, (48, 64)
    pos = np.arange(h * w).reshape(h, w)            # each pixel names its sample and its position
    pool = {"images": np.stack([k * 10_000 + pos for k in range(4 * augs)]),
            "keypoints": np.zeros((4 * augs, h, w)), "descriptors": np.zeros((4 * augs, 2, h // 8, w // 8))}
    x, kp, td = draw_pair_batch(pool, np.random.default_rng(5), 8, 32, augs)
    assert x.shape == (8, 1, 32, 32) and kp.shape == (8, 32, 32) and td.shape == (8, 2, 4, 4)
    v = np.rint(x[:, 0].numpy().astype(np.float64) * 255).astype(np.int64)
    sample, where = v // 10_000, v % 10_000
    for m in range(4):
        a, b = sample[2 * m], sample[2 * m + 1]
        assert len(set(a.ravel())) == len(set(b.ravel())) == 1 and a[0, 0] != b[0, 0]   # two samples ...
        assert a[0, 0] // augs == b[0, 0] // augs                                       # ... of one photo
        assert np.array_equal(where[2 * m], where[2 * m + 1])                          # one crop and symmetry
    assert len({int(sample[2 * m, 0, 0]) for m in range(4)}) > 1


def test_phase_shift_trains_on_off_grid_crops_and_keys_only_when_on(photos, tmp_path):
    from gideon_deploy.zoo.distill.train import draw_batch

    t = Teacher(TEACHER)
    pool = make_pool(t, sorted(photos.iterdir()), [0, 1], 2, 0, tmp_path, "train")
    on = DistillConfig(steps=1, batch=4, crop=64, augs=2, balance="sum", phase_shift=True, student=dict(TINY))
    info = Trainer(on).train_step(pool, np.random.default_rng([0, 1, 0]))
    assert np.isfinite(info["loss"]) and info["det"] > 0
    shifted = draw_batch(pool, np.random.default_rng([0, 1, 0]), 4, 64, phase=True)
    plain = draw_batch(pool, np.random.default_rng([0, 1, 0]), 4, 64)
    assert shifted[0].shape == plain[0].shape and shifted[2].shape == plain[2].shape
    assert not np.array_equal(shifted[0].numpy(), plain[0].numpy())
    off = DistillConfig(steps=1, batch=4, crop=64, augs=2, balance="sum", student=dict(TINY))
    assert "phase_shift" not in config_key(off, TEACHER, [TEACHER])
    assert '"phase_shift": true' in config_key(on, TEACHER, [TEACHER])


def test_cross_view_adds_its_weighted_loss_and_keys_only_when_on(photos, tmp_path):
    augs = 2
    t = Teacher(TEACHER)
    pool = make_pool(t, sorted(photos.iterdir()), [0, 1], augs, 0, tmp_path, "train")
    cfg = DistillConfig(steps=1, batch=4, crop=64, augs=augs, balance="sum", cross_view=0.5, student=dict(TINY))
    info = Trainer(cfg).train_step(pool, np.random.default_rng([0, 1, 0]))
    assert info["cross"] > 0
    assert info["loss"] == pytest.approx(info["det"] + info["desc"] + 0.5 * info["cross"], rel=1e-5)
    plain = DistillConfig(steps=1, batch=4, crop=64, augs=augs, student=dict(TINY))
    assert "cross_view" not in config_key(plain, TEACHER, [TEACHER])
    assert '"cross_view": 0.5' in config_key(cfg, TEACHER, [TEACHER])
    for bad, what in ((dict(batch=3), "--batch 3"), (dict(augs=1), "--augs 1"), (dict(cross_view=-1.0), "-1.0")):
        with pytest.raises(BadInputError, match=what):
            Trainer(DistillConfig(**{**dict(crop=64, augs=augs, cross_view=0.5, student=dict(TINY)), **bad}))


def test_consensus_trains_on_the_repeated_teacher_keypoints_and_keys_only_when_on(photos, tmp_path):
    """Real teacher, real photos: the replayed maps put the teacher's keypoints where other views find them."""
    from gideon_deploy.zoo.distill.consensus import consensus_scores
    from gideon_deploy.zoo.distill.train import sample_maps, split_photos

    augs = 4
    t = Teacher(TEACHER, threshold=0.2)
    names, train_idx, _ = split_photos([photos])
    pool = make_pool(t, names, train_idx, augs, 0, tmp_path, "train")
    maps = sample_maps(names, train_idx, augs, 0, t.size)
    for s in range(0, len(maps), augs):
        kp = pool["keypoints"][s:s + augs]
        rows = np.concatenate(consensus_scores(kp, maps[s:s + augs]))
        wrong = np.concatenate(consensus_scores(kp, maps[s:s + augs][[1, 2, 3, 0]]))
        seen, seen_wrong = rows[:, 3] > 0, wrong[:, 3] > 0
        rate = rows[seen, 2].sum() / rows[seen, 3].sum()
        # measured: 0.20 and 0.31 against 0.09 and 0.12 with the views' maps swapped round
        assert rate > 0.15 and rate > 1.5 * wrong[seen_wrong, 2].sum() / wrong[seen_wrong, 3].sum()
    out = tmp_path / "c.onnx"
    cfg = DistillConfig(steps=1, batch=2, crop=64, augs=augs, kp_threshold=0.2, consensus=0.3)
    summary = distill(TEACHER, [photos], out, student=TINY, config=cfg, cache=tmp_path)
    assert 0 < summary["training_keypoints_per_sample"] < summary["teacher_keypoints_per_sample"]
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    d = json.loads(meta["distill"])
    assert d["consensus"] == 0.3 and d["training_keypoints_per_sample"] == round(
        summary["training_keypoints_per_sample"], 2)
    plain = DistillConfig(augs=augs, student=dict(TINY))
    assert "consensus" not in config_key(plain, TEACHER, [TEACHER])
    assert '"consensus": 0.3' in config_key(cfg, TEACHER, [TEACHER])
    for bad, what in ((dict(augs=1), "--augs 1"), (dict(consensus=1.5), "--consensus 1.5"),
                      (dict(qat="self", init=str(TEACHER)), "--qat self")):
        with pytest.raises(BadInputError, match=what):
            Trainer(DistillConfig(**{**dict(crop=64, augs=augs, consensus=0.3, student=dict(TINY)), **bad}))


@pytest.mark.slow
def test_distill_writes_onnx_with_threshold_and_resumes(photos, tmp_path):
    out, ck = tmp_path / "s.onnx", tmp_path / "ck"
    cfg = lambda n: DistillConfig(steps=n, batch=2, crop=64, augs=1, val_every=2)  # noqa: E731
    s1 = distill(TEACHER, [photos], out, student=TINY, config=cfg(2), checkpoint=ck)
    assert s1["steps"] == 2 and (ck / "checkpoint.pt").is_file()
    first = out.read_bytes()
    s2 = distill(TEACHER, [photos], out, student=TINY, config=cfg(4), checkpoint=ck)
    assert s2["steps"] == 4 and s2["steps_this_run"] == 2
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert 0 < float(meta["adaptive_threshold"]) <= 1
    assert meta["weights"] == "distilled from alike-t_192x256.onnx"
    # the same seed from scratch reaches the same bytes as the resumed run
    again = tmp_path / "again.onnx"
    distill(TEACHER, [photos], again, student=TINY, config=cfg(4), checkpoint=tmp_path / "ck2")
    assert again.read_bytes() == out.read_bytes() != first


def test_cli_distill_bad_init_is_bad_input_before_the_teacher_runs(photos, tmp_path):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not onnx")
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(photos),
                                  "--init", str(junk), "--checkpoint", str(tmp_path / "ck"),
                                  "-o", str(tmp_path / "o.onnx")])
    assert r.exit_code == EXIT_BAD_INPUT and "--init" in r.output and "junk.onnx" in r.output
    assert not (tmp_path / "o.onnx").exists() and not list((tmp_path / "ck").glob("targets-*"))


def test_cli_distill_consensus_reports_the_kept_keypoints(photos, tmp_path):
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(photos),
                                  "--blocks", "conv", "--channels", "16", "--steps", "1", "--batch", "2",
                                  "--crop", "64", "--augs", "2", "--kp-threshold", "0.2", "--consensus", "0.3",
                                  "--checkpoint", str(tmp_path / "ck"), "-o", str(tmp_path / "o.onnx")])
    assert r.exit_code == EXIT_OK, r.output
    line = next(x for x in r.output.splitlines() if "teacher keypoints/sample" in x)
    teacher, kept = (float(v) for v in re.findall(r"([0-9.]+)(?:,| after)", line))
    assert 0 < kept < teacher and line.endswith("after --consensus 0.3")


def test_cli_distill_bad_inputs(tmp_path):
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(tmp_path / "none.onnx"),
                                  "--images", str(tmp_path), "-o", str(tmp_path / "o.onnx")])
    assert r.exit_code == EXIT_BAD_INPUT and "none.onnx" in r.output
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(IMAGES / "calib"),
                                  "--desc-dim", "7", "-o", str(tmp_path / "o.onnx")])
    assert r.exit_code == EXIT_USAGE and "desc" in r.output


def test_pretrained_refuses_other_options(tmp_path):
    with pytest.raises(BadInputError, match="--desc-dim"):
        export_pretrained(tmp_path / "p.onnx", desc_dim="16")
    with pytest.raises(BadInputError, match="superpoint"):
        export_pretrained(tmp_path / "p.onnx", "superpoint")


def test_cli_export_pretrained(tmp_path):
    out = tmp_path / "p.onnx"
    r = CliRunner().invoke(main, ["zoo", "export", "gideon", "--pretrained", "-o", str(out)])
    assert pretrained_path().is_file(), "the bundled model is part of the package"
    assert r.exit_code == EXIT_OK, r.output
    assert out.read_bytes() == pretrained_path().read_bytes()
    assert len(out.read_bytes()) < 5_000_000
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert meta["weights"].startswith("distilled from") and float(meta["adaptive_threshold"]) > 0
    assert json.loads(meta["options"])["desc_dim"] == 64 and json.loads(meta["distill"])["steps"] > 0


def test_bundled_model_provenance_names_its_recipe_and_its_start():
    """The bundled model: the affine rewrite of a BatchNorm student, cross-view consensus fine-tune of a 32,000-step one."""
    meta = {p.key: p.value for p in onnx.load(pretrained_path()).metadata_props}
    assert json.loads(meta["options"])["norm"] == "affine"                  # the default options' graph
    conv = json.loads(meta["norm_conversion"])                              # bundled since 2026-12-25 (3rd)
    assert conv["from"] == "batchnorm" and conv["file"] == "gideon_bn_stage2.onnx"
    assert conv["sha256"] == "72508a8d0351f763"                             # docs/distill.md
    d = json.loads(meta["distill"])
    assert d["warp_border"] == "constant" and d["threshold_rule"] == "density"
    assert d["cross_view"] == 16.0 and d["schedule"] == "cosine" and d["augs"] == 64 and d["steps"] == 8000
    assert d["consensus"] == 0.7 and 0 < d["training_keypoints_per_sample"] < 188.7 / 4 and d["lr"] == 5e-4
    assert d["kp_threshold"] == 0.2 and d["balance"] == "sum" and d["teacher"] == "alike-t_192x256.onnx"
    assert float(meta["adaptive_threshold"]) == d["threshold_calibration"]["threshold"]
    assert meta["quant_observer"] == "percentile"           # measured better for it (docs/quantization.md)
    start = d["init"]["distill"]                                            # the plain 32,000-step student
    assert d["init"]["file"] == "batchnorm-relu-64.onnx" and d["init"]["sha256"] == "c65070ca08cf35f2"
    assert start["steps"] == 32000 and start["lr"] == 1e-3 and start["schedule"] == "cosine"
    assert start["warp_border"] == "constant" and start["augs"] == 64 and start["kp_threshold"] == 0.2
    assert "cross_view" not in start and "consensus" not in start and "init" not in start   # from seeded weights
