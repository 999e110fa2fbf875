"""The generality corpus, fast subset: one network per op family, exported by torch.onnx as a user
does (dynamic batch and spatial axes, several opsets), compiled at a small input with --input-shape
and verified bit-exact on the host (C against the int8 interpreter). The whole corpus, at
1x3x160x160 and at every opset, with onnxruntime's QDQ versions, is benchmarks/corpus.py.

The STM32N6 size report (an arm-none-eabi link, tested in tests/codegen) is skipped here: it
costs a third of each compile and says nothing about the op coverage.
"""
from __future__ import annotations

import numpy as np
import onnx
import pytest

from gideon_deploy.codegen import compile as codegen_compile
from gideon_deploy.frontend import load_model
from gideon_deploy.pipeline import compile_model
from gideon_deploy.zoo import corpus
from gideon_deploy.zoo.corpus.export import INPUT_NAME, onnx_bytes, parameter_count

pytestmark = [pytest.mark.cc, pytest.mark.slow]

SIZE = 32   # the total stride of every network here: its last map is 1x1
# network -> (opset, ONNX ops it must contain: the family it stands for).
FAMILIES = {
    "mobilenet_v2": (17, {"Clip", "Add", "Gemm"}),
    "mnasnet_b1": (11, {"Relu", "Add", "Gemm"}),
    "regnety_400mf": (13, {"Sigmoid", "Mul", "GlobalAveragePool"}),
    "resnet18_half": (20, {"MaxPool", "Add", "Relu"}),
    "mobilenet_v3_small": (20, {"HardSwish", "HardSigmoid", "GlobalAveragePool", "Mul", "Gemm"}),
    "shufflenet_v2": (13, {"Split", "Transpose", "Reshape", "Concat", "MaxPool"}),
    "squeezenet_1_1": (17, {"Concat", "MaxPool", "ReduceMean"}),
    "efficientnet_b0": (13, {"Sigmoid", "Mul"}),
    "lraspp_mobilenet_v3": (11, {"Resize", "Sigmoid", "Mul"}),
    "ssdlite_mobilenet_v2": (13, {"Transpose", "Reshape", "Concat"}),
}


@pytest.fixture
def no_size_report(monkeypatch):
    monkeypatch.setattr(codegen_compile, "write_size_report", lambda out, arenas, *args, **kwargs: {})


@pytest.mark.parametrize("name", list(FAMILIES))
def test_corpus_network_compiles_bit_exact(name, tmp_path, no_size_report):
    opset, ops = FAMILIES[name]
    spec = corpus.MODELS[name]
    module = corpus.build(name)
    assert parameter_count(module) <= 6_000_000
    path = tmp_path / f"{name}.opset{opset}.onnx"
    path.write_bytes(onnx_bytes(module, spec.size, spec.outputs, opset, name))
    proto = onnx.load(str(path))
    assert ops <= {n.op_type for n in proto.graph.node}, f"{name} no longer exercises {ops}"
    dims = proto.graph.input[0].type.tensor_type.shape.dim
    assert [d.dim_param for d in dims] == ["batch", "", "height", "width"]   # dynamic, as users export
    summary = compile_model(path, tmp_path / "build", input_shapes={INPUT_NAME: (1, 3, SIZE, SIZE)},
                            verify_on="host", log=lambda m: None)
    assert summary["verification"]["identical"] is True
    assert summary["quantization"] == "calibrated"
    assert set(summary["outputs_sqnr_db"]) == set(spec.outputs)


def test_corpus_builds_are_deterministic():
    a, b = corpus.build("squeezenet_1_1", seed=3), corpus.build("squeezenet_1_1", seed=3)
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        assert np.array_equal(x.numpy(), y.numpy()), k
    spec = corpus.MODELS["squeezenet_1_1"]
    assert onnx_bytes(a, spec.size, spec.outputs, 17, "s") == onnx_bytes(b, spec.size, spec.outputs, 17, "s")
    c = corpus.build("squeezenet_1_1", seed=4)
    assert not np.array_equal(a.state_dict()["features.0.weight"].numpy(), c.state_dict()["features.0.weight"].numpy())


def test_corpus_export_loads_at_any_size(tmp_path):
    """The dynamic spatial axes: one export compiles at the size --input-shape gives."""
    spec = corpus.MODELS["squeezenet_1_1"]
    path = tmp_path / "s.onnx"
    path.write_bytes(onnx_bytes(corpus.build("squeezenet_1_1"), spec.size, spec.outputs, 13, "s"))
    for shape in ((1, 3, 64, 48), (1, 3, 160, 160)):
        g = load_model(str(path), input_shapes={INPUT_NAME: shape})
        assert g.tensor(INPUT_NAME).shape == shape
        assert g.tensor("logits").shape == (1, 1000)
