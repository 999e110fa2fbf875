"""numpy evaluation of canonical ops on constants: the constant folder of the front end.

Only cheap data-movement and arithmetic kinds are folded (the shape subgraphs that
PyTorch and Paddle exports build, and small weight transforms). Layer ops (Conv,
Gemm, ...) and QuantizeLinear/DequantizeLinear are never folded: the QDQ pattern
must survive for the quantization stage. A fold whose result would exceed
MAX_FOLD_ELEMENTS, or MAX_GROWN_ELEMENTS while being larger than its inputs, stays an op.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from ..ir import Op

MAX_FOLD_ELEMENTS = 1 << 22
MAX_GROWN_ELEMENTS = 1 << 16


def _div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if np.issubdtype(a.dtype, np.integer):
        return (np.sign(a) * np.sign(b) * (np.abs(a) // np.abs(b))).astype(a.dtype)  # ONNX truncates
    return (a / b).astype(a.dtype)


def _slice(x: np.ndarray, attrs) -> np.ndarray:
    index = [slice(None)] * x.ndim
    for start, end, axis, step in zip(attrs["starts"], attrs["ends"], attrs["axes"], attrs["steps"]):
        index[axis] = slice(start, None if end < 0 else end, step)
    return x[tuple(index)]


def _pad(x: np.ndarray, attrs) -> np.ndarray:
    r = x.ndim
    widths = [(attrs["pads"][i], attrs["pads"][r + i]) for i in range(r)]
    if attrs["mode"] == "constant":
        return np.pad(x, widths, mode="constant", constant_values=attrs["value"])
    return np.pad(x, widths, mode=attrs["mode"])


def _clip(x: np.ndarray, attrs) -> np.ndarray:
    return np.clip(x, attrs["min"], attrs["max"]).astype(x.dtype)


_UNARY: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "Neg": np.negative, "Abs": np.abs, "Sqrt": np.sqrt, "Floor": np.floor, "Ceil": np.ceil,
    "Exp": np.exp, "Reciprocal": np.reciprocal, "Not": np.logical_not, "Log": np.log,
    "Relu": lambda x: np.maximum(x, 0).astype(x.dtype),
}

_BINARY: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "Add": np.add, "Sub": np.subtract, "Mul": np.multiply, "Div": _div, "Pow": np.power,
    "Equal": np.equal, "Less": np.less, "Greater": np.greater,
    "LessOrEqual": np.less_equal, "GreaterOrEqual": np.greater_equal,
}


def evaluate(op: Op, args: Sequence[np.ndarray]) -> list[np.ndarray] | None:
    """The outputs of ``op`` on constant ``args``, or None if this kind is not folded."""
    kind, a = op.kind, op.attrs
    x = args[0] if args else None
    if kind in _UNARY:
        out = _UNARY[kind](x)
    elif kind in _BINARY:
        out = _BINARY[kind](args[0], args[1])
        if kind not in ("Equal", "Less", "Greater", "LessOrEqual", "GreaterOrEqual"):
            out = np.asarray(out).astype(args[0].dtype)
    elif kind in ("Min", "Max", "Sum"):
        fn = {"Min": np.minimum, "Max": np.maximum, "Sum": np.add}[kind]
        out = args[0]
        for y in args[1:]:
            out = fn(out, y)
    elif kind == "Where":
        out = np.where(args[0], args[1], args[2])
    elif kind == "Identity":
        out = x
    elif kind == "Cast":
        out = x.astype(a["to"])
    elif kind in ("Reshape", "Flatten", "Squeeze", "Unsqueeze"):
        out = x.reshape(_out_shape(op, x, a))
    elif kind == "Transpose":
        out = np.transpose(x, a["perm"])
    elif kind == "Concat":
        out = np.concatenate(args, axis=a["axis"])
    elif kind == "Gather":
        out = np.take(x, args[1], axis=a["axis"])
    elif kind == "Slice":
        out = _slice(x, a)
    elif kind == "Split":
        bounds = np.cumsum(a["split"])[:-1]
        return [np.array(part, order="C") for part in np.split(x, bounds, axis=a["axis"])]
    elif kind == "Expand":
        out = np.broadcast_to(x, a["shape"])
    elif kind == "Tile":
        out = np.tile(x, a["repeats"])
    elif kind == "Pad":
        out = _pad(x, a)
    elif kind == "Clip":
        out = _clip(x, a)
    else:
        return None
    return [np.array(out, order="C")]


def _out_shape(op: Op, x: np.ndarray, a) -> tuple[int, ...]:
    if op.kind == "Reshape":
        return tuple(a["shape"])
    if op.kind == "Flatten":
        return (math.prod(x.shape[:a["axis"]]), math.prod(x.shape[a["axis"]:]))
    if op.kind == "Squeeze":
        return tuple(d for i, d in enumerate(x.shape) if i not in a["axes"])
    shape, it = [], iter(x.shape)
    for i in range(x.ndim + len(a["axes"])):
        shape.append(1 if i in a["axes"] else next(it))
    return tuple(shape)


def foldable(op: Op, args: Sequence[np.ndarray | None], out_sizes: Sequence[int]) -> bool:
    """All inputs constant, and the result neither huge nor a large broadcast of small inputs
    (a folded Expand of a scalar to a feature map would become megabytes of "weights")."""
    if not all(v is not None for v in args):
        return False
    out, given = sum(out_sizes), sum(v.size for v in args)
    return out <= MAX_FOLD_ELEMENTS and (out <= MAX_GROWN_ELEMENTS or out <= given)
