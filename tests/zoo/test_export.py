"""Zoo exports against the torch modules on onnxruntime, their structure, figures and determinism."""
from __future__ import annotations

import collections
import math

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from gideon_deploy import imageio
from gideon_deploy.paths import calibration_dir

import torch  # noqa: E402 - the zoo needs torch; the venv and CI have it

from gideon_deploy import zoo  # noqa: E402
from gideon_deploy.zoo.gideon import GideonOutput, heatmap_from_logits  # noqa: E402
from gideon_deploy.zoo.init import synthetic_image  # noqa: E402

pytestmark = pytest.mark.torch
torch.set_num_threads(1)  # the test machine's cores are shared; one thread each is fastest overall

GIDEON_VARIANTS = [
    {},
    {"norm": "batchnorm"},
    {"act": "pwl", "height": 96, "width": 128},
    {"norm": "batchnorm", "act": "pwl", "height": 96, "width": 128},
    {"desc_dim": 8, "height": 96, "width": 128},
    {"desc_dim": 256, "height": 96, "width": 128},
    {"blocks": "conv,bottleneck,inception,residual,conv", "channels": 64, "height": 96, "width": 128},
    {"blocks": "bottleneck", "norm": "batchnorm", "height": 64, "width": 96},
]
_CACHE: dict = {}


def exported(name: str, **options):
    """(module, onnx bytes, figures), built once per option set."""
    key = (name, tuple(sorted(options.items())))
    if key not in _CACHE:
        module = zoo.build(name, **options)
        data, fig = zoo.onnx_model(name, module=module, **options)
        _CACHE[key] = (module, data, fig)
    return _CACHE[key]


def real_image(height: int, width: int) -> np.ndarray:
    """The first bundled calibration photo, grey, resized to height x width, in [0, 1]."""
    path = sorted(calibration_dir().glob("*.png"))[0]
    grey = imageio.to_gray(imageio.read_image(path))
    return (imageio.resize(grey, height, width).astype(np.float32) / 255.0)[None, None]


def compare_with_torch(module, data: bytes, image: np.ndarray) -> float:
    sess = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    heat, desc = sess.run(["heatmap", "descriptors"], {"image": image})
    with torch.no_grad():
        t_heat, t_desc = module(torch.from_numpy(image))
    assert heat.shape == tuple(t_heat.shape) and desc.shape == tuple(t_desc.shape)
    return max(float(np.abs(heat - t_heat.numpy()).max()), float(np.abs(desc - t_desc.numpy()).max()))


def check_interface(proto: onnx.ModelProto, height: int, width: int, desc_dim: int) -> None:
    dims = lambda vi: [d.dim_value for d in vi.type.tensor_type.shape.dim]  # noqa: E731
    assert [i.name for i in proto.graph.input] == ["image"]
    assert dims(proto.graph.input[0]) == [1, 1, height, width]
    assert [o.name for o in proto.graph.output] == ["heatmap", "descriptors"]
    assert dims(proto.graph.output[0]) == [1, 1, height, width]
    assert dims(proto.graph.output[1]) == [1, desc_dim, height // 8, width // 8]
    assert proto.opset_import[0].version == 17 and proto.producer_name == "gideon-deploy"


@pytest.mark.parametrize("options", GIDEON_VARIANTS, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default")
def test_gideon_variant_matches_torch(options):
    module, data, fig = exported("gideon", **options)
    opts = zoo.parse_options("gideon", **options)
    proto = onnx.load_from_string(data)
    check_interface(proto, opts.height, opts.width, opts.desc_dim)
    assert compare_with_torch(module, data, real_image(opts.height, opts.width)) < 1e-5
    assert compare_with_torch(module, data, synthetic_image(3, opts.height, opts.width).numpy()) < 1e-5
    ops = collections.Counter(n.op_type for n in proto.graph.node)
    n_norms = sum(1 for m in module.modules() if type(m).__name__ in ("Affine", "BatchNorm2d"))
    if opts.norm == "batchnorm":
        assert ops["BatchNormalization"] == n_norms and ops["Mul"] == 0
    else:
        assert ops["BatchNormalization"] == 0 and ops["Mul"] == n_norms
    if opts.act == "pwl":
        assert ops["Relu"] == 0 and ops["HardSigmoid"] > 0 and ops["Clip"] > 1
    else:
        assert ops["Relu"] > 0 and ops["HardSigmoid"] == 0
    for op in ("Softmax", "DepthToSpace", "ReduceL2", "Div"):
        assert ops[op] == 1, op
    assert fig["params"] == sum(p.numel() for p in module.parameters())


def test_superpoint_matches_torch():
    module, data, fig = exported("superpoint")
    check_interface(onnx.load_from_string(data), 192, 256, 256)
    assert compare_with_torch(module, data, real_image(192, 256)) < 1e-5


@pytest.mark.slow
def test_exports_are_byte_identical():
    for name, options in (("gideon", {}), ("gideon", {"norm": "batchnorm", "act": "pwl", "height": 96, "width": 128}),
                          ("superpoint", {"height": 64, "width": 64})):
        first = exported(name, **options)[1]
        again, _ = zoo.onnx_model(name, **options)
        assert again == first, (name, options)
    assert zoo.onnx_model("gideon", seed=1, height=32, width=32)[0] != zoo.onnx_model("gideon", height=32, width=32)[0]
    assert zoo.onnx_model("superpoint", height=64, width=64, seed=1)[0] != exported("superpoint", height=64, width=64)[1]


def test_metadata():
    proto = onnx.load_from_string(zoo.onnx_model("gideon", desc_dim=8, height=32, width=32,
                                                 adaptive_threshold=0.0625)[0])
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["model"] == "gideon" and meta["weights"] == "seeded"
    assert meta["adaptive_threshold"] == "0.0625"
    assert '"desc_dim":8' in meta["options"] and '"norm":"affine"' in meta["options"]
    assert [p.key for p in proto.metadata_props] == sorted(meta)
    assert "adaptive_threshold" not in {p.key for p in onnx.load_from_string(exported("gideon")[1]).metadata_props}


def onnx_conv_figures(proto: onnx.ModelProto) -> tuple[int, int]:
    """(int8 weight bytes, MACs) counted from the ONNX Conv nodes and inferred shapes."""
    inferred = onnx.shape_inference.infer_shapes(proto)
    inits = {i.name: list(i.dims) for i in inferred.graph.initializer}
    shapes = {v.name: [d.dim_value for d in v.type.tensor_type.shape.dim]
              for v in list(inferred.graph.value_info) + list(inferred.graph.output)}
    size, macs = 0, 0
    for node in inferred.graph.node:
        if node.op_type != "Conv":
            continue
        w = inits[node.input[1]]
        size += math.prod(w) + 4 * w[0]
        macs += math.prod(shapes[node.output[0]]) * math.prod(w[1:])
    return size, macs


def test_default_gideon_weight_size_and_macs():
    _, data, fig = exported("gideon")
    size, macs = onnx_conv_figures(onnx.load_from_string(data))
    assert (size, macs) == (fig["int8_weight_bytes"], fig["macs"])
    assert 550 * 1024 <= fig["int8_weight_bytes"] <= 650 * 1000  # 550..650 KB in either unit
    # The stem reaches 1/8 at once: the largest tensor is its first output, 16 x H/2 x W/2.
    assert fig["largest_activation_bytes"] == 16 * 96 * 128 < 827 * 1024
    # In file order without in-place ops the peak is that tensor and the affine Mul's copy of it.
    assert fig["peak_live_bytes"] == 2 * 16 * 96 * 128


def test_superpoint_macs_by_hand():
    """SuperPoint at 192x256, counted from the layer shapes (published: about 4.2 GMAC)."""
    h, w = 192, 256
    layers = [  # (cin, cout, k, resolution divisor)
        (1, 64, 3, 1), (64, 64, 3, 1), (64, 64, 3, 2), (64, 64, 3, 2), (64, 128, 3, 4), (128, 128, 3, 4),
        (128, 128, 3, 8), (128, 128, 3, 8), (128, 256, 3, 8), (256, 65, 1, 8), (128, 256, 3, 8), (256, 256, 1, 8)]
    by_hand = sum((h // s) * (w // s) * cout * cin * k * k for cin, cout, k, s in layers)
    params = sum(cout * cin * k * k + cout for cin, cout, k, _ in layers)
    _, data, fig = exported("superpoint")
    assert fig["macs"] == by_hand == 4_168_286_208
    assert onnx_conv_figures(onnx.load_from_string(data))[1] == by_hand
    assert fig["params"] == params == 1_300_865
    assert fig["largest_activation_bytes"] == 64 * h * w
    assert fig["peak_live_bytes"] == 2 * 64 * h * w  # conv1a's output and its ReLU


def test_norm_statistics_are_not_trivial():
    for options in ({"norm": "batchnorm"}, {}, {"norm": "batchnorm", "act": "pwl", "height": 96, "width": 128}):
        proto = onnx.load_from_string(exported("gideon", **options)[1])
        inits = {i.name: onnx.numpy_helper.to_array(i) for i in proto.graph.initializer}
        for node in proto.graph.node:
            if node.op_type == "BatchNormalization":
                gamma, beta, mean, var = (inits[n] for n in node.input[1:])
                assert np.abs(gamma - 1).max() > 0.1 and np.abs(beta).max() > 0.05
                assert np.abs(mean).max() > 1e-2 and np.abs(var - 1).max() > 0.05
            elif node.op_type in ("Mul", "Add") and node.input[1] in inits:
                value = inits[node.input[1]]
                assert value.shape[:2] == (1, value.size) and value.shape[2:] == (1, 1)
                assert np.abs(value - (1 if node.op_type == "Mul" else 0)).max() > 0.05


def test_affine_and_batchnorm_variants_compute_the_same_function():
    """Data-dependent init gives both norms the same statistics (see init.py)."""
    image = torch.from_numpy(real_image(192, 256))
    with torch.no_grad():
        a = exported("gideon")[0](image)
        b = exported("gideon", norm="batchnorm")[0](image)
    assert torch.allclose(a[0], b[0], atol=1e-4) and torch.allclose(a[1], b[1], atol=1e-4)


def test_seeded_weights_are_per_layer_and_leave_global_rng_alone():
    state = torch.random.get_rng_state()
    a = zoo.build("gideon").state_dict()
    b = zoo.build("gideon", desc_dim=128).state_dict()
    c = zoo.build("gideon", seed=1).state_dict()
    assert torch.equal(torch.random.get_rng_state(), state)
    assert torch.equal(a["stem.0.0.weight"], b["stem.0.0.weight"])
    assert torch.equal(a["desc_hidden.0.weight"], b["desc_hidden.0.weight"])
    assert not torch.equal(a["stem.0.0.weight"], c["stem.0.0.weight"])
    again = zoo.build("gideon").state_dict()
    assert all(torch.equal(v, again[k]) for k, v in a.items())


@pytest.mark.parametrize("name, options", [("gideon", {"height": 64, "width": 96}),
                                           ("gideon", {"norm": "batchnorm", "act": "pwl", "height": 64, "width": 96}),
                                           ("superpoint", {"height": 64, "width": 64})])
def test_training_forward_for_distillation(name, options):
    model = zoo.build(name, **options)
    opts = zoo.parse_options(name, **options)
    x = torch.from_numpy(real_image(opts.height, opts.width))
    with torch.no_grad():
        heat, desc = model(x)  # eval mode: the exported outputs
        out = model.forward_train(x)
    d = getattr(opts, "desc_dim", 256)
    assert isinstance(out, GideonOutput)
    assert out.logits.shape == (1, 65, opts.height // 8, opts.width // 8)
    assert out.descriptors_raw.shape == out.descriptors.shape == (1, d, opts.height // 8, opts.width // 8)
    assert torch.allclose(heatmap_from_logits(out.logits), heat) and torch.equal(out.descriptors, desc)
    assert torch.allclose(out.descriptors.norm(dim=1), torch.ones(1)), "descriptors are unit length"
    assert heat.shape == (1, 1, opts.height, opts.width) and 0 <= float(heat.min()) and float(heat.max()) <= 1
    model.train()
    train_out = model(x)
    assert isinstance(train_out, GideonOutput)
    (train_out.logits.logsumexp(1).mean() + train_out.descriptors_raw.square().mean()).backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing, missing
