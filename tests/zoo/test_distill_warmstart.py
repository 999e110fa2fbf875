"""Warm start (--init): a student ONNX's initialisers back into torch, checked by re-export, and its errors."""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from onnx import numpy_helper

from gideon_deploy.errors import BadInputError
from gideon_deploy.zoo import build, export
from gideon_deploy.zoo.distill import DistillConfig, student_onnx
from gideon_deploy.zoo.distill.train import Trainer
from gideon_deploy.zoo.distill.warmstart import initializer_map, load_student_onnx
from gideon_deploy.zoo.onnx_export import onnx_bytes

pytestmark = pytest.mark.torch
TINY = {"blocks": "conv,residual", "channels": 16}


def _inits(data: bytes) -> dict[str, np.ndarray]:
    return {i.name: numpy_helper.to_array(i) for i in onnx.load_from_string(data).graph.initializer}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny student with non-trivial weights (seed 3) written as a distilled ONNX."""
    module = build("gideon", seed=3, **TINY)
    data, _ = student_onnx(module, {"seed": 3, **TINY}, 0.05, {"teacher": "t.onnx", "steps": 7})
    path = tmp_path_factory.mktemp("init") / "student.onnx"
    path.write_bytes(data)
    return path, module


@pytest.mark.parametrize("norm", ["affine", "batchnorm"])
def test_every_tensor_maps_to_one_initializer(norm):
    module = build("gideon", norm=norm, **TINY)
    m = initializer_map(module, 64, 64)
    floats = [k for k, v in module.state_dict().items() if v.is_floating_point()]
    assert sorted(m) == sorted(floats) and len(set(m.values())) == len(floats)


def test_loaded_weights_export_to_the_same_initializers(trained):
    path, source = trained
    module = build("gideon", seed=0, **TINY)            # other seed: other weights before loading
    before = _inits(onnx_bytes(module, 192, 256, {}))
    prov = load_student_onnx(module, path, {"seed": 0, **TINY})
    after = _inits(onnx_bytes(module, 192, 256, {}))
    want = _inits(path.read_bytes())
    assert set(after) == set(want)
    assert all(np.array_equal(after[k], want[k]) for k in want)
    assert not all(np.array_equal(before[k], want[k]) for k in want)
    assert prov["file"] == "student.onnx" and prov["distill"]["steps"] == 7 and len(prov["sha256"]) == 16


def test_trainer_starts_from_init_and_keys_the_checkpoint_on_its_content(trained, tmp_path):
    from gideon_deploy.zoo.distill.train import config_key

    path, _ = trained
    t = Trainer(DistillConfig(student=dict(TINY), init=str(path)))
    assert all(np.array_equal(a, b) for a, b in zip(_inits(onnx_bytes(t.model, 192, 256, {})).values(),
                                                   _inits(path.read_bytes()).values()))
    copy = tmp_path / "renamed.onnx"
    copy.write_bytes(path.read_bytes())
    key = lambda p: config_key(DistillConfig(student=dict(TINY), init=str(p)), path, [])  # noqa: E731
    assert key(path) == key(copy) != config_key(DistillConfig(student=dict(TINY)), path, [])


def test_bad_init_files_are_named(trained, tmp_path):
    path, _ = trained
    with pytest.raises(BadInputError, match="--init .*none.onnx: no such file"):
        load_student_onnx(build("gideon", **TINY), tmp_path / "none.onnx", TINY)
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not onnx")
    with pytest.raises(BadInputError, match="junk.onnx: not a readable ONNX"):
        load_student_onnx(build("gideon", **TINY), junk, TINY)
    with pytest.raises(BadInputError, match="differ in channels"):
        load_student_onnx(build("gideon", blocks="conv,residual", channels=24),
                          path, {"blocks": "conv,residual", "channels": 24})
    seeded = tmp_path / "seeded.onnx"
    export("gideon", seeded, **TINY)
    proto = onnx.load(seeded)
    for p in proto.metadata_props:
        if p.key == "model":
            p.value = "superpoint"
    onnx.save(proto, seeded)
    with pytest.raises(BadInputError, match="not a zoo Gideon"):
        load_student_onnx(build("gideon", **TINY), seeded, TINY)
    with pytest.raises(BadInputError, match="--init"):       # before any teacher work
        Trainer(DistillConfig(student=dict(TINY), init=str(junk)))
    assert json.loads(dict((p.key, p.value) for p in onnx.load(path).metadata_props)["distill"])["steps"] == 7


def test_init_does_not_combine_with_a_searched_architecture(trained):
    path, _ = trained
    with pytest.raises(BadInputError, match="--init .*--arch"):
        Trainer(DistillConfig(student=dict(TINY), init=str(path), arch={"slots": []}))
