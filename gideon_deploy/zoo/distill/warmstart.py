"""Warm start: a trained student ONNX's initialisers loaded back into a torch Gideon (``--init``).

The zoo's export (onnx_export.py) keeps a parameter's values but not always its
name: convolution weights stay named after the torch parameter, while constant
folding turns an affine layer's ``gamma.view(1, C, 1, 1)`` into an anonymous
(1, C, 1, 1) initialiser. So the name map is found by exporting a copy of the
module whose k-th floating tensor (parameters, then floating buffers, in
``state_dict`` order) is filled with the value k + 1: an initialiser whose
elements all equal k + 1 and whose size equals that tensor's came from tensor k
(values 1..K are exact in float32). Every tensor must be found exactly once;
then tensor k := initialiser values, reshaped.

Checks, each a BadInputError naming the file: the ONNX must be a zoo Gideon
(metadata ``model``) with the same options (metadata ``options``, seed aside),
and every initialiser value finite. The oracle in the tests: loading the
bundled model into a seeded Gideon and exporting it again gives the bundled
model's initialisers bit for bit.
"""
from __future__ import annotations

import copy
import hashlib
import json
from pathlib import Path

import numpy as np

from ...errors import BadInputError


def _tensors(module) -> list[tuple[str, object]]:
    """(state_dict name, tensor) of every floating parameter and buffer, in state_dict order."""
    return [(k, v) for k, v in module.state_dict(keep_vars=True).items() if v.is_floating_point()]


def initializer_map(module, height: int, width: int) -> dict[str, str]:
    """state_dict name -> ONNX initialiser name of the zoo's export of ``module``."""
    import onnx
    import torch
    from onnx import numpy_helper

    from ..onnx_export import onnx_bytes

    tagged = copy.deepcopy(module)
    names = [k for k, _ in _tensors(tagged)]
    with torch.no_grad():
        for k, (_, t) in enumerate(_tensors(tagged)):
            t.fill_(float(k + 1))
    proto = onnx.load_from_string(onnx_bytes(tagged, height, width, {}))
    found: dict[str, list[str]] = {n: [] for n in names}
    for init in proto.graph.initializer:
        a = numpy_helper.to_array(init)
        if a.size == 0 or not np.issubdtype(a.dtype, np.floating):
            continue
        v = float(a.flat[0])
        k = int(v) - 1
        if v == k + 1 and 0 <= k < len(names) and np.all(a == v) \
                and a.size == tagged.state_dict()[names[k]].numel():
            found[names[k]].append(init.name)
    bad = sorted(n for n, hits in found.items() if len(hits) != 1)
    if bad:   # a change of the exporter, not of the user's file
        raise RuntimeError(f"warm start: no one-to-one initialiser for {', '.join(bad[:8])}")
    return {n: hits[0] for n, hits in found.items()}


def file_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def read_student(path: Path, label: str = "") -> tuple[object, dict[str, str]]:
    """(ONNX proto, metadata) of file ``path``; BadInputError "{label}{path}: ..." if missing or unreadable."""
    import onnx

    if not path.is_file():
        raise BadInputError(f"{label}{path}: no such file")
    try:
        proto = onnx.load(str(path))
    except Exception as exc:  # noqa: BLE001 - any parse failure is the file's fault
        raise BadInputError(f"{label}{path}: not a readable ONNX file ({type(exc).__name__})") from None
    return proto, {p.key: p.value for p in proto.metadata_props}


def load_student_onnx(module, path: str | Path, options: dict) -> dict:
    """Copy the initialisers of student ONNX ``path`` into ``module`` (a Gideon of ``options``).

    Returns the provenance: file name, sha256 prefix and the file's own ``distill``
    metadata (its training), if any."""
    import torch
    from onnx import numpy_helper

    from ..options import options_json, parse_options

    path = Path(path)
    proto, meta = read_student(path, "--init ")
    if meta.get("model") != "gideon" or "options" not in meta:
        raise BadInputError(f"--init {path}: not a zoo Gideon (metadata model={meta.get('model')!r}); "
                            "give a student written by zoo export or zoo distill")
    opts = parse_options("gideon", **options)
    mine = json.loads(options_json(opts))
    theirs = json.loads(meta["options"])
    diff = sorted(k for k in set(mine) | set(theirs) if k != "seed" and mine.get(k) != theirs.get(k))
    if diff:
        raise BadInputError(f"--init {path}: its student options differ in {', '.join(diff)} "
                            f"({', '.join(f'{k}={theirs.get(k)!r}' for k in diff)}); give the same options")
    inits = {i.name: i for i in proto.graph.initializer}
    mapping = initializer_map(module, opts.height, opts.width)
    with torch.no_grad():
        for name, t in _tensors(module):
            if mapping[name] not in inits:
                raise BadInputError(f"--init {path}: initialiser {mapping[name]} (for {name}) is missing")
            a = numpy_helper.to_array(inits[mapping[name]])
            if a.size != t.numel():
                raise BadInputError(f"--init {path}: initialiser {mapping[name]} has {a.size} values, "
                                    f"{name} needs {t.numel()}")
            if not np.all(np.isfinite(a)):
                raise BadInputError(f"--init {path}: initialiser {mapping[name]} is not finite")
            t.copy_(torch.from_numpy(np.array(a, dtype=np.float32)).reshape(t.shape))
    out = {"file": path.name, "sha256": file_digest(path)}
    if "distill" in meta:
        out["distill"] = json.loads(meta["distill"])
    return out
