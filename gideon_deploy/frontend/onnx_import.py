"""ONNX ModelProto -> float IR.

Order of work: read the file (external data resolved against its directory),
check the graph (opset, initialisers, inputs with fixed shapes, every tensor
produced once, no cycle), then walk the nodes in topological order. Each node
goes to its handler (ops_nn, ops_elementwise, ops_tensor), which infers output
shapes and emits canonical ops; ops whose inputs are all constants and whose
kind evaluate.py knows are folded on the spot, so shape subgraphs
(Shape -> Gather -> Unsqueeze -> Concat -> Reshape ...) vanish and their
consumers see constants. Unsupported nodes are collected and reported together.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping

import numpy as np
import onnx
from onnx import external_data_helper, helper, numpy_helper

from ..errors import BadInputError, InternalError, UnsupportedModelError
from ..ir import DTYPES, Graph, Op, Tensor, unique_name
from . import ops_elementwise, ops_nn, ops_tensor
from .context import NodeCtx, Unsupported, dtype_name, onnx_attrs
from .evaluate import evaluate, foldable

HANDLERS = {**ops_nn.HANDLERS, **ops_elementwise.HANDLERS, **ops_tensor.HANDLERS}
SUPPORTED_OPS = tuple(sorted(set(HANDLERS) | {"Constant"}))
MIN_OPSET, MAX_OPSET = 7, 21
KEPT_METADATA = ("adaptive_threshold", "quant_observer")  # metadata_props carried into Graph.metadata
# (compile's keypoint threshold; the observer of --observer model, quant.observers.resolve_observer)
MAX_ELEMENTS = 1 << 27  # per tensor: 128 Mi elements (512 MiB in float32)


def read_model(path: str | Path) -> onnx.ModelProto:
    """Parse an ONNX file and load its external data from the file's directory."""
    path = Path(path)
    if not path.is_file():
        raise BadInputError(f"{path}: no such model file")
    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception as exc:  # noqa: BLE001 - protobuf raises several types
        raise BadInputError(f"{path}: not a readable ONNX model ({type(exc).__name__}: {exc})") from None
    if not model.HasField("graph") or not model.graph.node:
        raise BadInputError(f"{path}: not an ONNX model (no graph nodes found); is the file truncated?")
    try:
        external_data_helper.load_external_data_for_model(model, str(path.parent))
    except Exception as exc:  # noqa: BLE001
        raise BadInputError(f"{path}: cannot load external tensor data ({exc}); keep the data "
                            "files next to the model") from None
    return model


def load_model(path: str | Path, input_shapes: Mapping[str, tuple] | None = None) -> Graph:
    """The float IR of an ONNX file; ``input_shapes`` fixes dynamic input dims by input name."""
    return load_proto(read_model(path), input_shapes, source=str(path))


def load_proto(model: onnx.ModelProto, input_shapes: Mapping[str, tuple] | None = None,
               source: str = "<model>") -> Graph:
    """The float IR of a ModelProto; ``source`` names it in error messages and metadata."""
    _check_text(model, source)
    opset = _default_opset(model, source)
    g = model.graph
    tensors: dict[str, Tensor] = {}
    for init in g.initializer:
        tensors[init.name] = _initializer(init, source)
    if g.sparse_initializer:
        raise UnsupportedModelError(f"{source}: sparse initializers are not supported")
    inputs = [vi for vi in g.input if vi.name not in tensors]
    _check_shape_names(input_shapes or {}, inputs, source)
    _check_dynamic_inputs(inputs, input_shapes or {}, source)
    for vi in inputs:
        tensors[vi.name] = _graph_input(vi, source, input_shapes or {})
    order = _topological_order(g, set(tensors), source)
    ops = _walk(order, opset, tensors, source, _live_outputs(order, [o.name for o in g.output]))
    outputs = tuple(o.name for o in g.output)
    for name in outputs:
        if name not in tensors:
            raise BadInputError(f"{source}: graph output {name!r} is never produced")
    metadata = {"source": source, "opset": str(opset), "producer": model.producer_name}
    metadata.update({p.key: p.value for p in model.metadata_props if p.key in KEPT_METADATA})
    graph = Graph(tensors=_referenced(tensors, ops, inputs, outputs), ops=tuple(ops),
                  inputs=tuple(vi.name for vi in inputs), outputs=outputs,
                  name=g.name or Path(source).stem, metadata=metadata)
    return graph.verify()


def _check_text(model: onnx.ModelProto, source: str) -> None:
    """Every name we read must be text: protobuf hands back bytes for a string that is not valid UTF-8."""
    def check(value, what: str) -> None:
        if isinstance(value, bytes):
            raise BadInputError(f"{source}: {what} {value!r} is not valid UTF-8 (ONNX names are UTF-8 text): "
                                "rename it in the model")

    g = model.graph
    check(g.name, "the graph name")
    check(model.producer_name, "the producer name")
    for o in model.opset_import:
        check(o.domain, "an opset domain")
    for i, node in enumerate(g.node):
        check(node.op_type, f"the op type of node {i}")
        what = f"node {i} ({node.op_type})"
        check(node.name, f"the name of {what}")
        check(node.domain, f"the domain of {what}")
        for name in (*node.input, *node.output):
            check(name, f"a tensor name of {what}")
        for a in node.attribute:
            check(a.name, f"an attribute name of {what}")
    for kind, items in (("graph input", g.input), ("graph output", g.output), ("value_info", g.value_info),
                        ("initializer", g.initializer)):
        for item in items:
            check(item.name, f"the name of a {kind}")


def _default_opset(model: onnx.ModelProto, source: str) -> int:
    versions = [o.version for o in model.opset_import if o.domain in ("", "ai.onnx")]
    if not versions:
        raise BadInputError(f"{source}: the model imports no default-domain opset")
    opset = versions[0]
    if not MIN_OPSET <= opset <= MAX_OPSET:
        raise UnsupportedModelError(f"{source}: opset {opset} is not supported (supported: "
                                    f"{MIN_OPSET}..{MAX_OPSET}); re-export with opset 17")
    return opset


def _ir_dtype(elem_type: int, what: str) -> str:
    try:
        name = dtype_name(helper.tensor_dtype_to_np_dtype(elem_type))
    except Exception:  # noqa: BLE001
        name = f"type {elem_type}"
    if name not in DTYPES:
        raise UnsupportedModelError(f"{what} has element type {name}, not supported (supported: {list(DTYPES)})")
    return name


def _initializer(init: onnx.TensorProto, source: str) -> Tensor:
    _ir_dtype(init.data_type, f"{source}: initializer {init.name!r}")
    try:
        data = numpy_helper.to_array(init)
    except Exception as exc:  # noqa: BLE001
        raise BadInputError(f"{source}: initializer {init.name!r} is unreadable ({exc}); "
                            "the file may be truncated or its external data missing") from None
    return _const_tensor(init.name, data, f"{source}: initializer {init.name!r}")


def _const_tensor(name: str, data: np.ndarray, what: str) -> Tensor:
    data = np.array(data, order="C")
    if np.issubdtype(data.dtype, np.floating) and data.size and not np.all(np.isfinite(data)):
        bad = int(np.size(data) - np.count_nonzero(np.isfinite(data)))
        raise BadInputError(f"{what} holds {bad} NaN/inf values; fix the weights before compiling")
    if data.dtype.name not in DTYPES:
        raise UnsupportedModelError(f"{what} has dtype {data.dtype.name}, not supported")
    return Tensor(name, tuple(int(d) for d in data.shape), dtype_name(data.dtype), data=data)


def _static_dim(d) -> int | None:
    """A dim's fixed size; None for a dynamic one (a dim_param, no value, or a value <= 0:
    some exporters write -1 or 0 for a dynamic axis)."""
    return int(d.dim_value) if d.HasField("dim_value") and d.dim_value > 0 else None


def _is_dynamic(vi: onnx.ValueInfoProto) -> bool:
    tt = vi.type.tensor_type
    return not tt.HasField("shape") or any(_static_dim(d) is None for d in tt.shape.dim)


def _check_dynamic_inputs(inputs, input_shapes: Mapping[str, tuple], source: str) -> None:
    """One error naming every dynamic input that --input-shape does not fix, with its declared shape."""
    missing = [vi for vi in inputs if vi.type.HasField("tensor_type") and vi.name not in input_shapes
               and _is_dynamic(vi)]
    if not missing:
        return
    lines = [f"  {vi.name!r}: declared {_dims_text(vi.type.tensor_type)}, "
             f"e.g. {_shape_hint(vi.name, vi.type.tensor_type)}" for vi in missing]
    raise BadInputError(f"{source}: {len(missing)} input(s) with dynamic dimensions (a name, -1, 0 or no "
                        "value): fix every one with --input-shape NAME=D0,D1,... (any positive size "
                        "for a dynamic dim)\n" + "\n".join(lines))


def _graph_input(vi: onnx.ValueInfoProto, source: str, input_shapes: Mapping[str, tuple]) -> Tensor:
    tt = vi.type.tensor_type
    if not vi.type.HasField("tensor_type"):
        raise UnsupportedModelError(f"{source}: input {vi.name!r} is not a tensor")
    dtype = _ir_dtype(tt.elem_type, f"{source}: input {vi.name!r}")
    hint = _shape_hint(vi.name, tt)
    if vi.name in input_shapes:
        shape = tuple(int(d) for d in input_shapes[vi.name])
        if tt.HasField("shape"):
            declared = [_static_dim(d) for d in tt.shape.dim]
            if len(declared) != len(shape) or any(d is not None and d != s for d, s in zip(declared, shape)):
                raise BadInputError(f"{source}: --input-shape {vi.name}={','.join(map(str, shape))} "
                                    f"does not match the declared shape {_dims_text(tt)} (only its dynamic "
                                    f"dims may take any size); e.g. {hint}")
    else:
        shape = tuple(_static_dim(d) for d in tt.shape.dim)
    if any(d <= 0 for d in shape):
        raise BadInputError(f"{source}: input {vi.name!r} has a zero or negative dimension {shape}; "
                            f"fix it with {hint}")
    if math.prod(shape) > MAX_ELEMENTS:
        raise BadInputError(f"{source}: input {vi.name!r} of shape {shape} has {math.prod(shape)} elements, "
                            f"more than the {MAX_ELEMENTS} supported; give a smaller {hint}")
    return Tensor(vi.name, shape, dtype)


def _shape_hint(name: str, tt) -> str:
    """The --input-shape flag to suggest: declared dims kept, unknown ones from 1,1,192,256."""
    dims = [_static_dim(d) or 0 for d in tt.shape.dim] if tt.HasField("shape") else []
    if len(dims) != 4 and any(dims):
        example = [d or 1 for d in dims]
    else:
        example = [d or e for d, e in zip(dims or [0] * 4, (1, 1, 192, 256))]
    return f"--input-shape {name}={','.join(map(str, example))}"


def _dims_text(tt) -> str:
    """The declared shape as written: dim_param names, dim_value numbers (-1 and 0 too), ? for none."""
    if not tt.HasField("shape"):
        return "(no shape)"
    return "[" + ", ".join(d.dim_param if d.dim_param else (str(d.dim_value) if d.HasField("dim_value") else "?")
                           for d in tt.shape.dim) + "]"


def _check_shape_names(input_shapes, inputs, source: str) -> None:
    names = {vi.name for vi in inputs}
    for name in input_shapes:
        if name not in names:
            raise BadInputError(f"{source}: --input-shape names {name!r}, which is not a model input "
                                f"(inputs: {sorted(names)})")


def _topological_order(g: onnx.GraphProto, available: set[str], source: str) -> list[onnx.NodeProto]:
    producer: dict[str, int] = {}
    for i, node in enumerate(g.node):
        for out in node.output:
            if not out:
                continue
            if out in producer or out in available:
                raise BadInputError(f"{source}: tensor {out!r} is produced twice (node {_label(node, i)})")
            producer[out] = i
    deps: list[set[int]] = []
    for i, node in enumerate(g.node):
        d = set()
        for name in node.input:
            if not name or name in available:
                continue
            if name not in producer:
                raise BadInputError(f"{source}: node {_label(node, i)} reads tensor {name!r}, which no node "
                                    "produces and is neither an input nor an initializer (missing initializer?)")
            d.add(producer[name])
        deps.append(d)
    order, state = [], [0] * len(g.node)  # 0 new, 1 on stack, 2 done
    for root in range(len(g.node)):
        stack = [(root, iter(sorted(deps[root])))]
        if state[root]:
            continue
        state[root] = 1
        while stack:
            i, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                stack.pop(); state[i] = 2; order.append(i)
            elif state[nxt] == 1:
                raise BadInputError(f"{source}: the graph has a cycle through node {_label(g.node[nxt], nxt)}")
            elif state[nxt] == 0:
                state[nxt] = 1
                stack.append((nxt, iter(sorted(deps[nxt]))))
    return [g.node[i] for i in order]


def _label(node: onnx.NodeProto, index: int) -> str:
    return f"{node.name or '#' + str(index)} ({node.op_type})"


def _live_outputs(order, outputs) -> set[str]:
    """Tensors the graph outputs depend on (an unsupported node outside them is not an error)."""
    needed = set(outputs)
    for node in reversed(order):
        if any(o in needed for o in node.output):
            needed.update(i for i in node.input if i)
    return needed


def _walk(order, opset: int, tensors: dict[str, Tensor], source: str, live: set[str]) -> list[Op]:
    """Run every node's handler in order; collect all unsupported nodes the outputs depend on."""
    ops: list[Op] = []
    names: set[str] = set()
    static: set[str] = set()
    unknown: set[str] = set()
    unsupported: list[tuple[str, onnx.NodeProto]] = []
    for index, node in enumerate(order):
        name = unique_name(names, node.name or f"{node.op_type}_{index}")
        if any(i in unknown for i in node.input if i) and node.op_type in HANDLERS:
            unknown.update(node.output)
            continue
        if node.domain not in ("", "ai.onnx") or node.op_type not in HANDLERS and node.op_type != "Constant":
            unsupported.append((_unsupported_line(node, name, tensors, unknown, "no handler"), node))
            unknown.update(node.output)
            continue
        if node.op_type == "Constant":
            tensors[node.output[0]] = _const_tensor(node.output[0], _constant_value(node, source),
                                                    f"{source}: Constant node {name!r}")
            continue
        _check_arity(node, name, opset, source)
        ctx = NodeCtx(node, name, opset, tensors, ops, names, static)
        start = len(ops)
        try:
            _run_handler(ctx, source, lambda: _fold_new_ops(ops, start, tensors, static, names))
        except Unsupported as exc:
            del ops[start:]
            unsupported.append((_unsupported_line(node, name, tensors, unknown, str(exc)), node))
            unknown.update(node.output)
            continue
        _check_outputs(node, name, tensors, source)
    unsupported = [line for line, node in unsupported if any(o in live for o in node.output)]
    if unsupported:
        raise UnsupportedModelError(
            f"{source}: {len(unsupported)} unsupported node(s):\n  " + "\n  ".join(unsupported)
            + "\nsupported ops: " + ", ".join(SUPPORTED_OPS))
    return ops


def _check_arity(node: onnx.NodeProto, name: str, opset: int, source: str) -> None:
    """Input and output counts within the ONNX schema of the node's opset."""
    try:
        schema = onnx.defs.get_schema(node.op_type, opset, "")
    except Exception:  # noqa: BLE001 - no schema at this opset
        raise BadInputError(f"{source}: node {name!r}: {node.op_type} does not exist in opset {opset}") from None
    n_in = len(node.input)
    while n_in and not node.input[n_in - 1]:
        n_in -= 1
    if not schema.min_input <= n_in or len(node.input) > schema.max_input or \
            not schema.min_output <= len(node.output) <= schema.max_output:
        raise BadInputError(f"{source}: node {name!r} ({node.op_type}) has {n_in} inputs and {len(node.output)} "
                            f"outputs; opset {opset} allows {schema.min_input}..{schema.max_input} inputs and "
                            f"{schema.min_output}..{schema.max_output} outputs")


def _run_handler(ctx: NodeCtx, source: str, fold) -> None:
    """Run the node's handler, then fold; malformed attributes become a bad-input error naming the node."""
    try:
        HANDLERS[ctx.node.op_type](ctx)
        fold()
    except (Unsupported, InternalError):
        raise
    except (TypeError, ValueError, KeyError, IndexError, AttributeError) as exc:
        raise BadInputError(f"{source}: node {ctx.name!r} ({ctx.node.op_type}) is malformed: "
                            f"{type(exc).__name__}: {exc}") from None


def _unsupported_line(node, name, tensors, unknown, reason: str) -> str:
    shapes = []
    for i in node.input:
        t = tensors.get(i)
        if not i:
            shapes.append("-")
            continue
        shapes.append("?" if t is None or i in unknown else "x".join(map(str, t.shape)) or "scalar")
    domain = f"{node.domain}." if node.domain else ""
    return f"{name}: {domain}{node.op_type} inputs [{', '.join(shapes)}]: {reason}"


def _fold_new_ops(ops: list[Op], start: int, tensors: dict[str, Tensor], static: set[str],
                  names: set[str]) -> None:
    kept = []
    for op in ops[start:]:
        args = [tensors[i].data if i else None for i in op.inputs]
        sizes = [tensors[o].size for o in op.outputs]
        results = evaluate(op, args) if foldable(op, args, sizes) else None
        if results is None:
            kept.append(op)
            if all(not i or tensors[i].is_const or i in static for i in op.inputs):
                static.update(op.outputs)
            continue
        names.discard(op.name)
        for out, value in zip(op.outputs, results):
            if tuple(value.shape) != tensors[out].shape:
                raise InternalError(f"folding {op.name!r} gave shape {value.shape}, inferred {tensors[out].shape}")
            tensors[out] = Tensor(out, tuple(value.shape), dtype_name(value.dtype), data=value)
    ops[start:] = kept


def _check_outputs(node, name: str, tensors: dict[str, Tensor], source: str) -> None:
    for out in node.output:
        if not out:
            continue
        if out not in tensors:
            raise InternalError(f"handler for {node.op_type} did not produce {out!r}")
        t = tensors[out]
        if t.size > MAX_ELEMENTS:
            raise BadInputError(f"{source}: node {name!r} ({node.op_type}) would produce {out!r} of shape "
                                f"{t.shape} ({t.size} elements), more than the {MAX_ELEMENTS} supported")


def _constant_value(node: onnx.NodeProto, source: str) -> np.ndarray:
    attrs = onnx_attrs(node)
    for key, dtype in (("value", None), ("value_float", np.float32), ("value_floats", np.float32),
                       ("value_int", np.int64), ("value_ints", np.int64)):
        if key in attrs:
            return np.asarray(attrs[key], dtype=dtype)
    raise UnsupportedModelError(f"{source}: Constant node {node.name!r} has no supported value attribute "
                                f"(has {sorted(attrs)})")


def _referenced(tensors, ops, inputs, outputs) -> dict[str, Tensor]:
    used = {vi.name for vi in inputs} | set(outputs)
    for op in ops:
        used.update(i for i in op.inputs if i)
        used.update(op.outputs)
    return {k: v for k, v in tensors.items() if k in used}
