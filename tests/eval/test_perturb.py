"""eval.perturb (the one-grey-level dither) and evaluate's float32_dither row (no ../shared)."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.eval.datasets import Dataset, Sequence
from gideon_deploy.eval.evaluate import METRICS, evaluate, format_table
from gideon_deploy.eval.perturb import dither
from gideon_deploy.imageio import encode_png

from tests.eval.test_evaluate_known import model, noisy_dataset, photo  # noqa: F401  (its tiny model fixture)

pytest.importorskip("cv2")


def test_dither_moves_every_pixel_by_at_most_one_grey_level_uniformly():
    img = np.full((200, 300), 128, np.uint8)
    out = dither(img)
    step = out.astype(int) - img
    assert out.dtype == np.uint8 and out.shape == img.shape
    assert set(np.unique(step)) == {-1, 0, 1}
    shares = [np.mean(step == s) for s in (-1, 0, 1)]
    assert all(abs(s - 1 / 3) < 0.01 for s in shares), shares    # 60,000 draws: sd of a share 0.002


def test_dither_clips_at_black_and_white():
    assert set(np.unique(dither(np.zeros((50, 50), np.uint8)))) == {0, 1}
    assert set(np.unique(dither(np.full((50, 50), 255, np.uint8)))) == {254, 255}


def test_dither_is_a_function_of_the_image():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (40, 60), dtype=np.uint8)
    b = a.copy()
    b[0, 0] ^= 1
    assert np.array_equal(dither(a), dither(a.copy()))
    assert not np.array_equal(dither(a).astype(int) - a, dither(b).astype(int) - b)   # new image, new noise
    assert not np.array_equal(dither(a.reshape(60, 40)).reshape(40, 60), dither(a))    # the shape is in the seed
    assert np.array_equal(dither(a, 0), dither(a)) and np.array_equal(dither(a, 2), dither(a.copy(), 2))
    assert not np.array_equal(dither(a, 1), dither(a)) and not np.array_equal(dither(a, 1), dither(a, 2))
    with pytest.raises(TypeError, match="uint8"):
        dither(a.astype(np.float32))


def _dithered(data: Dataset) -> Dataset:
    return Dataset(data.name, tuple(Sequence(s.name, s.kind, s.indices, s.homographies,
                                             lambda s=s: [dither(img) for img in s.images()])
                                    for s in data.sequences))


def test_the_noise_floor_row_is_float32_on_dithered_images(model):  # noqa: F811
    """Oracle: the float32 row of the same data dithered beforehand; the change is against the clean row."""
    data = noisy_dataset()
    res = evaluate(model, data, threshold=0.005, orb=False, noise_floor=True)
    want = evaluate(model, _dithered(data), threshold=0.005, orb=False)["float32"]
    row = res["float32_dither"]
    for key in METRICS:
        assert row[key] == want[key], key
        assert row["ci"][key] == want["ci"][key], key
    base = res["float32"]
    changed = [k for k in METRICS if base[k] and row["delta_pct"][k] != 0.0]
    assert changed                                   # the noise moves something on these images
    for k in changed:
        assert row["delta_pct"][k] == round(100.0 * (row[k] - base[k]) / base[k], 2)
    assert 0.0 < row["agreement"]["keypoints"] < 1.0
    assert "f32 +-1 grey" in format_table(res)
    assert "float32_dither" not in evaluate(model, data, threshold=0.005, orb=False)


def test_eval_noise_floor_flag_writes_the_row(model, tmp_path):  # noqa: F811
    for s in range(3):
        (tmp_path / f"{s}.png").write_bytes(encode_png(photo(200 + s)))
    out = tmp_path / "e.json"
    res = CliRunner().invoke(main, ["eval", str(model), "--synthetic", str(tmp_path), "--threshold", "0.005",
                                    "--no-orb", "--noise-floor", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "f32 +-1 grey" in res.output
    row = json.loads(out.read_text())["float32_dither"]
    assert set(METRICS) <= set(row["delta_pct"]) and row["agreement"]["frames"] == 3 * 2 * 2
