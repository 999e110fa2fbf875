"""Bad inputs through the real CLI: each gives its exit code (errors.py) and a message naming the culprit.

Every case runs the command in-process with click's CliRunner (the same
``main`` group and its GideonError -> exit code mapping as the installed
``gideon-deploy``); two cases also run ``python -m gideon_deploy`` in a
subprocess. Each asserts the exit code, that the output names the file, node
or tensor at fault, and that no traceback or "internal error" reaches the user.

The models are built with onnx.helper in a temporary folder; the calibration
folders hold real files of the wrong kind (the bundled photos, resized or
recoloured). Nothing here reads ../shared.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_BUDGET, EXIT_OK, EXIT_UNSUPPORTED, EXIT_USAGE
from gideon_deploy.paths import calibration_dir, targets_dir
from tests.hardening.models import assert_clean, run_cli
from tests.hardening.models import save as _write

MODEL_COMMANDS = ["inspect", "fold", "quantize", "plan", "check", "compile"]
CALIB_COMMANDS = ["quantize", "plan", "check", "compile"]
TARGET_COMMANDS = ["plan", "check", "compile"]


# ----------------------------------------------------------------------------- models

def _vi(name, shape, elem=TensorProto.FLOAT):
    return helper.make_tensor_value_info(name, elem, shape)


def _model(nodes, inputs, outputs, inits=None) -> onnx.ModelProto:
    inits = [numpy_helper.from_array(np.asarray(v), k) for k, v in (inits or {}).items()]
    graph = helper.make_graph(nodes, "hardening", inputs, outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    return model


def _weights(w=None):
    rng = np.random.default_rng(0)
    return {"w1": rng.standard_normal((4, 1, 3, 3)).astype(np.float32) if w is None else w,
            "b1": np.zeros(4, np.float32), "w2": rng.standard_normal((4, 4, 3, 3)).astype(np.float32),
            "b2": np.full(4, 0.1, np.float32)}


def _conv_net(shape=(1, 1, 32, 32), w1=None) -> onnx.ModelProto:
    """conv1 -> relu1 -> conv2: a small valid float model with input 'x'."""
    nodes = [helper.make_node("Conv", ["x", "w1", "b1"], ["y"], pads=[1, 1, 1, 1], name="conv1"),
             helper.make_node("Relu", ["y"], ["z"], name="relu1"),
             helper.make_node("Conv", ["z", "w2", "b2"], ["out"], pads=[1, 1, 1, 1], name="conv2")]
    return _model(nodes, [_vi("x", list(shape))], [_vi("out", None)], _weights(w1))


def _cycle() -> onnx.ModelProto:
    nodes = [helper.make_node("Add", ["x", "back"], ["a"], name="add_a"),
             helper.make_node("Relu", ["a"], ["back"], name="relu_back")]
    return _model(nodes, [_vi("x", [1, 1, 8, 8])], [_vi("a", None)])


def _missing_initializer() -> onnx.ModelProto:
    m = _conv_net()
    keep = [t for t in m.graph.initializer if t.name != "w2"]
    del m.graph.initializer[:]
    m.graph.initializer.extend(keep)
    return m


def _bad_weight(value: float) -> onnx.ModelProto:
    w = _weights()["w1"].copy()
    w[2, 0, 1, 1] = value
    return _conv_net(w1=w)


def _unsupported() -> onnx.ModelProto:
    """Three different unsupported ops: every command names all three at once, exit 4."""
    w = _weights()
    nodes = [helper.make_node("Conv", ["x", "w1", "b1"], ["y"], pads=[1, 1, 1, 1], name="conv1"),
             helper.make_node("Hardmax", ["y"], ["h"], name="odd_hardmax"),
             helper.make_node("Relu", ["h"], ["r"], name="relu1"),
             helper.make_node("LRN", ["r"], ["n"], size=3, name="odd_lrn"),
             helper.make_node("Einsum", ["n"], ["out"], equation="nchw->nchw", name="odd_einsum")]
    return _model(nodes, [_vi("x", [1, 1, 16, 16])], [_vi("out", None)], {"w1": w["w1"], "b1": w["b1"]})


def _bn_negative_variance() -> onnx.ModelProto:
    w = _weights()
    ones = np.ones(4, np.float32)
    nodes = [helper.make_node("Conv", ["x", "w1", "b1"], ["y"], pads=[1, 1, 1, 1], name="conv1"),
             helper.make_node("BatchNormalization", ["y", "bn_scale", "bn_bias", "bn_mean", "bn_var"], ["out"],
                              name="bn1")]
    return _model(nodes, [_vi("x", [1, 1, 32, 32])], [_vi("out", None)],
                  {"w1": w["w1"], "b1": w["b1"], "bn_scale": ones, "bn_bias": ones, "bn_mean": ones,
                   "bn_var": -ones})


def _stride_zero() -> onnx.ModelProto:
    w = _weights()
    nodes = [helper.make_node("Conv", ["x", "w1", "b1"], ["out"], strides=[0, 0], name="conv_stride0")]
    return _model(nodes, [_vi("x", [1, 1, 32, 32])], [_vi("out", None)], {"w1": w["w1"], "b1": w["b1"]})


def _huge_constant() -> onnx.ModelProto:
    nodes = [helper.make_node("ConstantOfShape", ["shape"], ["big"], name="make_big"),
             helper.make_node("Add", ["x", "big"], ["out"], name="add_big")]
    return _model(nodes, [_vi("x", [1, 1, 1, 1])], [_vi("out", None)],
                  {"shape": np.array([1, 1, 65536, 65536], np.int64)})


# case: (file name, builder, exit code, strings the message must contain)
MODEL_CASES = {
    "truncated": (lambda: (b := _conv_net().SerializeToString())[: len(b) // 3],
                  EXIT_BAD_INPUT,
                  ["truncated.onnx", "not a readable ONNX model"]),
    "random_bytes": (lambda: np.random.default_rng(1).integers(0, 256, 4096, dtype=np.uint8).tobytes(),
                     EXIT_BAD_INPUT, ["random_bytes.onnx", "ONNX"]),
    "empty_file": (lambda: b"", EXIT_BAD_INPUT, ["empty_file.onnx", "not an ONNX model"]),
    "cycle": (_cycle, EXIT_BAD_INPUT, ["cycle.onnx", "cycle", "add_a"]),
    "missing_initializer": (_missing_initializer, EXIT_BAD_INPUT, ["missing_initializer.onnx", "conv2", "'w2'"]),
    "nan_weight": (lambda: _bad_weight(np.nan), EXIT_BAD_INPUT, ["nan_weight.onnx", "'w1'", "NaN"]),
    "inf_weight": (lambda: _bad_weight(np.inf), EXIT_BAD_INPUT, ["inf_weight.onnx", "'w1'", "inf"]),
    # a dim_value <= 0 is a dynamic dim: the error asks for --input-shape
    "zero_dim": (lambda: _conv_net((1, 1, 0, 32)), EXIT_BAD_INPUT,
                 ["zero_dim.onnx", "'x'", "[1, 1, 0, 32]", "--input-shape"]),
    "negative_dim": (lambda: _conv_net((1, 1, -4, 32)), EXIT_BAD_INPUT,
                     ["negative_dim.onnx", "'x'", "[1, 1, -4, 32]", "--input-shape"]),
    "absurd_input": (lambda: _conv_net((1, 1, 65536, 65536)), EXIT_BAD_INPUT,
                     ["absurd_input.onnx", "'x'", "(1, 1, 65536, 65536)", "--input-shape"]),
    "absurd_constant": (_huge_constant, EXIT_BAD_INPUT, ["absurd_constant.onnx", "make_big", "'big'"]),
    "unsupported_ops": (_unsupported, EXIT_UNSUPPORTED,
                        ["unsupported_ops.onnx", "3 unsupported node(s)", "odd_hardmax: Hardmax",
                         "odd_lrn: LRN", "odd_einsum: Einsum"]),
    "stride_zero": (_stride_zero, EXIT_UNSUPPORTED, ["stride_zero.onnx", "conv_stride0", "strides [0, 0]"]),
}


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("bad_models")
    paths = {name: _write(folder, f"{name}.onnx", build()) for name, (build, _, _) in MODEL_CASES.items()}
    paths["good"] = _write(folder, "good.onnx", _conv_net())
    paths["bn_negative_variance"] = _write(folder, "bn_negative_variance.onnx", _bn_negative_variance())
    dynamic = _conv_net(("N", "C", "H", "W"))
    paths["dynamic"] = _write(folder, "dynamic.onnx", dynamic)
    return paths


# ----------------------------------------------------------------------------- running

def _extra(command: str, tmp: Path) -> list[str]:
    return {"fold": ["-o", str(tmp / "folded.onnx")], "quantize": ["-o", str(tmp / "q.qdq.onnx"), "--quiet"],
            "check": ["--max-activations", "1MiB"], "compile": ["-o", str(tmp / "BUILD"), "--samples", "2"]}.get(
        command, [])




# ----------------------------------------------------------------------------- bad models

@pytest.mark.parametrize("command", MODEL_COMMANDS)
@pytest.mark.parametrize("case", sorted(MODEL_CASES))
def test_bad_model(models, tmp_path, case, command):
    _, expected, names = MODEL_CASES[case]
    code, out, result = run_cli(command, models[case], *_extra(command, tmp_path))
    assert_clean(code, out, result, expected, names)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a failed command left output behind"


def test_failed_compile_keeps_the_previous_build(models, tmp_path):
    """A good BUILD, then a compile of a broken model into it: the error, and the good BUILD untouched."""
    build = tmp_path / "BUILD"
    code, out, result = run_cli("compile", models["good"], "-o", build, "--samples", "2")
    assert_clean(code, out, result, EXIT_OK, [])
    before = {p.relative_to(build): p.read_bytes() for p in sorted(build.rglob("*")) if p.is_file()}
    for case in ("truncated", "unsupported_ops", "nan_weight"):
        code, out, result = run_cli("compile", models[case], "-o", build, "--samples", "2")
        assert_clean(code, out, result, MODEL_CASES[case][1], [f"{case}.onnx"])
        after = {p.relative_to(build): p.read_bytes() for p in sorted(build.rglob("*")) if p.is_file()}
        assert after == before, case
    assert sorted(p.name for p in tmp_path.iterdir()) == ["BUILD"]


@pytest.mark.parametrize("command", MODEL_COMMANDS)
def test_absurd_input_shape_option(models, tmp_path, command):
    """A 1x1x65536x65536 input given on the command line to a model with free dimensions."""
    code, out, result = run_cli(command, models["dynamic"], "--input-shape", "x=1,1,65536,65536",
                                *_extra(command, tmp_path))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["dynamic.onnx", "'x'", "65536", "--input-shape"])


@pytest.mark.parametrize("value, expected, names", [
    ("x=1,1,0,32", EXIT_USAGE, ["--input-shape", "x=1,1,0,32", "positive"]),
    ("x=1,1,-3,32", EXIT_USAGE, ["--input-shape", "x=1,1,-3,32", "positive"]),
    ("x=one,1,32,32", EXIT_USAGE, ["--input-shape", "x=one,1,32,32", "integers"]),
    ("1,1,32,32", EXIT_USAGE, ["--input-shape", "1,1,32,32", "NAME=D0,D1"]),
    ("image=1,1,32,32", EXIT_BAD_INPUT, ["'image'", "not a model input", "['x']"]),
])
@pytest.mark.parametrize("command", ["inspect", "plan", "compile"])
def test_bad_input_shape_option(models, tmp_path, command, value, expected, names):
    """A malformed value is a usage error (2); a well-formed one that does not fit the model is bad input (3)."""
    code, out, result = run_cli(command, models["dynamic"], "--input-shape", value, *_extra(command, tmp_path))
    assert_clean(code, out, result, expected, names)


@pytest.mark.parametrize("command", MODEL_COMMANDS)
def test_missing_model_file(tmp_path, command):
    """A model path that does not exist is bad input (exit 3, 'unreadable file'), naming the path."""
    code, out, result = run_cli(command, tmp_path / "nope.onnx", *_extra(command, tmp_path))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["nope.onnx"])


@pytest.mark.parametrize("command", ["quantize", "plan", "compile"])
def test_batchnorm_negative_variance_names_the_node(models, tmp_path, command):
    """A BatchNormalization with a negative variance makes NaN: the message must name bn1 / bn_var."""
    code, out, result = run_cli(command, models["bn_negative_variance"], *_extra(command, tmp_path))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["bn_negative_variance.onnx"])
    assert "bn1" in out or "bn_var" in out, out


def test_fold_rejects_batchnorm_negative_variance(models, tmp_path):
    code, out, result = run_cli("fold", models["bn_negative_variance"], "-o", tmp_path / "f.onnx")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["bn_negative_variance.onnx", "bn1"])


# ----------------------------------------------------------------------------- calibration data

def _calib_cases(root: Path) -> dict[str, tuple[Path, int, list[str]]]:
    rng = np.random.default_rng(2)
    cases = {}

    def folder(name):
        path = root / name
        path.mkdir()
        return path

    empty = folder("empty")
    cases["empty"] = (empty, EXIT_BAD_INPUT, [str(empty), "holds no images"])
    text = folder("text_only")
    (text / "notes.txt").write_text("not an image")
    cases["text_only"] = (text, EXIT_BAD_INPUT, [str(text), "holds no images"])
    corrupt = folder("corrupt")
    cv2.imwrite(str(corrupt / "a.png"), rng.integers(0, 255, (40, 40), dtype=np.uint8))
    (corrupt / "b.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    cases["corrupt_image"] = (corrupt, EXIT_BAD_INPUT, [str(corrupt / "b.png"), "cannot read image"])
    shape = folder("npy_wrong_shape")
    np.save(shape / "a.npy", np.zeros((1, 3, 32, 32), np.float32))
    cases["npy_wrong_shape"] = (shape, EXIT_BAD_INPUT, [str(shape / "a.npy"), "(1, 3, 32, 32)", "(1, 1, 32, 32)"])
    nan = folder("npy_nan")
    arr = np.zeros((1, 1, 32, 32), np.float32)
    arr[0, 0, 3, 4] = np.nan
    np.save(nan / "a.npy", arr)
    cases["npy_nan"] = (nan, EXIT_BAD_INPUT, [str(nan / "a.npy"), "NaN"])
    garbage = folder("npy_garbage")
    (garbage / "a.npy").write_bytes(b"\x93NUMPY\x20\x67 garbage")
    cases["npy_garbage"] = (garbage, EXIT_BAD_INPUT, [str(garbage / "a.npy"), "cannot read array file"])
    not_folder = root / "calib.txt"
    not_folder.write_text("x")
    cases["a_text_file"] = (not_folder, EXIT_BAD_INPUT, [str(not_folder)])
    return cases


@pytest.fixture(scope="module")
def calib(tmp_path_factory):
    return _calib_cases(tmp_path_factory.mktemp("calib"))


@pytest.mark.parametrize("command", CALIB_COMMANDS)
@pytest.mark.parametrize("case", ["empty", "text_only", "corrupt_image", "npy_wrong_shape", "npy_nan",
                                  "npy_garbage", "a_text_file"])
def test_bad_calibration(models, calib, tmp_path, case, command):
    path, expected, names = calib[case]
    code, out, result = run_cli(command, models["good"], "--calib", path, *_extra(command, tmp_path))
    assert_clean(code, out, result, expected, names)
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a failed command left output behind"


def test_dangling_image_link_names_the_folder(models, tmp_path):
    """An image that is a dangling symlink (unreadable): a clean error naming the folder."""
    folder = tmp_path / "links"
    folder.mkdir()
    (folder / "a.png").symlink_to(tmp_path / "gone.png")
    code, out, result = run_cli("quantize", models["good"], "--calib", folder, "-o", tmp_path / "q.qdq.onnx")
    assert_clean(code, out, result, EXIT_BAD_INPUT, [str(folder)])


@pytest.fixture(scope="module")
def odd_images(tmp_path_factory) -> Path:
    """Real photos of the wrong size (one smaller than the model input) and of 3 and 4 channels."""
    folder = tmp_path_factory.mktemp("odd_images")
    photos = sorted(calibration_dir().glob("*.png"))[:2]
    big = cv2.imread(str(photos[0]), cv2.IMREAD_COLOR)                        # 3 channels, larger
    small = cv2.resize(cv2.imread(str(photos[1]), cv2.IMREAD_COLOR), (12, 9))  # smaller than 32x32
    rgba = cv2.cvtColor(big, cv2.COLOR_BGR2BGRA)                               # 4 channels
    for name, image in (("big_rgb.png", big), ("small_rgb.png", small), ("rgba.png", rgba)):
        cv2.imwrite(str(folder / name), image)
    return folder


def test_quantize_says_how_odd_images_were_resized(models, odd_images, tmp_path):
    """Images of another size/channel count are converted (grayscale, resized to cover, cropped): it says so."""
    code, out, result = run_cli("quantize", models["good"], "--calib", odd_images, "-o", tmp_path / "q.qdq.onnx",
                                "--quiet")
    assert_clean(code, out, result, EXIT_OK, ["grayscale", "resize (aspect kept) to cover 32x32",
                                              "centre crop to 32x32", "3 samples"])


def test_compile_says_how_odd_images_were_resized(models, odd_images, tmp_path):
    code, out, result = run_cli("compile", models["good"], "--calib", odd_images, "-o", tmp_path / "BUILD")
    assert_clean(code, out, result, EXIT_OK, ["grayscale", "resize (aspect kept) to cover 32x32"])


# ----------------------------------------------------------------------------- target files

def _target_text() -> str:
    return (targets_dir() / "stm32n6" / "target.toml").read_text()


TARGET_CASES = {
    "wrong_type": (lambda t: t.replace("schema = 1", 'schema = "one"', 1), ["wrong_type.toml", "'schema'",
                                                                            "must be int", "'one'"]),
    "unknown_key": (lambda t: t.replace("schema = 1", "schema = 1\nbogus_key = 3", 1),
                    ["unknown_key.toml", "unknown key 'bogus_key'"]),
    "parsec_size": (lambda t: t.replace('size = "624 KiB"', 'size = "12 parsecs"', 1),
                    ["parsec_size.toml", "region[1].size", "'12 parsecs'"]),
    "base_not_int": (lambda t: t.replace("base = 0x34064000", 'base = "somewhere"', 1),
                     ["base_not_int.toml", "region[1].base", "must be int"]),
    "not_toml": (lambda t: t[:400] + "\n[[region\n", ["not_toml.toml", "not valid TOML", "line"]),
    "empty": (lambda t: "", ["empty.toml"]),
}


@pytest.fixture(scope="module")
def targets(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("targets")
    text = _target_text()
    paths = {}
    for name, (edit, _) in TARGET_CASES.items():
        changed = edit(text)
        assert changed != text
        paths[name] = folder / f"{name}.toml"
        paths[name].write_text(changed)
    return paths


@pytest.mark.parametrize("command", TARGET_COMMANDS)
@pytest.mark.parametrize("case", sorted(TARGET_CASES))
def test_bad_target_file(models, targets, tmp_path, case, command):
    code, out, result = run_cli(command, models["good"], "--target", targets[case], *_extra(command, tmp_path))
    assert_clean(code, out, result, EXIT_BAD_INPUT, TARGET_CASES[case][1])
    assert sorted(p.name for p in tmp_path.iterdir()) == [], "a failed command left output behind"


@pytest.mark.parametrize("command", TARGET_COMMANDS)
def test_unknown_target_name(models, tmp_path, command):
    code, out, result = run_cli(command, models["good"], "--target", "stm32h7", *_extra(command, tmp_path))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["'stm32h7'", "stm32n6"])


# ----------------------------------------------------------------------------- sizes

BAD_SIZES = ["12 parsecs", "-3KB", "1e9", "", "MiB", "1.5.2 MiB"]


@pytest.mark.parametrize("size", BAD_SIZES)
@pytest.mark.parametrize("option", ["--max-activations", "--max-weights"])
def test_check_bad_size(models, option, size):
    code, out, result = run_cli("check", models["good"], option, size)
    assert_clean(code, out, result, EXIT_USAGE, [option, repr(size), "1MiB"])


@pytest.mark.parametrize("size", BAD_SIZES)
@pytest.mark.parametrize("option", ["--budget-activations", "--budget-weights"])
def test_compile_bad_size(models, tmp_path, option, size):
    out_dir = tmp_path / "BUILD"
    code, out, result = run_cli("compile", models["good"], option, size, "-o", out_dir)
    assert_clean(code, out, result, EXIT_USAGE, [option, repr(size)])
    assert not out_dir.exists()


def test_check_good_sizes_pass_and_fail_cleanly(models):
    code, out, result = run_cli("check", models["good"], "--max-activations", "1 MiB", "--max-weights", "1.5KB")
    assert_clean(code, out, result, EXIT_OK, ["ok:"])
    code, out, result = run_cli("check", models["good"], "--max-activations", "100B")
    assert_clean(code, out, result, EXIT_BUDGET, ["activations", "good.onnx"])


# ----------------------------------------------------------------------------- the real entry point

@pytest.mark.slow
@pytest.mark.parametrize("case, command", [("random_bytes", "plan"), ("unsupported_ops", "compile")])
def test_subprocess_entry_point(models, tmp_path, case, command):
    """`python -m gideon_deploy` (a fresh interpreter): exit code and a one-line message on stderr."""
    _, expected, names = MODEL_CASES[case]
    proc = subprocess.run([sys.executable, "-m", "gideon_deploy", command, str(models[case]),
                           *_extra(command, tmp_path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == expected, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert proc.stderr.startswith("error: ")
    for name in names:
        assert name in proc.stderr


# ----------------------------------------------------------------------------- output paths, option values

def _unwritable(tmp: Path) -> Path:
    return tmp / "no_such_folder" / "out"


@pytest.mark.parametrize("command, args, names", [
    ("inspect", ["--json", "{bad}.json"], ["--json", "no_such_folder", "does not exist"]),
    ("fold", ["-o", "{bad}.onnx"], ["no_such_folder", "does not exist"]),
    ("quantize", ["-o", "{bad}.qdq.onnx", "--quiet"], ["no_such_folder", "does not exist"]),
    ("quantize", ["-o", "{tmp}/q.txt"], ["q.txt", "must end in .onnx"]),
    ("compile", ["-o", "{tmp}/B", "--profile", "warp9"], ["'warp9'", "dk-overdrive"]),
    ("check", ["--max-latency-ms", "1", "--profile", "warp9"], ["'warp9'", "dk-overdrive"]),
])
def test_bad_output_or_option_value(models, tmp_path, command, args, names):
    args = [a.format(bad=_unwritable(tmp_path), tmp=tmp_path) for a in args]
    code, out, result = run_cli(command, models["good"], *args)
    assert_clean(code, out, result, EXIT_BAD_INPUT, names)


@pytest.mark.parametrize("command, option", [("plan", "--json"), ("plan", "--svg"), ("check", "--json")])
def test_plan_outputs_into_a_missing_folder(models, tmp_path, command, option):
    target = _unwritable(tmp_path)
    code, out, result = run_cli(command, models["good"], option, target, "--max-weights" if command == "check"
                                else "--no-tensors", *(["1MiB"] if command == "check" else []))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["no_such_folder"])


def test_compile_creates_missing_parent_folders(models, tmp_path):
    code, out, result = run_cli("compile", models["good"], "-o", _unwritable(tmp_path) / "BUILD", "--samples", "2")
    assert_clean(code, out, result, EXIT_OK, ["no_such_folder"])
    assert (_unwritable(tmp_path) / "BUILD" / "summary.json").is_file()


def test_compile_under_a_file(models, tmp_path):
    (tmp_path / "afile").write_text("x")
    code, out, result = run_cli("compile", models["good"], "-o", tmp_path / "afile" / "BUILD", "--samples", "2")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["afile"])


@pytest.mark.parametrize("limit", ["-1", "nan"])
@pytest.mark.parametrize("command, option", [("check", "--max-latency-ms"), ("compile", "--budget-latency-ms")])
def test_latency_limit_must_be_a_positive_number(models, tmp_path, command, option, limit):
    extra = ["-o", str(tmp_path / "B"), "--samples", "2"] if command == "compile" else []
    code, out, result = run_cli(command, models["good"], option, limit, *extra)
    assert_clean(code, out, result, EXIT_USAGE, [option])


# ----------------------------------------------------------------------------- run and verify

@pytest.fixture(scope="module")
def good_build(models, tmp_path_factory) -> Path:
    build = tmp_path_factory.mktemp("verify") / "BUILD"
    code, out, result = run_cli("compile", models["good"], "-o", build, "--samples", "2")
    assert_clean(code, out, result, EXIT_OK, [])
    return build


@pytest.mark.slow
@pytest.mark.cc
def test_verify_a_relative_build_path(good_build, monkeypatch):
    monkeypatch.chdir(good_build.parent)
    code, out, result = run_cli("verify", "BUILD", "-n", "1")
    assert_clean(code, out, result, EXIT_OK, ["bit-exact"])


@pytest.mark.slow
@pytest.mark.cc
@pytest.mark.parametrize("count", ["0", "-1"])
def test_verify_needs_at_least_one_input(good_build, count):
    code, out, result = run_cli("verify", good_build, "-n", count)
    assert_clean(code, out, result, EXIT_USAGE, ["-n"])


def test_verify_not_a_build(tmp_path):
    code, out, result = run_cli("verify", tmp_path)
    assert_clean(code, out, result, EXIT_BAD_INPUT, [str(tmp_path), "gideon-deploy compile"])


@pytest.fixture(scope="module")
def qdq_model(models, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("qdq") / "good.qdq.onnx"
    code, text, result = run_cli("quantize", models["good"], "-o", out, "--quiet", "--samples", "2")
    assert_clean(code, text, result, EXIT_OK, [])
    return out


def _npy(folder: Path, name: str, array: np.ndarray) -> Path:
    np.save(folder / name, array)
    return folder / name


def test_run_bad_inputs(qdq_model, tmp_path):
    out = tmp_path / "r.npz"
    wrong = _npy(tmp_path, "wrong.npy", np.zeros((1, 3, 32, 32), np.float32))
    code, text, result = run_cli("run", qdq_model, "--input", wrong, "-o", out)
    assert_clean(code, text, result, EXIT_BAD_INPUT, ["wrong.npy", "(1, 3, 32, 32)", "(1, 1, 32, 32)"])
    garbage = tmp_path / "garbage.npy"
    garbage.write_bytes(b"not numpy")
    code, text, result = run_cli("run", qdq_model, "--input", garbage, "-o", out)
    assert_clean(code, text, result, EXIT_BAD_INPUT, ["garbage.npy"])
    code, text, result = run_cli("run", qdq_model, "--input", wrong, "-o", tmp_path / "no_such_folder" / "r.npz")
    assert code == EXIT_BAD_INPUT and "Traceback" not in text
    assert not out.exists()


def test_run_rejects_nan_input(qdq_model, tmp_path):
    bad = np.zeros((1, 1, 32, 32), np.float32)
    bad[0, 0, 5, 5] = np.nan
    path = _npy(tmp_path, "nan.npy", bad)
    code, text, result = run_cli("run", qdq_model, "--input", path, "-o", tmp_path / "r.npz")
    assert_clean(code, text, result, EXIT_BAD_INPUT, ["nan.npy", "NaN"])
