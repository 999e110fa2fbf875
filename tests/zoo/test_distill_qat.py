"""Quantization-aware fine-tuning (zoo/distill/qat.py): its grids against the PTQ's, snapping, resume, errors.

Oracles: quant.quantize.quantize_weight on the folded graph `compile` quantizes
(snapped weights must already lie on its per-channel grid) and
quant.quantize.activation_qparams (the fake rounding must give its levels).
"""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, BadInputError
from tests.conftest import MODELS

pytestmark = pytest.mark.torch
torch = pytest.importorskip("torch")

from gideon_deploy.zoo import build  # noqa: E402
from gideon_deploy.zoo.distill import DistillConfig, distill  # noqa: E402
from gideon_deploy.zoo.distill.qat import ActObserver, prepare_qat, release_qat, snap_weights  # noqa: E402
from gideon_deploy.zoo.onnx_export import onnx_bytes  # noqa: E402

TEACHER = MODELS / "alike-t_192x256.onnx"
SMALL = {"blocks": "inception,residual,bottleneck", "channels": 16}


def _folded_conv_weights(module, tmp_path) -> dict[str, np.ndarray]:
    path = tmp_path / "m.onnx"
    path.write_bytes(onnx_bytes(module, 64, 64, {}))
    return _folded_file_weights(path)


def _folded_file_weights(path) -> dict[str, np.ndarray]:
    """The folded conv weights `compile` quantizes, by op name."""
    from gideon_deploy.frontend import load_model
    from gideon_deploy.quant.prefold import fold_for_int8, split_channel_slices

    graph = split_channel_slices(fold_for_int8(load_model(str(path))))
    return {op.name: np.asarray(graph.tensors[op.inputs[1]].data) for op in graph.ops if op.kind == "Conv"}


def _grid_error(weights: dict[str, np.ndarray]) -> float:
    """Largest |w - dequantized int8 w| / step over every folded conv, on the PTQ's own grid."""
    from gideon_deploy.quant.quantize import quantize_weight

    worst = 0.0
    for w in weights.values():
        q, info = quantize_weight(w, 0)
        step = info.scale.astype(np.float64).reshape(-1, 1, 1, 1)
        worst = max(worst, float(np.max(np.abs(w - q * step) / step)))
    return worst


def _trained_a_little(seed: int = 1):
    model = build("gideon", seed=seed, **SMALL).train()
    prepare_qat(model)
    opt = torch.optim.SGD(model.parameters(), lr=1e-3)
    g = torch.Generator().manual_seed(seed)
    for _ in range(2):
        out = model.forward_train(torch.rand(2, 1, 64, 64, generator=g))
        loss = out.logits.square().mean() + out.descriptors_raw.square().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert torch.isfinite(loss)
    return model


def test_snapped_weights_lie_on_the_int8_grid_of_the_folded_graph(tmp_path):
    model = _trained_a_little()
    release_qat(model)
    model.eval()
    before = _folded_conv_weights(model, tmp_path)
    assert _grid_error(before) > 0.1          # a trained float model is off the grid
    n = snap_weights(model)
    after = _folded_conv_weights(model, tmp_path)
    assert n == len(after) and _grid_error(after) < 1e-4
    # snapping moves each weight by at most half a step of its channel
    from gideon_deploy.quant.quantize import quantize_weight

    for name, w in before.items():
        step = quantize_weight(w, 0)[1].scale.astype(np.float64).reshape(-1, 1, 1, 1)
        assert np.max(np.abs(after[name] - w) / step) <= 0.5 + 1e-4, name


def test_the_snapped_float_model_computes_what_the_fake_weights_did(tmp_path):
    model = _trained_a_little()
    for obs in model._qat_observers.values():   # weights only: no activation rounding in this comparison
        obs.lo = obs.hi = 0.0
    model.eval()
    x = torch.rand(1, 1, 64, 64, generator=torch.Generator().manual_seed(5))
    with torch.no_grad():
        fake = model.forward_train(x).logits
        release_qat(model)
        snap_weights(model)
        snapped = model.forward_train(x).logits
    assert torch.allclose(fake, snapped, rtol=1e-4, atol=1e-5)


def test_activation_rounding_gives_the_ptq_levels_and_a_straight_through_gradient():
    from gideon_deploy.quant.quantize import activation_qparams

    obs = ActObserver()
    module = torch.nn.Identity().train()
    x = torch.linspace(-0.7, 2.3, 301)
    obs(module, (), x)                          # the range: [-0.7, 2.3]
    assert (obs.lo, obs.hi) == pytest.approx((-0.7, 2.3))
    module.eval()                               # eval does not widen it
    wide = (torch.rand(801, generator=torch.Generator().manual_seed(2)) * 8 - 3).requires_grad_()
    y = obs(module, (), wide)
    assert (obs.lo, obs.hi) == pytest.approx((-0.7, 2.3))
    s, zp = activation_qparams(obs.lo, obs.hi)
    q = np.clip(np.round(wide.detach().numpy().astype(np.float64) / float(s)) + int(zp), -128, 127)
    assert np.allclose(y.detach().numpy(), (q - int(zp)) * float(s), atol=1e-6)
    y.sum().backward()
    inside = (wide.detach() >= (-128 - int(zp)) * float(s)) & (wide.detach() <= (127 - int(zp)) * float(s))
    assert torch.equal(wide.grad, inside.float())
    assert inside.any() and not inside.all()


def test_batchnorm_students_are_refused():
    with pytest.raises(BadInputError, match="--qat: the student has BatchNorm"):
        prepare_qat(build("gideon", norm="batchnorm", **SMALL))


def test_cli_qat_with_batchnorm_is_bad_input_before_the_teacher_runs(shared, photos, tmp_path):
    r = CliRunner().invoke(main, ["zoo", "distill", "--teacher", str(TEACHER), "--images", str(photos),
                                  "--qat", "teacher", "--norm", "batchnorm", "--checkpoint", str(tmp_path / "ck"),
                                  "-o", str(tmp_path / "o.onnx")])
    assert r.exit_code == EXIT_BAD_INPUT and "--qat" in r.output and "BatchNorm" in r.output
    assert not (tmp_path / "o.onnx").exists() and not list((tmp_path / "ck").glob("targets-*"))


def test_qat_distill_resumes_to_the_same_bytes_and_records_itself(shared, photos, tmp_path):
    out, ck = tmp_path / "q.onnx", tmp_path / "ck"
    tiny = {"blocks": "conv", "channels": 16}
    cfg = lambda n: DistillConfig(steps=n, batch=2, crop=64, augs=1, val_every=2, qat="teacher")  # noqa: E731
    distill(TEACHER, [photos], out, student=tiny, config=cfg(2), checkpoint=ck)
    s = distill(TEACHER, [photos], out, student=tiny, config=cfg(4), checkpoint=ck)
    assert s["steps_this_run"] == 2
    again = tmp_path / "again.onnx"
    distill(TEACHER, [photos], again, student=tiny, config=cfg(4), checkpoint=tmp_path / "ck2")
    assert again.read_bytes() == out.read_bytes()
    meta = {p.key: p.value for p in onnx.load(out).metadata_props}
    assert json.loads(meta["distill"])["qat"] == "teacher"
    assert _grid_error(_folded_file_weights(out)) < 1e-4      # the written weights are the int8-rounded ones
    plain = tmp_path / "plain.onnx"
    distill(TEACHER, [photos], plain, student=tiny, config=DistillConfig(steps=4, batch=2, crop=64, augs=1,
                                                                         val_every=2), checkpoint=tmp_path / "ck3")
    assert plain.read_bytes() != out.read_bytes() and _grid_error(_folded_file_weights(plain)) > 0.1


def test_self_qat_needs_a_start_and_learns_the_start_float_outputs(shared, photos, tmp_path):
    tiny = {"blocks": "conv", "channels": 16}
    with pytest.raises(BadInputError, match="--qat self .* --init"):
        distill(TEACHER, [photos], tmp_path / "x.onnx", student=tiny,
                config=DistillConfig(steps=1, qat="self"), checkpoint=tmp_path / "ck0")
    with pytest.raises(BadInputError, match="--qat int4: choose one of teacher, self"):
        distill(TEACHER, [photos], tmp_path / "x.onnx", student=tiny,
                config=DistillConfig(steps=1, qat="int4"), checkpoint=tmp_path / "ck0")
    start = tmp_path / "start.onnx"
    distill(TEACHER, [photos], start, student=tiny,
            config=DistillConfig(steps=3, batch=2, crop=64, augs=1, val_every=3), checkpoint=tmp_path / "ck1")
    cfg = DistillConfig(steps=6, batch=2, crop=64, augs=1, val_every=3, qat="self", init=str(start), lr=1e-3)
    s = distill(TEACHER, [photos], tmp_path / "q.onnx", student=tiny, config=cfg, checkpoint=tmp_path / "ck2")
    # the losses are against the start's own outputs: small (a teacher's are above 1 here)
    assert all(0 < h["val"] < 0.5 for h in s["history"]) and len(s["history"]) == 2
    teacher = distill(TEACHER, [photos], tmp_path / "t.onnx", student=tiny, checkpoint=tmp_path / "ck3",
                      config=DistillConfig(steps=6, batch=2, crop=64, augs=1, val_every=3, qat="teacher",
                                           init=str(start), lr=1e-3))
    assert all(h["val"] > 1.0 for h in teacher["history"])
    assert _grid_error(_folded_file_weights(tmp_path / "q.onnx")) < 1e-4


def test_onnx_scope_follows_torch_export_names():
    from gideon_deploy.zoo.distill.qat import onnx_scope

    assert onnx_scope("body.1.branch.1") == "/body/body.1/branch/branch.1/"
    assert onnx_scope("stem.0") == "/stem/stem.0/" and onnx_scope("det_out") == "/det_out/"


def test_deployment_grids_make_the_qat_forward_onnxruntime_qdq_reference(tmp_path):
    """On compile's grids the QAT forward is the QDQ model's arithmetic: float ops on int8-rounded tensors.

    Oracle: onnxruntime (optimizations off) on the QDQ export of the same start, calibrated on the
    same photos, every rounded tensor read out. The first layers agree to the level (later ones drift
    by the rare tie decided the other way, which their sums spread); on every tensor the QAT forward
    is closer to the QDQ model than the float32 forward is."""
    import onnxruntime as ort

    from gideon_deploy.quant.prefold import fold_for_int8
    from gideon_deploy.frontend import load_model
    from gideon_deploy.imageio import read_image
    from gideon_deploy.quant import default_calibration_source, export_qdq, quantize_model
    from gideon_deploy.zoo.distill.qat import INPUT, deployment_grids, onnx_scope

    model = build("gideon", seed=4, **SMALL).eval()
    start = tmp_path / "start.onnx"
    start.write_bytes(onnx_bytes(model, 64, 64, {}))
    calib = default_calibration_source()
    grids = deployment_grids(model, start, calib)
    qgraph, _, _ = quantize_model(fold_for_int8(load_model(str(start))), calib, quiet=True, with_qdq=False)
    order = [o for op in qgraph.ops for o in op.outputs
             if not qgraph.tensors[o].is_const and qgraph.tensors[o].quant is not None]
    tensor = {n: [o for o in order if o.startswith(onnx_scope(n))][-1] for n in grids if n != INPUT}
    qdq = export_qdq(qgraph)
    produced = {o for node in qdq.graph.node for o in node.output}
    read = {n: t + "__dq" if t + "__dq" in produced else t for n, t in tensor.items()}
    for t in read.values():
        qdq.graph.output.append(onnx.helper.make_value_info(t, onnx.TypeProto()))
    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_DISABLE_ALL
    sess = ort.InferenceSession(qdq.SerializeToString(), opts, providers=["CPUExecutionProvider"])
    img = read_image(sorted(calib.glob("*.png"))[0])
    img = img if img.ndim == 2 else img[..., 0]
    x = img[100:164, 100:164][None, None].astype(np.float32) / np.float32(255.0)
    want = dict(zip([o.name for o in sess.get_outputs()], sess.run(None, {sess.get_inputs()[0].name: x})))

    def captured(m):
        seen = {}
        hooks = [mod.register_forward_hook(lambda _m, _i, o, n=n: seen.__setitem__(n, o.detach().numpy()))
                 for n, mod in m.named_modules() if n in tensor]
        with torch.no_grad():
            m(torch.from_numpy(x))
        for h in hooks:
            h.remove()
        return seen

    plain = captured(model)
    assert len(prepare_qat(model, grids)) == len(grids)
    fake = captured(model)
    for n in tensor:
        step = (grids[n][1] - grids[n][0]) / 255
        e_fake = np.abs(fake[n] - want[read[n]]) / step
        e_plain = np.abs(plain[n] - want[read[n]]) / step
        assert e_fake.mean() < e_plain.mean(), n
    level = lambda n: np.mean(np.abs(fake[n] - want[read[n]]) < 0.5 * (grids[n][1] - grids[n][0]) / 255)  # noqa: E731
    assert level("stem.0") > 0.999 and level("stem.1") > 0.99
