"""What an op handler sees of one ONNX node, and the helpers handlers share.

A handler is ``handler(ctx) -> None``: it reads the node through ``ctx`` (input
shapes, dtypes, constant values, ONNX attributes with their defaults) and emits
one or more canonical IR ops with ``ctx.emit``. It raises ``Unsupported`` with a
reason when the node uses something gideon-deploy cannot compile; the importer
collects every such node into one UnsupportedModelError.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import onnx
from onnx import helper

from ..ir import Op, Tensor, unique_name


class Unsupported(Exception):
    """A node (or one of its attributes) is outside what gideon-deploy supports."""


def onnx_attrs(node: onnx.NodeProto) -> dict[str, Any]:
    """The node's attributes as plain Python values (lists for repeated fields)."""
    out: dict[str, Any] = {}
    for a in node.attribute:
        value = helper.get_attribute_value(a)
        if isinstance(value, bytes):
            value = value.decode("utf-8", "replace")
        elif isinstance(value, onnx.TensorProto):
            value = onnx.numpy_helper.to_array(value)
        elif isinstance(value, list):
            value = [v.decode("utf-8", "replace") if isinstance(v, bytes) else v for v in value]
        out[a.name] = value
    return out


class NodeCtx:
    """One ONNX node in the middle of import: its inputs as IR tensors, and an emitter."""

    def __init__(self, node: onnx.NodeProto, name: str, opset: int,
                 tensors: dict[str, Tensor], ops: list[Op], names: set[str],
                 static: set[str]):
        self.node = node
        self.name = name
        self.opset = opset
        self.attrs = onnx_attrs(node)
        self.inputs = list(node.input)
        while self.inputs and not self.inputs[-1]:
            self.inputs.pop()
        self.outputs = list(node.output)
        self._tensors = tensors
        self._ops = ops
        self._names = names
        self._static = static

    # ---- inputs ---------------------------------------------------------
    def has(self, i: int) -> bool:
        return i < len(self.inputs) and bool(self.inputs[i])

    def tensor(self, i: int) -> Tensor:
        if not self.has(i):
            raise Unsupported(f"input {i} is missing")
        return self._tensors[self.inputs[i]]

    def shape(self, i: int) -> tuple[int, ...]:
        return self.tensor(i).shape

    def rank(self, i: int) -> int:
        return len(self.shape(i))

    def dtype(self, i: int) -> str:
        return self.tensor(i).dtype

    def const(self, i: int) -> np.ndarray | None:
        return self.tensor(i).data if self.has(i) else None

    def require_const(self, i: int, what: str) -> np.ndarray:
        value = self.const(i)
        if value is None:
            raise Unsupported(f"{what} (input {i}, {self.inputs[i]!r}) must be a constant")
        return value

    def is_static(self, i: int) -> bool:
        """True when input i is a constant or computed from constants only (e.g. DequantizeLinear of weights)."""
        return self.has(i) and (self.tensor(i).is_const or self.inputs[i] in self._static)

    def require_static(self, i: int, what: str) -> None:
        if not self.is_static(i):
            raise Unsupported(f"{what} ({self.inputs[i]!r}) must be a constant (or dequantized constant)")

    def attr(self, key: str, default: Any = None) -> Any:
        return self.attrs.get(key, default)

    def ints(self, key: str, default: Sequence[int] | None = None) -> list[int] | None:
        value = self.attrs.get(key, default)
        return None if value is None else [int(v) for v in value]

    def reject_attr(self, key: str, allowed: Sequence[Any]) -> None:
        value = self.attrs.get(key)
        if value is not None and value not in allowed:
            raise Unsupported(f"attribute {key}={value!r} is not supported (supported: {list(allowed)})")

    def axis(self, value: int, rank: int) -> int:
        if not -rank <= value < rank:
            raise Unsupported(f"axis {value} is out of range for rank {rank}")
        return value % rank

    # ---- outputs --------------------------------------------------------
    def temp(self, suffix: str) -> str:
        """A fresh tensor name for an intermediate result of a multi-op expansion."""
        name = unique_name(self._tensors, f"{self.name}__{suffix}")
        self._tensors[name] = Tensor(name, ())  # reserved; emit() fills it in
        return name

    def emit(self, kind: str, inputs: Sequence[str], attrs: dict[str, Any],
             shapes: Sequence[tuple[int, ...]], dtypes: Sequence[str] | None = None,
             outputs: Sequence[str] | None = None) -> Op:
        outputs = list(self.outputs[:len(shapes)] if outputs is None else outputs)
        dtypes = list(dtypes) if dtypes is not None else [self.dtype(0)] * len(shapes)
        for out, shape, dtype in zip(outputs, shapes, dtypes):
            shape = tuple(int(d) for d in shape)
            all_const = all(self._tensors[i].is_const for i in inputs if i)
            if any(d < 0 for d in shape) or (not all_const and any(d == 0 for d in shape)):
                raise Unsupported(f"output {out!r} would have the empty shape {shape}")
            self._tensors[out] = Tensor(out, shape, dtype)
        name = unique_name(self._names, self.name)
        self._names.add(name)
        op = Op(kind, name, tuple(inputs), tuple(outputs), dict(attrs))
        self._ops.append(op)
        return op

    def emit_const(self, value: np.ndarray, output: str | None = None) -> None:
        """Give an output a constant value (a node folded at import)."""
        out = self.outputs[0] if output is None else output
        value = np.asarray(value)
        self._tensors[out] = Tensor(out, tuple(value.shape), dtype_name(value.dtype), data=value)


def dtype_name(dtype: np.dtype) -> str:
    name = np.dtype(dtype).name
    return "bool" if name == "bool_" else name


def broadcast_shapes(*shapes: tuple[int, ...]) -> tuple[int, ...]:
    """ONNX multidirectional (numpy) broadcasting of shapes."""
    try:
        return tuple(int(d) for d in np.broadcast_shapes(*shapes))
    except ValueError:
        raise Unsupported(f"shapes {list(shapes)} do not broadcast") from None


def resolve_pads(ctx: NodeCtx, spatial: Sequence[int], kernel: Sequence[int],
                 strides: Sequence[int], dilations: Sequence[int]) -> list[int]:
    """Explicit ONNX-order pads [x1_begin, x2_begin, ..., x1_end, x2_end, ...] from auto_pad."""
    n = len(spatial)
    auto_pad = ctx.attr("auto_pad", "NOTSET")
    if auto_pad == "NOTSET":
        pads = ctx.ints("pads", [0] * (2 * n))
        if len(pads) != 2 * n:
            raise Unsupported(f"pads {pads} should have {2 * n} values")
        if any(p < 0 for p in pads):
            raise Unsupported(f"negative pads {pads} are not supported")
        return pads
    if auto_pad == "VALID":
        return [0] * (2 * n)
    if auto_pad not in ("SAME_UPPER", "SAME_LOWER"):
        raise Unsupported(f"auto_pad={auto_pad!r} is not a valid value")
    begins, ends = [], []
    for size, k, s, d in zip(spatial, kernel, strides, dilations):
        out = math.ceil(size / s)
        total = max(0, (out - 1) * s + (k - 1) * d + 1 - size)
        small, large = total // 2, total - total // 2
        begins.append(small if auto_pad == "SAME_UPPER" else large)
        ends.append(large if auto_pad == "SAME_UPPER" else small)
    return begins + ends


def window_out(size: int, k: int, s: int, d: int, pad_total: int, ceil_mode: int = 0,
               pad_begin: int = 0) -> int:
    """Output length of a sliding window (conv/pool) along one axis."""
    span = (k - 1) * d + 1
    num = size + pad_total - span
    if num < 0:
        raise Unsupported(f"window {span} is larger than the padded input {size + pad_total}")
    if not ceil_mode:
        return num // s + 1
    out = -(-num // s) + 1
    if (out - 1) * s >= size + pad_begin:  # the last window must start inside the input or left pad
        out -= 1
    return out
