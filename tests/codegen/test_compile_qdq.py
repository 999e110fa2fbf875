"""`compile` of an already quantized (QDQ) model keeps its scales, skips calibration, and the C is
bit-exact with the interpreter: our own QDQ export, onnxruntime's quantize_static output, and one
network of ST's model zoo (uint8 input).

Oracles: the C on the host (compile --verify), the interpreter on our original quantized graph
(the import keeps every grid, so the integers must be identical), and onnxruntime's QDQ reference
op by op (each op's own QDQ export on the interpreter's inputs: within 1 LSB).
"""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest

from gideon_deploy.errors import UnsupportedModelError
from gideon_deploy.frontend import load_model
from gideon_deploy.interp.int8 import run_int8
from gideon_deploy.intparams import derive_params
from gideon_deploy.pipeline import compile_model, format_summary
from gideon_deploy.quant import export_qdq, import_qdq
from gideon_deploy.quant.compare import op_distances, ort_quantize_static, random_int8_inputs
from gideon_deploy.quant.storage import int8_inputs
from tests.codegen.tiny import quantize_for_test, tiny_onnx

pytestmark = [pytest.mark.cc, pytest.mark.slow]

ST_NETWORK = "fdmobilenet_025_128_tfs_food101.onnx"   # the smallest of the 15 (ST model zoo, uint8 input)


def _compile_qdq(path, out):
    logs: list[str] = []
    summary = compile_model(path, out, verify_on="host", log=logs.append)
    assert summary["verification"]["identical"] is True
    assert summary["quantization"] == "qdq" and "skipped" in summary["calibration"]
    assert any("skipping calibration" in line for line in logs)
    report = json.loads((out / "quant_report.json").read_text())
    assert report["calibration"].startswith("skipped")
    assert "calibration skipped" in format_summary(summary)      # what the CLI prints
    return summary, report


def _per_op_within_one_lsb(qgraph, seed=0):
    params = derive_params(qgraph)
    feed = random_int8_inputs(qgraph, 1, seed)[0]
    values = run_int8(qgraph, params, feed, outputs="all")
    worst = max(op_distances(qgraph, values))
    assert worst[0] <= 1, f"op {worst[1]}: {worst[0]} LSB from onnxruntime's QDQ reference"


def test_compile_our_qdq_export(tmp_path):
    from gideon_deploy.passes import fold_model

    model = tiny_onnx()
    onnx.save(model, str(tmp_path / "tiny.onnx"))
    folded = fold_model(load_model(str(tmp_path / "tiny.onnx")))
    qgraph, params = quantize_for_test(folded)
    qdq = tmp_path / "tiny.qdq.onnx"
    onnx.save(export_qdq(qgraph), str(qdq))
    summary, _ = _compile_qdq(qdq, tmp_path / "build")
    imported = import_qdq(load_model(str(qdq)))
    feed = random_int8_inputs(qgraph, 1, 3)[0]
    ours, again = run_int8(qgraph, params, feed), run_int8(imported, derive_params(imported), feed)
    for name in qgraph.outputs:   # the import keeps every grid: the very same integers
        np.testing.assert_array_equal(ours[name], again[name])
    assert summary["ort_agreement"]["max_lsb"] <= 2


def _ort_qdq(tmp_path, l2norm: bool, per_channel: bool = True):
    onnx.save(tiny_onnx(seed=1, l2norm=l2norm), str(tmp_path / "tiny.onnx"))
    rng = np.random.default_rng(0)
    feeds = [{"image": rng.uniform(0, 1, (1, 2, 16, 24)).astype(np.float32)} for _ in range(4)]
    qdq = tmp_path / "tiny.ort.qdq.onnx"
    onnx.save(ort_quantize_static(tmp_path / "tiny.onnx", feeds, per_channel=per_channel), str(qdq))
    return qdq


@pytest.mark.parametrize("per_channel", [True, False], ids=["per_channel", "per_tensor"])
def test_compile_onnxruntime_quantize_static(tmp_path, per_channel):
    qdq = _ort_qdq(tmp_path, l2norm=False, per_channel=per_channel)
    _compile_qdq(qdq, tmp_path / "build")
    _per_op_within_one_lsb(import_qdq(load_model(str(qdq))))


def test_compile_gives_the_float_l2_norm_a_grid_of_its_own(tmp_path):
    """quantize_static leaves the L2 normalisation (ReduceL2, Clip, Div: our L2Norm) float: it gets an
    int8 grid calibrated on the built-in photos, said in the log, the summary and quant_report.json."""
    qdq = _ort_qdq(tmp_path, l2norm=True)
    logs: list[str] = []
    summary = compile_model(qdq, tmp_path / "build", verify_on="host", log=logs.append)
    assert summary["verification"]["identical"] is True
    assert summary["own_grids"] == ["div (L2Norm)"]
    report = json.loads((tmp_path / "build" / "quant_report.json").read_text())
    assert [(r["tensor"], r["kind"]) for r in report["own_grids"]] == [("desc", "L2Norm")]
    assert "grid of their own" in report["calibration"] and "calibration samples" in report["own_grids"][0]["from"]
    assert any("'desc' gets a grid of its own" in line for line in logs)
    assert "own grids" in format_summary(summary)


def test_compile_refuses_every_float_op_without_an_int8_kernel(tmp_path):
    """Three ops quantize_static leaves float and we have no int8 kernel for: exit 4 naming each at once."""
    from onnx import helper

    from tests.codegen.tiny import conv_node, model_of

    rng = np.random.default_rng(2)
    inits: list = []
    nodes = [conv_node("c1", "image", "c1o", (4, 2, 3, 3), rng, inits),
             conv_node("c2", "image", "c2o", (4, 2, 3, 3), rng, inits),
             helper.make_node("ReduceL2", ["c1o"], ["norm"], name="odd_reducel2", axes=[2, 3], keepdims=1),
             helper.make_node("Sum", ["c1o", "c2o"], ["total"], name="odd_sum"),
             helper.make_node("Mean", ["c1o", "c2o"], ["mean"], name="odd_mean")]
    onnx.save(model_of(nodes, "odd", (1, 2, 8, 8), ("norm", "total", "mean"), inits), str(tmp_path / "odd.onnx"))
    feeds = [{"image": rng.uniform(0, 1, (1, 2, 8, 8)).astype(np.float32)} for _ in range(2)]
    qdq = tmp_path / "odd.qdq.onnx"
    onnx.save(ort_quantize_static(tmp_path / "odd.onnx", feeds), str(qdq))
    with pytest.raises(UnsupportedModelError) as err:
        compile_model(qdq, tmp_path / "build", verify_on="host", log=lambda m: None)
    msg = str(err.value)
    assert err.value.exit_code == 4 and str(qdq) in msg and "3 float op(s)" in msg
    for node in ("odd_reducel2 (ReduceL2): no int8 kernel", "odd_sum (Sum)", "odd_mean (Mean)"):
        assert node in msg
    assert not (tmp_path / "build").exists()


SQUEEZENET_SIZE = 64   # the smallest input whose last map is more than 1x1 (3x3): the ReduceMean averages


@pytest.fixture(scope="module")
def squeezenet_qdq(tmp_path_factory):
    """SqueezeNet 1.1 (opset 17) by quantize_static (per channel, 8 of the built-in photos): its last
    op, the ReduceMean writing the logits, is left float."""
    from gideon_deploy.quant import default_calibration_source
    from gideon_deploy.quant.data import iter_calibration
    from gideon_deploy.zoo import corpus
    from gideon_deploy.zoo.corpus.export import onnx_bytes

    folder = tmp_path_factory.mktemp("squeezenet_qdq")
    spec = corpus.MODELS["squeezenet_1_1"]
    float_path = folder / "squeezenet_1_1.onnx"
    float_path.write_bytes(onnx_bytes(corpus.build("squeezenet_1_1"), spec.size, spec.outputs, 17, "squeezenet"))
    shape = (1, 3, SQUEEZENET_SIZE, SQUEEZENET_SIZE)
    feeds = [{"input": x} for x in iter_calibration(default_calibration_source(), shape, samples=8)]
    path = folder / "squeezenet_1_1.qdq.onnx"
    onnx.save(ort_quantize_static(float_path, feeds), str(path))
    last = onnx.load(str(path)).graph.node[-1]
    assert (last.op_type, list(last.output)) == ("ReduceMean", ["logits"])
    return path, shape


def test_compile_squeezenet_with_its_float_reducemean(squeezenet_qdq, tmp_path):
    """The ReduceMean quantize_static leaves float gets a grid of its own; the C is bit-exact with the
    interpreter; every op is within 1 LSB of onnxruntime's QDQ reference (the ReduceMean alone: float in
    onnxruntime, requantized to our grid)."""
    from gideon_deploy.quant import default_calibration_source
    from gideon_deploy.quant.float_left import grid_float_left

    path, shape = squeezenet_qdq
    summary = compile_model(path, tmp_path / "build", input_shapes={"input": shape}, verify_on="host",
                            log=lambda m: None)
    assert summary["verification"]["identical"] is True
    assert summary["own_grids"] == ["/head/ReduceMean (ReduceMean)"]

    qgraph, _ = int8_inputs(import_qdq(load_model(str(path), input_shapes={"input": shape})))
    qgraph, rows = grid_float_left(qgraph, path, default_calibration_source())
    _per_op_within_one_lsb(qgraph)


def test_squeezenet_float_left_region_end_to_end_on_unseen_photos(squeezenet_qdq, shared):
    """End to end on photos no calibration saw (../shared/images/train), the float-left region adds at
    most half an output step to the distance the int8 ops before it already have."""
    from gideon_deploy.frontend import qdq_reference_session
    from gideon_deploy.interp.int8 import dequantize_array, quantize_array
    from gideon_deploy.quant import default_calibration_source
    from gideon_deploy.quant.data import iter_calibration
    from gideon_deploy.quant.float_left import grid_float_left

    path, shape = squeezenet_qdq
    qgraph, _ = int8_inputs(import_qdq(load_model(str(path), input_shapes={"input": shape})))
    qgraph, rows = grid_float_left(qgraph, path, default_calibration_source())
    params = derive_params(qgraph)
    mid = next(op for op in qgraph.ops if op.name == "/head/ReduceMean").inputs[0]   # the last int8 tensor
    proto = onnx.load(str(path))
    mid_dq = next(n.output[0] for n in proto.graph.node if n.op_type == "DequantizeLinear" and n.input[0].startswith(mid))
    proto.graph.output.append(onnx.helper.make_tensor_value_info(mid_dq, onnx.TensorProto.FLOAT, None))
    session = qdq_reference_session(proto.SerializeToString())
    q_in, q_mid, q_out = (qgraph.tensor(n).quant for n in ("input", mid, "logits"))
    d_mid = d_out = 0.0
    photos = shared / "images" / "train"    # not the calibration photos
    for x in iter_calibration(photos, shape, samples=6):
        ours = run_int8(qgraph, params, {"input": quantize_array(x, q_in)}, outputs=["logits", mid])
        logits, theirs_mid = session.run(["logits", mid_dq], {"input": x})
        d_mid = max(d_mid, float(np.abs(dequantize_array(ours[mid], q_mid) - theirs_mid).max() / q_mid.scale))
        d_out = max(d_out, float(np.abs(dequantize_array(ours["logits"], q_out) - logits).max() / q_out.scale))
    # measured: the ReduceMean's input 6 of its steps from onnxruntime's (the int8 convs before it, each op
    # within 1 LSB), the dequantized logits 2.2 output steps; a mean of 9 values each 6 input steps off may be
    # 8.6 output steps off, plus half a step of the output's rounding
    assert d_out <= d_mid * float(q_mid.scale / q_out.scale) + 0.5 + 1e-4, (d_mid, d_out)
    assert d_out <= 3.0, d_out


def test_compile_an_st_model_zoo_network(shared, tmp_path):
    path = shared / "benchmarks" / "stm32n6" / "models" / ST_NETWORK
    summary, report = _compile_qdq(path, tmp_path / "build")
    manifest = json.loads((tmp_path / "build" / "gd_build.json").read_text())
    assert manifest["inputs"][0]["dtype"] == "int8"          # the file's uint8 input, as int8 (q - 128)
    qgraph, changed = int8_inputs(import_qdq(load_model(str(path))))
    assert changed == list(qgraph.inputs)
    _per_op_within_one_lsb(qgraph)


def test_compile_an_st_ssd_with_constant_anchors(shared, tmp_path):
    """ST's SSD has its anchors as a constant output: the C computes the other two, the anchors go to
    constant_outputs.npz with the values onnxruntime's QDQ reference outputs."""
    from gideon_deploy.frontend import qdq_reference_session

    path = shared / "benchmarks" / "stm32n6" / "models" / "st_ssd_mobilenet_v1_025_224_cocoperson.onnx"
    logs: list[str] = []
    summary = compile_model(path, tmp_path / "build", verify_on="host", log=logs.append)
    assert summary["verification"]["identical"] is True
    assert any("constant_outputs.npz" in line for line in logs)
    manifest = json.loads((tmp_path / "build" / "gd_build.json").read_text())
    assert len(manifest["outputs"]) == 2
    anchors = np.load(tmp_path / "build" / "constant_outputs.npz")
    session = qdq_reference_session(str(path))
    feed = {i.name: np.zeros(i.shape, np.uint8) for i in session.get_inputs()}
    assert list(anchors) == ["StatefulPartitionedCall:0"]
    np.testing.assert_allclose(anchors["StatefulPartitionedCall:0"],
                               session.run(["StatefulPartitionedCall:0"], feed)[0], rtol=0, atol=1e-6)
