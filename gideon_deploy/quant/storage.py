"""Storage types the C kernels take: a uint8 graph input becomes int8 with the same real values.

The generated kernels compute on int8 activations. A QDQ file may take uint8 (ST's model
zoo: zero point 127 or 128); with q8 = q - 128 and zp8 = zp - 128,

    scale (q8 - zp8) = scale (q - zp),

so the int8 input holds exactly the same real values, and the build's input is int8 (a
uint8 camera pixel becomes int8 by flipping its top bit, ``q ^ 0x80``). Nothing else changes.
"""
from __future__ import annotations

import numpy as np

from ..ir import Graph, QuantInfo


def int8_inputs(qgraph: Graph) -> tuple[Graph, list[str]]:
    """(the graph with every per-tensor uint8 input as int8, the names of the inputs changed)."""
    tensors = dict(qgraph.tensors)
    changed = []
    for name in qgraph.inputs:
        t = tensors[name]
        q = t.quant
        if q is None or q.dtype != "uint8" or q.per_channel:
            continue
        zp = np.asarray(np.asarray(q.zero_point, dtype=np.int64) - 128, dtype=np.int8)
        tensors[name] = t.replace(dtype="int8", quant=QuantInfo(q.scale, zp, None, "int8"))
        changed.append(name)
    return (qgraph.replace(tensors=tensors) if changed else qgraph), changed


def to_file_storage(values: np.ndarray, file_type: str) -> np.ndarray:
    """An int8 input back in a file's uint8 storage (``file_type`` as onnxruntime names it)."""
    if file_type == "tensor(uint8)" and values.dtype == np.int8:
        return (values.astype(np.int16) + 128).astype(np.uint8)
    return values

