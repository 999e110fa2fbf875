"""A BUILD folder as verify's input: data only, validated, and a verdict that can fail.

Items 4 and 7 of issue 13 and the build-folder cases of item 8: the spec is JSON +
.npz (a crafted pickle is never read, whatever it is called); a truncated, empty,
foreign or wrongly typed spec or manifest is exit 3 naming the file; one weight byte
changed in the generated C is exit 6 with a record that says what differed; verify
writes nothing into BUILD (read-only builds, concurrent runs); malformed report inputs
are exit 3 naming the field.
"""
from __future__ import annotations

import json
import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gideon_deploy.codegen.spec import SPEC_ARRAYS, SPEC_JSON, load_spec
from gideon_deploy.codegen.verify import Check, Report
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_MISMATCH, EXIT_OK, EXIT_USAGE

from .models import assert_clean, conv_net, run_cli, save, tree

SENTINEL = "gideon-pwned"


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("build_folder")
    model = save(folder, "net.onnx", conv_net())
    out = folder / "BUILD"
    code, text, result = run_cli("compile", model, "-o", out, "--samples", "2")
    assert_clean(code, text, result, EXIT_OK)
    return out


def _copy(build: Path, dst: Path) -> Path:
    shutil.copytree(build, dst)
    return dst


class _Crafted:
    """A pickle that runs a shell command when it is loaded (what the old gd_spec.pkl allowed)."""

    def __init__(self, target: Path):
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


def test_the_spec_is_json_and_npz_without_pickle(build):
    assert (build / SPEC_JSON).is_file() and (build / SPEC_ARRAYS).is_file()
    assert not (build / "gd_spec.pkl").exists()
    with np.load(build / SPEC_ARRAYS, allow_pickle=False) as z:   # raises on any object array
        assert all(z[k].dtype.kind in "biuf" for k in z.files)
    doc = json.loads((build / SPEC_JSON).read_text())
    assert doc["format"] == "gideon-deploy int8 spec" and doc["inputs"] == ["x"] and doc["outputs"] == ["out"]


@pytest.mark.parametrize("where", ["pkl_only", "as_npz", "object_array_in_npz"])
def test_a_crafted_pickle_is_never_loaded(build, tmp_path, where):
    """The old file name, or a pickle where the arrays go: exit 3, and the command in it never runs."""
    broken = _copy(build, tmp_path / "BUILD")
    sentinel = tmp_path / SENTINEL
    payload = pickle.dumps(_Crafted(sentinel))
    if where == "pkl_only":
        (broken / "gd_spec.pkl").write_bytes(payload)
        (broken / SPEC_JSON).unlink()
        names = [SPEC_JSON, "is missing"]
    elif where == "as_npz":
        (broken / SPEC_ARRAYS).write_bytes(payload)
        names = [SPEC_ARRAYS, "not a .npz"]
    else:
        np.savez(broken / SPEC_ARRAYS, evil=np.array([_Crafted(sentinel)], dtype=object))
        names = [SPEC_ARRAYS, "object"]
    code, out, result = run_cli("verify", broken, "-n", "1")
    assert_clean(code, out, result, EXIT_BAD_INPUT, names)
    assert not sentinel.exists(), "the crafted pickle ran"


def test_a_crafted_pickle_beside_the_spec_is_ignored(build, tmp_path):
    broken = _copy(build, tmp_path / "BUILD")
    sentinel = tmp_path / SENTINEL
    (broken / "gd_spec.pkl").write_bytes(pickle.dumps(_Crafted(sentinel)))
    qgraph, params = load_spec(broken)
    assert qgraph.inputs == ("x",) and params
    assert not sentinel.exists(), "the crafted pickle ran"


def _json_edit(edit, name: str = SPEC_JSON):
    def apply(folder: Path) -> None:
        doc = json.loads((folder / name).read_text())
        edit(doc)
        (folder / name).write_text(json.dumps(doc))
    return apply


def _tensor(doc, name):
    return next(t for t in doc["tensors"] if t["name"] == name)


def _huge_npz(folder: Path) -> None:
    with open(folder / "huge.npy", "wb") as f:
        np.lib.format.write_array_header_1_0(f, {"descr": "<f4", "fortran_order": False, "shape": (10 ** 10,)})
        f.write(b"\0" * 16)
    import zipfile
    with zipfile.ZipFile(folder / SPEC_ARRAYS, "a") as z:
        z.write(folder / "huge.npy", "huge.npy")


SPEC_CASES = {
    "empty_json": (lambda f: (f / SPEC_JSON).write_bytes(b""), [SPEC_JSON, "not a readable JSON"]),
    "truncated_json": (lambda f: (f / SPEC_JSON).write_bytes((f / SPEC_JSON).read_bytes()[:500]),
                       [SPEC_JSON, "not a readable JSON"]),
    "binary_json": (lambda f: (f / SPEC_JSON).write_bytes(b"\xff\xfe\x00garbage"), [SPEC_JSON]),
    "foreign_json": (lambda f: shutil.copy(f / "plan.json", f / SPEC_JSON), [SPEC_JSON, "not a gideon-deploy spec"]),
    "list_json": (lambda f: (f / SPEC_JSON).write_text("[1, 2]"), [SPEC_JSON, "not a gideon-deploy spec"]),
    "other_version": (_json_edit(lambda d: d.update(version=99)), [SPEC_JSON, "version 1"]),
    "shape_as_text": (_json_edit(lambda d: _tensor(d, "x").update(shape="1x1x32x32")),
                      [SPEC_JSON, "tensor 'x'.shape", "expected a list"]),
    "negative_dim": (_json_edit(lambda d: _tensor(d, "x").update(shape=[1, 1, -32, 32])),
                     [SPEC_JSON, "tensor 'x'.shape", "positive integers"]),
    "unknown_dtype": (_json_edit(lambda d: _tensor(d, "x").update(dtype="complex64")), [SPEC_JSON, "'complex64'"]),
    "tensors_not_a_list": (_json_edit(lambda d: d.update(tensors={"x": 1})), [SPEC_JSON, "tensors", "a list"]),
    "no_ops": (_json_edit(lambda d: d.pop("ops")), [SPEC_JSON, "no field 'ops'"]),
    "bad_attr_tag": (_json_edit(lambda d: d["ops"][0]["attrs"].update(pads={"lambda": "x"})),
                     [SPEC_JSON, "attrs.pads", "cannot read the attribute"]),
    "missing_array": (_json_edit(lambda d: _tensor(d, "w1").update(data="nowhere")),
                      [SPEC_JSON, "'nowhere'", SPEC_ARRAYS]),
    "dangling_input": (_json_edit(lambda d: d["ops"][0].update(inputs=["ghost"] + d["ops"][0]["inputs"][1:])),
                       [SPEC_JSON, "unknown tensor 'ghost'"]),
    "unquantized": (_json_edit(lambda d: _tensor(d, "x").update(quant=None)), [SPEC_JSON, "'x' is not quantized"]),
    "npz_missing": (lambda f: (f / SPEC_ARRAYS).unlink(), [SPEC_ARRAYS, "is missing"]),
    "npz_empty": (lambda f: (f / SPEC_ARRAYS).write_bytes(b""), [SPEC_ARRAYS]),
    "npz_truncated": (lambda f: (f / SPEC_ARRAYS).write_bytes((f / SPEC_ARRAYS).read_bytes()[:300]), [SPEC_ARRAYS]),
    "npz_huge_member": (_huge_npz, [SPEC_ARRAYS, "huge", "10000000000"]),
    "npz_wrong_dtype": (lambda f: _replace_member(f, lambda k, a: a.astype(np.float32) if "." not in k else a),
                        [SPEC_JSON, "holds float32"]),
}


def _replace_member(folder: Path, change) -> None:
    with np.load(folder / SPEC_ARRAYS, allow_pickle=False) as z:
        arrays = {k: change(k, z[k]) for k in z.files}
    np.savez(folder / SPEC_ARRAYS, **arrays)


def _manifest_edit(edit):
    return _json_edit(edit, "gd_build.json")


MANIFEST_CASES = {
    "garbage": (lambda f: (f / "gd_build.json").write_bytes(b"\x00\x01garbage{"), ["gd_build.json", "not readable JSON"]),
    "empty_object": (lambda f: (f / "gd_build.json").write_text("{}"), ["gd_build.json", "layers"]),
    "layers_wrong_type": (_manifest_edit(lambda d: d.update(layers="all")), ["gd_build.json", "layers"]),
    "layer_unknown_tensor": (_manifest_edit(lambda d: d["layers"].append({"layer": 9, "name": "ghost"})),
                             ["gd_build.json", "layers[1]"]),
    "arena_negative": (_manifest_edit(lambda d: d["arenas"].update(npuRAM=-5)), ["gd_build.json", "arenas"]),
    "keypoints_changed": (_manifest_edit(lambda d: d["keypoints"].update(enabled=1, threshold="0.5")),
                          ["gd_build.json", "keypoints", "enabled"]),
    "threshold_garbage": (_manifest_edit(lambda d: d["keypoints"].update(threshold=[1])),
                          ["gd_build.json", "keypoints.threshold"]),
}


BUILD_CASES = {**{f"spec_{k}": v for k, v in SPEC_CASES.items()},
               **{f"manifest_{k}": v for k, v in MANIFEST_CASES.items()}}


@pytest.mark.parametrize("case", sorted(BUILD_CASES))
def test_a_malformed_spec_or_manifest_is_bad_input(build, tmp_path, case):
    edit, names = BUILD_CASES[case]
    broken = _copy(build, tmp_path / "BUILD")
    edit(broken)
    code, out, result = run_cli("verify", broken, "-n", "1")
    assert_clean(code, out, result, EXIT_BAD_INPUT, names)


def test_the_spec_reads_back_as_the_graph_compile_made(tmp_path):
    """Round trip of the tiny codegen model: every tensor, op and attribute (with its type), and the params."""
    from gideon_deploy.codegen.spec import write_spec
    from tests.codegen.conftest import tiny_build

    qgraph, params, _, _ = tiny_build(tmp_path, "on", "adaptive", h=16, w=24)
    write_spec(tmp_path, qgraph)
    again, derived = load_spec(tmp_path)
    assert again.inputs == qgraph.inputs and again.outputs == qgraph.outputs and again.name == qgraph.name
    assert dict(again.metadata) == dict(qgraph.metadata)
    for name, t in qgraph.tensors.items():
        u = again.tensors[name]
        assert (u.shape, u.dtype) == (t.shape, t.dtype), name
        assert (u.data is None) == (t.data is None) and (t.data is None or np.array_equal(u.data, t.data)), name
        if t.quant is not None:
            assert np.array_equal(u.quant.scale, t.quant.scale) and u.quant.scale.dtype == t.quant.scale.dtype
            assert np.array_equal(u.quant.zero_point, t.quant.zero_point)
            assert (u.quant.axis, u.quant.dtype) == (t.quant.axis, t.quant.dtype)
    for a, b in zip(qgraph.ops, again.ops, strict=True):
        assert (a.kind, a.name, a.inputs, a.outputs) == (b.kind, b.name, b.inputs, b.outputs)
        assert sorted(a.attrs) == sorted(b.attrs)
        for k in a.attrs:
            assert type(a.attrs[k]) is type(b.attrs[k]) and repr(a.attrs[k]) == repr(b.attrs[k]), (a.name, k)
    assert sorted(derived) == sorted(params)
    for name, p in params.items():
        assert repr(derived[name]) == repr(p), name   # dataclass reprs show every field and array


def test_an_empty_record_is_not_identical():
    """The verdict comes from the comparisons: none made, or one that differed, is not 'identical'."""
    report = Report("B", ["host"], 1, "random")
    assert not report.identical
    report.checks.append(Check("host", "outputs", 10))
    assert report.identical
    report.checks.append(Check("host", "keypoints", 0, "input 0: keypoints differ"))
    assert not report.identical and report.to_json()["identical"] is False


@pytest.mark.parametrize("args, names", [(["--seed", "-1"], ["--seed", "-1"]), (["-n", "0"], ["-n", "0"])])
def test_verify_option_values(build, args, names):
    code, out, result = run_cli("verify", build, *args)
    assert_clean(code, out, result, EXIT_USAGE, names)


def test_verify_json_into_a_missing_folder_fails_before_verifying(build, tmp_path):
    code, out, result = run_cli("verify", build, "--json", tmp_path / "no_such_folder" / "v.json")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["--json", "no_such_folder", "does not exist"])


def _flip_first_weight(folder: Path) -> tuple[int, int]:
    path = next((folder / "c").glob("*_weights.c"))
    text = path.read_text()
    m = re.search(r"const int8_t \w+_op0_weights\[\d+\] = \{\s*(-?\d+)", text)
    old = int(m.group(1))
    new = int(np.int8(np.uint8(np.int8(old).view(np.uint8) ^ 0x40).view(np.int8)))
    path.write_text(text[:m.start(1)] + str(new) + text[m.end(1):])
    return old, new


@pytest.mark.cc
@pytest.mark.slow
def test_one_weight_byte_changed_is_a_mismatch(build, tmp_path):
    """The generated C with one int8 weight changed: exit 6 naming the tensor, and a JSON record saying so."""
    broken = _copy(build, tmp_path / "BUILD")
    old, new = _flip_first_weight(broken)
    assert old != new
    record = tmp_path / "verify.json"
    code, out, result = run_cli("verify", broken, "-n", "1", "--json", record)
    assert_clean(code, out, result, EXIT_MISMATCH, ["host, input 0", "tensor 'out' differs at flat index"])
    data = json.loads(record.read_text())
    assert data["identical"] is False
    assert data["checks"][-1]["what"] == "outputs" and data["checks"][-1]["identical"] is False
    assert "differs at flat index" in data["checks"][-1]["difference"]


@pytest.mark.cc
@pytest.mark.slow
def test_a_tampered_harness_is_a_mismatch(build, tmp_path):
    """The runner writes half of every output: exit 6 (the C did not produce the spec's values), not a crash."""
    broken = _copy(build, tmp_path / "BUILD")
    harness = broken / "harness" / "gd_harness.c"
    text = harness.read_text()
    assert "put = fwrite(buf, 1, n, f);" in text
    harness.write_text(text.replace("put = fwrite(buf, 1, n, f);", "put = fwrite(buf, 1, n / 2, f); n /= 2;"))
    code, out, result = run_cli("verify", broken, "-n", "1")
    assert_clean(code, out, result, EXIT_MISMATCH, ["host", "out"])


@pytest.mark.cc
@pytest.mark.slow
def test_a_harness_that_does_not_compile_is_a_mismatch(build, tmp_path):
    broken = _copy(build, tmp_path / "BUILD")
    with open(broken / "harness" / "gd_harness.c", "a") as f:
        f.write("\n#error tampered\n")
    code, out, result = run_cli("verify", broken, "-n", "1")
    assert_clean(code, out, result, EXIT_MISMATCH, ["host", "failed", "tampered"])


@pytest.mark.cc
@pytest.mark.slow
def test_concurrent_verify_runs_on_a_read_only_build(build, tmp_path):
    """Two verify processes at once on a build nobody may write: both pass, BUILD unchanged, no scratch left."""
    ro = _copy(build, tmp_path / "BUILD")
    before = tree(ro)
    for p in [ro, *ro.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = dict(os.environ, TMPDIR=str(scratch))
    cmd = [sys.executable, "-m", "gideon_deploy", "verify", str(ro), "-n", "1"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    try:
        results = [p.communicate(timeout=600) for p in procs]
    finally:
        for p in [ro, *ro.rglob("*")]:
            p.chmod(0o755 if p.is_dir() else 0o644)
    for p, (out, err) in zip(procs, results):
        assert p.returncode == 0, err
        assert "bit-exact" in out
    assert tree(ro) == before and not (ro / "verify").exists()
    left = [p.name for p in scratch.iterdir() if p.name.startswith(("gideon-", "cc"))]   # onnxruntime adds .ses
    assert left == [], "verify left its scratch files behind"


# ----------------------------------------------------------------------------- report inputs

REPORT_CASES = {
    "estimate_layers_time_text": ("estimate.json", lambda d: d["layers"][0].update(time_us="fast"),
                                  ["estimate.json", "layers[0].time_us", "str"]),
    "estimate_latency_null": ("estimate.json", lambda d: d.update(latency_ms=None), ["estimate.json", "latency_ms"]),
    "estimate_layers_object": ("estimate.json", lambda d: d.update(layers={"a": 1}), ["estimate.json", "layers"]),
    "quant_sqnr_text": ("quant_report.json", lambda d: next(iter(d["tensors"].values())).update(sqnr_db="high"),
                        ["quant_report.json", "sqnr_db"]),
    "quant_outputs_list": ("quant_report.json", lambda d: d.update(outputs=[1, 2]), ["quant_report.json", "outputs"]),
    "plan_pool_size_text": ("plan.json", lambda d: next(iter(d["pools"].values())).update(size_bytes="1MiB"),
                            ["plan.json", "size_bytes"]),
    "plan_tensor_offset_float": ("plan.json", lambda d: next(iter(d["tensors"].values())).update(offset=1.5),
                                 ["plan.json", "offset"]),
}


@pytest.mark.parametrize("case", sorted(REPORT_CASES))
def test_report_with_wrongly_typed_fields(build, tmp_path, case):
    name, edit, names = REPORT_CASES[case]
    broken = _copy(build, tmp_path / "BUILD")
    doc = json.loads((broken / name).read_text())
    edit(doc)
    (broken / name).write_text(json.dumps(doc))
    code, out, result = run_cli("report", broken)
    assert_clean(code, out, result, EXIT_BAD_INPUT, names)
    assert not (broken / "report.html").exists()


def test_report_of_a_good_build_still_renders(build, tmp_path):
    out_file = tmp_path / "r.html"
    code, out, result = run_cli("report", build, "-o", out_file)
    assert_clean(code, out, result, EXIT_OK)
    assert out_file.read_text().startswith("<!DOCTYPE html>")
