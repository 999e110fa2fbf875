"""The search space and the architecture JSON: round trip, validation errors, `zoo export --arch`."""
from __future__ import annotations

import json

import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK, EXIT_USAGE, BadInputError
from gideon_deploy.zoo.search.space import Arch, Space, arch_from_json, arch_json_text, load_arch

pytestmark = pytest.mark.torch

ARCH = Arch((("inception", 96), ("skip", None), ("bottleneck5", 64)), "affine", "pwl", 16, 64, 96)


def test_arch_json_round_trip_and_widths(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(arch_json_text(ARCH, {"note": 1}))
    assert load_arch(p) == ARCH
    assert ARCH.widths_in() == [64, 96, 96, 64]        # a skip keeps its input's width


def test_space_candidates_and_arch():
    sp = Space(slots=2, ops=("conv3", "skip"), widths=(16, 32))
    assert sp.candidates() == [("conv3", 16), ("conv3", 32), ("skip", None)]
    assert sp.input_widths() == (16, 32, 64)
    assert sp.arch([1, 2]).blocks == (("conv3", 32), ("skip", None))


@pytest.mark.parametrize("edit, fragment", [
    (lambda d: d.update(format="other"), "not a Gideon architecture"),
    (lambda d: d.update(version=9), "version 9"),
    (lambda d: d.update(norm="group"), "'norm'"),
    (lambda d: d.update(height=100), "'height'"),
    (lambda d: d.update(blocks=[]), "'blocks'"),
    (lambda d: d["blocks"].__setitem__(0, {"op": "mlp", "width": 8}), "blocks[0]: 'op'"),
    (lambda d: d["blocks"].__setitem__(0, {"op": "conv3", "width": 20}), "blocks[0]: 'width'"),
    (lambda d: d["blocks"].__setitem__(1, {"op": "skip", "width": 16}), "blocks[1]: a skip has no 'width'"),
])
def test_bad_arch_json_names_the_field(edit, fragment):
    d = ARCH.to_json()
    edit(d)
    with pytest.raises(BadInputError, match=None) as e:
        arch_from_json(d, "f.json")
    assert fragment in e.value.message and e.value.message.startswith("f.json")


def test_bad_space_options():
    for kw in ({"slots": 0}, {"ops": ("mlp",)}, {"ops": ("skip",)}, {"widths": (20,)}, {"widths": ()}):
        with pytest.raises(BadInputError):
            Space(**kw)


def test_cli_export_arch_writes_the_architecture(tmp_path):
    a, out = tmp_path / "a.json", tmp_path / "a.onnx"
    a.write_text(arch_json_text(ARCH))
    r = CliRunner().invoke(main, ["zoo", "export", "gideon", "--arch", str(a), "-o", str(out)])
    assert r.exit_code == EXIT_OK, r.output
    proto = onnx.load(out)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert json.loads(meta["arch"])["blocks"][0] == {"op": "inception", "width": 96}
    assert [d.dim_value for d in proto.graph.output[1].type.tensor_type.shape.dim] == [1, 16, 8, 12]
    kinds = {n.op_type for n in proto.graph.node}
    assert {"Concat", "MaxPool", "Clip", "HardSigmoid", "Add"} <= kinds


def test_cli_export_arch_errors_keep_old_output(tmp_path):
    out = tmp_path / "a.onnx"
    out.write_bytes(b"previous")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    r = CliRunner().invoke(main, ["zoo", "export", "gideon", "--arch", str(bad), "-o", str(out)])
    assert r.exit_code == EXIT_BAD_INPUT and "bad.json" in r.output
    r = CliRunner().invoke(main, ["zoo", "export", "gideon", "--arch", str(tmp_path / "none.json"), "-o", str(out)])
    assert r.exit_code == EXIT_BAD_INPUT and "none.json: no such file" in r.output
    good = tmp_path / "good.json"
    good.write_text(arch_json_text(ARCH))
    r = CliRunner().invoke(main, ["zoo", "export", "gideon", "--arch", str(good), "--blocks", "conv", "-o", str(out)])
    assert r.exit_code == EXIT_USAGE and "--blocks" in r.output
    assert out.read_bytes() == b"previous"
