"""Float IR -> ONNX ModelProto (opset 17) that onnx.checker accepts and onnxruntime runs.

Every IR tensor keeps its name. Canonical attributes that ONNX wants as inputs
(Reshape shape, Slice starts/ends/axes/steps, Pad pads/value, Squeeze/Unsqueeze
axes, Clip min/max, Resize scales/sizes, Expand shape, Tile repeats, ReduceSum
axes) become initializers named ``<op>__<what>``. Attributes that are not in the
ONNX schema of the kind (e.g. ``act``) are dropped.

Our own conventions:

- ``clamp=(lo, hi)`` on any op: the op writes ``<out>__raw`` and a Relu (lo=0,
  hi=inf) or Clip writes the IR name ``<out>``.
- ``Affine(x, scale[C], bias[C])``: Mul and Add with constants reshaped to
  (1, C, 1, ...) so they broadcast along axis 1.
- ``L2Norm{axis, eps}``: y = x / max(||x||_2 over axis, eps), as
  ReduceL2(keepdims) -> Clip(min=eps) -> Div, which is torch.nn.functional.normalize.
"""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np
import onnx
from onnx import helper, numpy_helper

from ..errors import InternalError
from ..ir import Graph, Op, unique_name

EXPORT_OPSET = 17
_REDUCE_ATTR_AXES = ("ReduceL2", "ReduceMean", "ReduceMax", "ReduceMin")


def onnx_type(dtype: str) -> int:
    return helper.np_dtype_to_tensor_dtype(np.dtype(dtype))


class _Builder:
    def __init__(self, graph: Graph):
        self.graph = graph
        self.nodes: list[onnx.NodeProto] = []
        self.inits: list[onnx.TensorProto] = []
        self.names: set[str] = set(graph.tensors) | {op.name for op in graph.ops}

    def fresh(self, base: str) -> str:
        name = unique_name(self.names, base)
        self.names.add(name)
        return name

    def const(self, base: str, value) -> str:
        name = self.fresh(base)
        self.inits.append(numpy_helper.from_array(np.array(value, order="C"), name))
        return name

    def node(self, kind: str, inputs: Sequence[str], outputs: Sequence[str], name: str, **attrs) -> None:
        self.nodes.append(helper.make_node(kind, list(inputs), list(outputs), name=self.fresh(name), **attrs))


def _schema_attrs(kind: str, attrs) -> dict:
    try:
        allowed = onnx.defs.get_schema(kind, EXPORT_OPSET).attributes
    except Exception:  # noqa: BLE001
        raise InternalError(f"cannot export op kind {kind!r}: not an ONNX op and not an IR convention") from None
    out = {}
    for key, value in attrs.items():
        if key in allowed:
            out[key] = list(value) if isinstance(value, tuple) else value
    return out


def _scalar_like(b: _Builder, op: Op, what: str, value: float) -> str:
    dtype = b.graph.tensors[op.inputs[0]].dtype
    return b.const(f"{op.name}__{what}", np.array(value, dtype=dtype))


def _emit(b: _Builder, op: Op, outputs: list[str]) -> None:
    """Emit ONNX nodes computing ``op`` into ``outputs``."""
    k, a, x = op.kind, op.attrs, list(op.inputs)
    i64 = lambda what, v: b.const(f"{op.name}__{what}", np.asarray(v, dtype=np.int64))  # noqa: E731
    if k == "Reshape":
        b.node(k, [x[0], i64("shape", a["shape"])], outputs, op.name, allowzero=int(a.get("allowzero", 0)))
    elif k in ("Squeeze", "Unsqueeze"):
        b.node(k, [x[0], i64("axes", a["axes"])], outputs, op.name)
    elif k == "Slice":
        dims = b.graph.tensors[x[0]].shape
        ends = [(-dims[ax] - 1 if (e == -1 and s < 0) else e) for e, ax, s in zip(a["ends"], a["axes"], a["steps"])]
        b.node(k, [x[0], i64("starts", a["starts"]), i64("ends", ends), i64("axes", a["axes"]),
                   i64("steps", a["steps"])], outputs, op.name)
    elif k == "Pad":
        b.node(k, [x[0], i64("pads", a["pads"]), _scalar_like(b, op, "value", a.get("value", 0.0))],
               outputs, op.name, mode=a.get("mode", "constant"))
    elif k == "Split":
        b.node(k, [x[0], i64("split", a["split"])], outputs, op.name, axis=int(a["axis"]))
    elif k == "Expand":
        b.node(k, [x[0], i64("shape", a["shape"])], outputs, op.name)
    elif k == "Tile":
        b.node(k, [x[0], i64("repeats", a["repeats"])], outputs, op.name)
    elif k == "Clip":
        _emit_clip(b, op, x[0], outputs[0], a.get("min", -math.inf), a.get("max", math.inf))
    elif k == "ReduceSum":
        b.node(k, [x[0], i64("axes", a["axes"])], outputs, op.name, keepdims=int(a["keepdims"]))
    elif k in _REDUCE_ATTR_AXES:
        b.node(k, x[:1], outputs, op.name, axes=list(a["axes"]), keepdims=int(a["keepdims"]))
    elif k in ("MaxPool", "AveragePool") and a.get("ceil_mode", 0):
        b.node(k, x[:1], outputs, op.name, **_schema_attrs(k, _ceil_as_pads(b.graph, op)))
    elif k == "Resize":
        _emit_resize(b, op, outputs)
    elif k == "Cast":
        b.node(k, x, outputs, op.name, to=onnx_type(a["to"]))
    elif k == "Affine":
        _emit_affine(b, op, outputs)
    elif k == "L2Norm":
        _emit_l2norm(b, op, outputs)
    else:
        b.node(k, x, outputs, op.name, **_schema_attrs(k, a))


def _ceil_as_pads(graph: Graph, op: Op) -> dict:
    """ceil_mode=1 as extra end padding with ceil_mode=0 (same windows, so the same result).

    onnxruntime (like PyTorch) drops a last window that would start in the end padding;
    onnx shape inference does not, so a ceil-mode pool with such a window would fail
    onnx.checker against its true output shape. The import refuses the one case where
    the rewrite is not exact (AveragePool counting pads).
    """
    a = dict(op.attrs)
    x = graph.tensors[op.inputs[0]].shape
    out = graph.tensors[op.outputs[0]].shape
    n = len(a["kernel_shape"])
    pads = list(a["pads"])
    dil = a.get("dilations", (1,) * n)
    for i in range(n):
        span = (a["kernel_shape"][i] - 1) * dil[i] + 1
        pads[n + i] = max(pads[n + i], (out[2 + i] - 1) * a["strides"][i] + span - x[2 + i] - pads[i])
    if a.get("count_include_pad", 0) and pads != list(a["pads"]):
        return a  # exact only without the rewrite (the import made sure onnx agrees on the shape)
    a.update(pads=tuple(pads), ceil_mode=0)
    return a


def _emit_clip(b: _Builder, op: Op, x: str, y: str, lo: float, hi: float) -> None:
    if lo == 0.0 and hi == math.inf:
        b.node("Relu", [x], [y], op.name + "__relu")
        return
    lo_name = "" if lo == -math.inf else _scalar_like(b, op, "min", lo)
    hi_name = "" if hi == math.inf else _scalar_like(b, op, "max", hi)
    inputs = [x, lo_name, hi_name]
    while inputs[-1] == "":
        inputs.pop()
    b.node("Clip", inputs, [y], op.name + ("__clamp" if op.kind != "Clip" else ""))


def _emit_resize(b: _Builder, op: Op, outputs: list[str]) -> None:
    a = op.attrs
    in_shape = b.graph.tensors[op.inputs[0]].shape
    scales = np.asarray(a["scales"], dtype=np.float32)
    # scales reproduce the computation exactly when float32 (onnxruntime) and float64 (onnx shape
    # inference) both floor in * scale to the size; otherwise give sizes (scale = out / in)
    f32 = [int(math.floor(np.float32(d) * s)) for d, s in zip(in_shape, scales)]
    f64 = [int(math.floor(float(d) * float(s))) for d, s in zip(in_shape, scales)]
    if f32 == f64 == list(a["sizes"]):
        extra = ["", b.const(f"{op.name}__scales", scales)]
    else:
        extra = ["", "", b.const(f"{op.name}__sizes", np.asarray(a["sizes"], dtype=np.int64))]
    b.node("Resize", [op.inputs[0], *extra], outputs, op.name, **_schema_attrs("Resize", a))


def _emit_affine(b: _Builder, op: Op, outputs: list[str]) -> None:
    x, scale, bias = op.inputs
    rank = len(b.graph.tensors[x].shape)
    shape = (1, -1) + (1,) * (rank - 2)
    s_name, b_name = _channel_const(b, op, scale, shape), _channel_const(b, op, bias, shape)
    mid = b.fresh(f"{outputs[0]}__scaled")
    b.node("Mul", [x, s_name], [mid], op.name + "__mul")
    b.node("Add", [mid, b_name], outputs, op.name)


def _channel_const(b: _Builder, op: Op, name: str, shape: tuple[int, ...]) -> str:
    data = b.graph.const(name)
    if data is not None:
        return b.const(f"{name}__bcast", data.reshape(shape))
    out = b.fresh(f"{name}__bcast")
    b.node("Reshape", [name, b.const(f"{op.name}__shape", np.asarray(shape, np.int64))], [out], op.name + "__reshape")
    return out


def _emit_l2norm(b: _Builder, op: Op, outputs: list[str]) -> None:
    x = op.inputs[0]
    norm, clipped = b.fresh(f"{outputs[0]}__norm"), b.fresh(f"{outputs[0]}__norm_clip")
    b.node("ReduceL2", [x], [norm], op.name + "__reducel2", axes=[int(op.attrs["axis"])], keepdims=1)
    b.node("Clip", [norm, _scalar_like(b, op, "eps", float(op.attrs["eps"]))], [clipped], op.name + "__clip")
    b.node("Div", [x, clipped], outputs, op.name)


def _emit_op(b: _Builder, op: Op) -> None:
    clamp = op.attrs.get("clamp")
    if clamp is not None and op.kind == "Clip":  # a clamp on a Clip narrows its bounds
        lo = max(float(op.attrs.get("min", -math.inf)), float(clamp[0]))
        hi = min(float(op.attrs.get("max", math.inf)), float(clamp[1]))
        op = op.replace(attrs={**op.attrs, "min": lo, "max": hi})
    if clamp is None or op.kind == "Clip":
        _emit(b, op, list(op.outputs))
        return
    if len(op.outputs) != 1:
        raise InternalError(f"op {op.name!r} has a clamp but {len(op.outputs)} outputs")
    raw = b.fresh(f"{op.outputs[0]}__raw")
    _emit(b, op, [raw])
    _emit_clip(b, op, raw, op.outputs[0], float(clamp[0]), float(clamp[1]))


def _value_info(graph: Graph, name: str) -> onnx.ValueInfoProto:
    t = graph.tensor(name)
    return helper.make_tensor_value_info(name, onnx_type(t.dtype), list(t.shape))


def export_onnx(graph: Graph, extra_outputs: Iterable[str] = ()) -> onnx.ModelProto:
    """The IR as an ONNX model; ``extra_outputs`` (any IR tensor names) become graph outputs too."""
    b = _Builder(graph)
    outputs = list(dict.fromkeys(list(graph.outputs) + list(extra_outputs)))
    const_outputs = [n for n in outputs if graph.tensor(n).is_const]
    for name in const_outputs:
        b.nodes.append(helper.make_node("Constant", [], [name], name=b.fresh(f"{name}__const"),
                                        value=numpy_helper.from_array(graph.tensor(name).data, name)))
    used = {i for op in graph.ops for i in op.inputs if i}
    for name in sorted(used):
        t = graph.tensors[name]
        if t.is_const and name not in const_outputs:
            b.inits.append(numpy_helper.from_array(np.array(t.data, order="C"), name))
    for op in graph.ops:
        _emit_op(b, op)
    onnx_graph = helper.make_graph(
        b.nodes, graph.name, [_value_info(graph, n) for n in graph.inputs],
        [_value_info(graph, n) for n in outputs], initializer=b.inits)
    model = helper.make_model(onnx_graph, opset_imports=[helper.make_opsetid("", EXPORT_OPSET)],
                              producer_name="gideon-deploy")
    model.ir_version = 8
    return model
