"""The small typed IR every stage speaks.

A Graph holds tensors by name, ops in topological order, and the names of its
inputs and outputs. Everything is immutable by convention: a pass builds a new
Graph (``graph.replace(...)``) instead of editing one in place.

Conventions (the contract between the front end, the passes and later stages):

- Op kinds are ONNX op types with every attribute made explicit (ONNX defaults
  filled in, auto_pad resolved into ``pads``), plus our own kinds:
  ``L2Norm`` (attrs: axis, eps) for the ReduceL2/Clip/Expand/Div pattern and
  ``Affine`` (inputs x, scale, bias; per-channel along axis 1) for a
  per-channel multiply-add that could not be folded into a convolution.
- Activation fused into the producing op appears as attrs ``clamp=(lo, hi)``
  (floats, ``-inf``/``inf`` for an open side) and ``act`` naming what was fused
  (``"Relu"``, ``"Clip"``...). An op without a fused activation has no ``clamp``.
- Shapes are fixed tuples of positive ints; layout is ONNX's (NCHW).
- A tensor with ``data`` is a constant (weights, biases, shape constants).
- After quantization tensors carry ``quant`` (scale, zero point, axis); the
  integer-only parameters of each op live beside the graph (see quant/), not on it.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from .errors import BadInputError, InternalError

DTYPES = ("float32", "float64", "int8", "uint8", "int16", "int32", "int64", "bool")


@dataclass(frozen=True, eq=False)
class QuantInfo:
    """Affine quantization of a tensor: real = scale * (q - zero_point).

    ``scale`` and ``zero_point`` are numpy arrays: shape () per tensor, shape (C,)
    per channel along ``axis``. ``dtype`` is the integer storage type.
    """

    scale: np.ndarray
    zero_point: np.ndarray
    axis: int | None = None
    dtype: str = "int8"

    @property
    def per_channel(self) -> bool:
        return self.axis is not None

    def describe(self) -> str:
        if self.per_channel:
            return (f"{self.dtype} per-channel(axis={self.axis}, n={self.scale.size}, "
                    f"scale=[{float(np.min(self.scale)):.4g}..{float(np.max(self.scale)):.4g}])")
        return f"{self.dtype} scale={float(self.scale):.6g} zp={int(self.zero_point)}"


@dataclass(frozen=True, eq=False)
class Tensor:
    name: str
    shape: tuple[int, ...]
    dtype: str = "float32"
    data: np.ndarray | None = None
    quant: QuantInfo | None = None

    @property
    def is_const(self) -> bool:
        return self.data is not None

    @property
    def size(self) -> int:
        return int(math.prod(self.shape))

    @property
    def nbytes(self) -> int:
        return self.size * np.dtype(self.dtype).itemsize

    def replace(self, **changes: Any) -> "Tensor":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class Op:
    kind: str
    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def replace(self, **changes: Any) -> "Op":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class Graph:
    tensors: Mapping[str, Tensor]
    ops: tuple[Op, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    name: str = "model"
    metadata: Mapping[str, str] = field(default_factory=dict)

    # ---- construction -------------------------------------------------
    def replace(self, **changes: Any) -> "Graph":
        if "ops" in changes:
            changes["ops"] = tuple(changes["ops"])
        return dataclasses.replace(self, **changes)

    def with_tensors(self, updates: Iterable[Tensor]) -> "Graph":
        tensors = dict(self.tensors)
        for t in updates:
            tensors[t.name] = t
        return self.replace(tensors=tensors)

    # ---- queries ------------------------------------------------------
    def tensor(self, name: str) -> Tensor:
        try:
            return self.tensors[name]
        except KeyError:
            raise InternalError(f"graph {self.name!r} has no tensor {name!r}") from None

    def const(self, name: str) -> np.ndarray | None:
        """The constant value of a tensor, or None when it is computed at run time."""
        t = self.tensors.get(name)
        return None if t is None else t.data

    def producer(self, name: str) -> Op | None:
        for op in self.ops:
            if name in op.outputs:
                return op
        return None

    def consumers(self, name: str) -> list[Op]:
        return [op for op in self.ops if name in op.inputs]

    def producers(self) -> dict[str, Op]:
        return {out: op for op in self.ops for out in op.outputs}

    def consumer_map(self) -> dict[str, list[Op]]:
        result: dict[str, list[Op]] = {}
        for op in self.ops:
            for name in op.inputs:
                if name:
                    result.setdefault(name, []).append(op)
        return result

    def op(self, name: str) -> Op:
        for op in self.ops:
            if op.name == name:
                return op
        raise InternalError(f"graph {self.name!r} has no op {name!r}")

    def activations(self) -> list[Tensor]:
        """Every non-constant tensor: graph inputs and op outputs, in order of definition."""
        names = list(self.inputs) + [o for op in self.ops for o in op.outputs]
        return [self.tensors[n] for n in names]

    # ---- checks -------------------------------------------------------
    def verify(self) -> "Graph":
        """Check structural invariants; raise InternalError naming the first violation."""
        problems = self.problems()
        if problems:
            raise InternalError(f"IR verification failed for {self.name!r}: " + "; ".join(problems[:10]))
        return self

    def problems(self) -> list[str]:
        problems: list[str] = []
        for key, t in self.tensors.items():
            if key != t.name:
                problems.append(f"tensor key {key!r} holds tensor named {t.name!r}")
            if t.dtype not in DTYPES:
                problems.append(f"tensor {t.name!r} has unknown dtype {t.dtype!r}")
            if any((not isinstance(d, (int, np.integer))) or d < 0 for d in t.shape):
                problems.append(f"tensor {t.name!r} has a bad shape {t.shape}")
            if t.data is not None and tuple(t.data.shape) != tuple(t.shape):
                problems.append(f"constant {t.name!r} data shape {t.data.shape} != {t.shape}")
        defined = set(self.inputs)
        for name in self.inputs:
            if name not in self.tensors:
                problems.append(f"graph input {name!r} has no tensor")
            elif self.tensors[name].is_const:
                problems.append(f"graph input {name!r} is a constant")
        op_names: set[str] = set()
        for op in self.ops:
            if op.name in op_names:
                problems.append(f"op name {op.name!r} is used twice")
            op_names.add(op.name)
            for name in op.inputs:
                if not name:
                    continue  # optional input left out
                if name not in self.tensors:
                    problems.append(f"op {op.name!r} reads unknown tensor {name!r}")
                elif not self.tensors[name].is_const and name not in defined:
                    problems.append(f"op {op.name!r} reads {name!r} before it is produced")
            for name in op.outputs:
                if name in defined:
                    problems.append(f"tensor {name!r} is produced twice")
                if name not in self.tensors:
                    problems.append(f"op {op.name!r} writes unknown tensor {name!r}")
                elif self.tensors[name].is_const:
                    problems.append(f"op {op.name!r} writes constant {name!r}")
                defined.add(name)
        for name in self.outputs:
            if name not in defined and not (name in self.tensors and self.tensors[name].is_const):
                problems.append(f"graph output {name!r} is never produced")
        return problems

    # ---- text form ----------------------------------------------------
    def to_text(self) -> str:
        """A stable, one-op-per-line dump (MLIR-like), diffable between passes."""
        lines = [f"graph {self.name}"]
        for key in sorted(self.metadata):
            lines.append(f"  meta {key} = {self.metadata[key]!r}")
        for name in self.inputs:
            lines.append(f"  input %{name}: {_type_text(self.tensors[name])}")
        for op in self.ops:
            args = ", ".join(_arg_text(self, n) for n in op.inputs)
            attrs = ", ".join(f"{k}={_attr_text(op.attrs[k])}" for k in sorted(op.attrs))
            outs = ", ".join(f"%{o}: {_type_text(self.tensors[o])}" for o in op.outputs)
            lines.append(f"  {outs} = {op.kind}[{op.name}]({args})" + (f" {{{attrs}}}" if attrs else ""))
        lines.append("  return " + ", ".join(f"%{o}" for o in self.outputs))
        return "\n".join(lines) + "\n"


def _type_text(t: Tensor) -> str:
    text = f"{t.dtype}[{'x'.join(str(d) for d in t.shape)}]"
    if t.quant is not None:
        text += f" q({t.quant.describe()})"
    return text


def _arg_text(g: Graph, name: str) -> str:
    if not name:
        return "_"
    t = g.tensors.get(name)
    if t is not None and t.is_const:
        return f"%{name}<const {_type_text(t)}>"
    return f"%{name}"


def _attr_text(value: Any) -> str:
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_attr_text(v) for v in value) + "]"
    if isinstance(value, np.ndarray):
        return f"array{list(value.shape)}"
    return repr(value)


def unique_name(existing: Mapping[str, Any] | set[str], base: str) -> str:
    """A name not yet in ``existing``: base, base_1, base_2, ..."""
    if base not in existing:
        return base
    i = 1
    while f"{base}_{i}" in existing:
        i += 1
    return f"{base}_{i}"


def check_shape(name: str, shape: Iterable[int]) -> tuple[int, ...]:
    """Validate a concrete tensor shape from user data; raise BadInputError if it is not."""
    shape = tuple(int(d) for d in shape)
    if any(d <= 0 for d in shape):
        raise BadInputError(f"tensor {name!r} has a zero or negative dimension: {shape}")
    return shape
