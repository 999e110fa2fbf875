"""Reading an op's constant operands the same way everywhere (integer params and the float reference).

The front end moves constant operands into attributes (its canonical form); a
graph built by hand may still carry them as constant inputs. Both forms mean
the same, and these helpers read either.
"""
from __future__ import annotations

import numpy as np

from .errors import UnsupportedModelError
from .ir import Graph, Op


def const_operand(g: Graph, op: Op, index: int, attr: str | None = None) -> np.ndarray | None:
    """A constant operand: the canonical attr, else ONNX's constant input ``index`` (None if absent)."""
    if attr is not None and op.attrs.get(attr) is not None:
        return np.asarray(op.attrs[attr])
    if len(op.inputs) <= index or not op.inputs[index]:
        return None
    data = g.const(op.inputs[index])
    if data is None:
        raise UnsupportedModelError(f"op {op.name!r}: input {op.inputs[index]!r} must be a constant")
    return np.asarray(data)


def pad_spec(g: Graph, op: Op, rank: int) -> tuple[list[int], float, str]:
    """(pads over all ``rank`` axes as ONNX [begins..., ends...], constant value, mode) of a Pad op."""
    pads = [int(p) for p in const_operand(g, op, 1, "pads")]
    axes = None if "pads" in op.attrs else const_operand(g, op, 3, "axes")
    if axes is not None:
        full = [0] * (2 * rank)
        for i, ax in enumerate(int(a) % rank for a in axes):
            full[ax], full[ax + rank] = pads[i], pads[i + len(axes)]
        pads = full
    value = const_operand(g, op, 2, "value")
    value = float(value.reshape(-1)[0]) if value is not None and value.size else 0.0
    return pads, value, str(op.attrs.get("mode", "constant"))
