"""`fold` on the zoo models (small 64x64 exports): BatchNorm and affine variants fold completely."""
from __future__ import annotations

import onnx
import pytest

from gideon_deploy.passes import fold_file

pytestmark = [pytest.mark.torch, pytest.mark.slow]

VARIANTS = {
    "gideon-affine": ("gideon", {"norm": "affine"}),
    "gideon-batchnorm": ("gideon", {"norm": "batchnorm"}),
    "gideon-batchnorm-pwl": ("gideon", {"norm": "batchnorm", "act": "pwl"}),
    "superpoint": ("superpoint", {}),
}


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_zoo_model_folds_within_tolerance(tmp_path, variant):
    from gideon_deploy import zoo

    name, options = VARIANTS[variant]
    data, _ = zoo.onnx_model(name, height="64", width="64", **options)
    src = tmp_path / "model.onnx"
    src.write_bytes(data)
    report = fold_file(src, tmp_path / "folded.onnx")  # raises VerificationMismatchError beyond 1e-4 of range
    assert report.nodes_after.get("BatchNormalization", 0) == 0
    assert set(report.errors) == {o.name for o in onnx.load_from_string(data).graph.output}
    kinds = report.ir_ops_after
    assert "Affine" not in kinds and "Mul" not in kinds, f"every norm layer folds into a conv: {kinds}"
    assert kinds.get("HardSigmoid", 0) <= 2, "HardSigmoid after a conv folds into it"
    assert "L2Norm" in kinds and "Relu" not in kinds and "Clip" not in kinds
