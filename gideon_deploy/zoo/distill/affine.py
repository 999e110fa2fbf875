"""A BatchNorm-trained zoo Gideon rewritten with Affine layers (``zoo affine``).

In eval mode a BatchNorm layer is a per-channel affine map:

    y = (x - mean) / sqrt(var + eps) * w + b  =  x * gamma + beta,
    gamma = w / sqrt(var + eps),   beta = b - mean * gamma,

computed in float64 from the stored float32 statistics and rounded once to
float32. So a student distilled with ``--norm batchnorm`` is, after training,
the same function as a Gideon of the default options (``--norm affine``, the
paper's network): ``to_affine`` builds that Gideon, copies the convolutions
unchanged and the maps above into its Affine layers, and exports it with the
zoo's exporter (the graph of ``zoo export gideon``: Mul/Add by (1, C, 1, 1)
constants where the source has BatchNormalization nodes). The deployment is
unchanged: fold_batchnorm and fold_affine both fold into the convolution,
w' = w * gamma.

Metadata: the source's (``weights``, ``distill``, ``adaptive_threshold``,
``quant_observer``, ...) with ``options`` now those of the affine network,
plus ``norm_conversion`` (JSON: the source's file name, SHA-256 prefix and
norm, and the rule).

Check: both networks run on onnxruntime (frontend.ort_sessions.float_session, the
project's float oracle) on one
seeded input; heatmap and descriptors must agree within ATOL, else nothing is
written (a RuntimeError: a defect of this module, not of the input).
Bad input (BadInputError naming the file): not a zoo Gideon, or already affine.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...errors import BadInputError

ATOL = 1e-4          # float32 rounding of gamma/beta through ~20 layers; a wrong map is off by O(1)
RULE = "gamma = w / sqrt(var + eps), beta = b - mean * gamma (float64, rounded to float32)"


def _source_options(path: Path, meta: dict[str, str]) -> dict:
    if meta.get("model") != "gideon" or "options" not in meta:
        raise BadInputError(f"{path}: not a zoo Gideon (metadata model={meta.get('model')!r}); give a student "
                            "written by zoo distill --norm batchnorm")
    options = {k: v for k, v in json.loads(meta["options"]).items() if v is not None and k != "weights"}
    if options.get("norm") != "batchnorm":
        raise BadInputError(f"{path}: its norm is {options.get('norm')!r}, not batchnorm: nothing to convert "
                            "(zoo affine rewrites a student distilled with --norm batchnorm)")
    return options


def affine_state(bn_model, affine_model) -> dict:
    """The state dict of ``affine_model`` (a Gideon of norm affine) computing what ``bn_model`` computes."""
    import torch
    from torch import nn

    from ..layers import Affine

    src = dict(bn_model.named_modules())
    out = {}
    for name, mod in affine_model.named_modules():
        other = src.get(name)
        if isinstance(mod, Affine):
            if not isinstance(other, nn.BatchNorm2d):
                raise RuntimeError(f"to_affine: {name} is {type(other).__name__}, expected BatchNorm2d")
            w, b = other.weight.double(), other.bias.double()
            mean, var = other.running_mean.double(), other.running_var.double()
            gamma = w / torch.sqrt(var + other.eps)
            out[f"{name}.gamma"] = gamma.float()
            out[f"{name}.beta"] = (b - mean * gamma).float()
        elif isinstance(mod, nn.Conv2d):
            out[f"{name}.weight"] = other.weight.detach().clone()
            if mod.bias is not None:
                out[f"{name}.bias"] = other.bias.detach().clone()
    missing = sorted(set(affine_model.state_dict()) - set(out))
    if missing:
        raise RuntimeError(f"to_affine: no value for {', '.join(missing[:8])}")
    return out


def _run(model, image: np.ndarray) -> list[np.ndarray]:
    from ...frontend.ort_sessions import float_session

    sess = float_session(model)
    return sess.run(None, {sess.get_inputs()[0].name: image})


def affine_bytes(path: str | Path) -> tuple[bytes, dict]:
    """(ONNX bytes of the affine rewrite of student ``path``, {"max_abs_diff": {output: float}})."""
    import onnx

    from .. import onnx_model
    from ..gideon import build_gideon
    from ..onnx_export import set_metadata
    from ..options import parse_options
    from .warmstart import file_digest, load_student_onnx, read_student

    path = Path(path)
    src, meta = read_student(path)
    options = _source_options(path, meta)
    opts = parse_options("gideon", **options)
    bn = build_gideon(opts)
    load_student_onnx(bn, path, options)
    affine_options = {**options, "norm": "affine"}
    aff = build_gideon(parse_options("gideon", **affine_options))
    aff.load_state_dict(affine_state(bn, aff))
    data, _ = onnx_model("gideon", module=aff.eval(), **affine_options)
    model = onnx.load_from_string(data)
    new_meta = {**meta, "options": {p.key: p.value for p in model.metadata_props}["options"],
                "norm_conversion": json.dumps({"file": path.name, "sha256": file_digest(path), "from": "batchnorm",
                                               "rule": RULE}, sort_keys=True)}
    set_metadata(model, new_meta)
    out = model.SerializeToString(deterministic=True)

    image = np.random.default_rng(0).random((1, 1, opts.height, opts.width), dtype=np.float32)
    names = [o.name for o in model.graph.output]
    diffs = {n: float(np.max(np.abs(a - b))) for n, a, b in zip(names, _run(src, image), _run(out, image))}
    if max(diffs.values()) > ATOL:
        raise RuntimeError(f"to_affine: the rewrite of {path} differs from it by {diffs} (> {ATOL})")
    return out, {"max_abs_diff": diffs}


def to_affine(path: str | Path, output: str | Path) -> dict:
    """Write the affine rewrite of BatchNorm student ``path`` to ``output`` (atomically)."""
    from ...fileio import check_output_path, write_atomically

    check_output_path(output)
    data, check = affine_bytes(path)
    return {"path": str(write_atomically(output, data)), "bytes": len(data), **check}
