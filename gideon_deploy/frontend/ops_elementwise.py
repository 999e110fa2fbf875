"""Handlers for element-wise ops: arithmetic with broadcasting and activations.

Canonical attributes: LeakyRelu alpha (0.01); HardSigmoid alpha (0.2), beta (0.5);
Clip min/max as float attrs (-inf/inf when absent; opset >= 11 inputs must be
constant); Elu alpha (1.0). Binary ops keep both inputs (either may be constant).
"""
from __future__ import annotations

import math

from .context import NodeCtx, Unsupported, broadcast_shapes

BINARY = ("Add", "Sub", "Mul", "Div", "Pow")
VARIADIC = ("Min", "Max", "Sum", "Mean")
UNARY = ("Relu", "Sigmoid", "Tanh", "Sqrt", "HardSwish", "Exp", "Abs", "Neg", "Reciprocal",
         "Softplus", "Erf", "Floor", "Ceil", "Log")
COMPARE = ("Equal", "Less", "Greater", "LessOrEqual", "GreaterOrEqual")


def binary(ctx: NodeCtx) -> None:
    if len(ctx.inputs) != 2:
        raise Unsupported(f"expected 2 inputs, got {len(ctx.inputs)}")
    kind = ctx.node.op_type
    if kind != "Pow" and ctx.dtype(0) != ctx.dtype(1):
        raise Unsupported(f"operand types differ: {ctx.dtype(0)} and {ctx.dtype(1)}")
    ctx.emit(kind, ctx.inputs, {}, [broadcast_shapes(ctx.shape(0), ctx.shape(1))])


def variadic(ctx: NodeCtx) -> None:
    if not ctx.inputs:
        raise Unsupported("no inputs")
    shapes = [ctx.shape(i) for i in range(len(ctx.inputs))]
    ctx.emit(ctx.node.op_type, ctx.inputs, {}, [broadcast_shapes(*shapes)])


def unary(ctx: NodeCtx) -> None:
    ctx.emit(ctx.node.op_type, ctx.inputs[:1], {}, [ctx.shape(0)])


def compare(ctx: NodeCtx) -> None:
    """Comparisons only occur in shape arithmetic: constants only (folded at import)."""
    _require_all_const(ctx)
    ctx.emit(ctx.node.op_type, ctx.inputs, {}, [broadcast_shapes(ctx.shape(0), ctx.shape(1))], ["bool"])


def logical_not(ctx: NodeCtx) -> None:
    _require_all_const(ctx)
    ctx.emit("Not", ctx.inputs, {}, [ctx.shape(0)], ["bool"])


def where(ctx: NodeCtx) -> None:
    _require_all_const(ctx)
    shape = broadcast_shapes(ctx.shape(0), ctx.shape(1), ctx.shape(2))
    ctx.emit("Where", ctx.inputs, {}, [shape], [ctx.dtype(1)])


def _require_all_const(ctx: NodeCtx) -> None:
    for i in range(len(ctx.inputs)):
        ctx.require_const(i, f"{ctx.node.op_type} operand (only constant shape arithmetic is supported)")


def leaky_relu(ctx: NodeCtx) -> None:
    ctx.emit("LeakyRelu", ctx.inputs, dict(alpha=float(ctx.attr("alpha", 0.01))), [ctx.shape(0)])


def elu(ctx: NodeCtx) -> None:
    ctx.emit("Elu", ctx.inputs, dict(alpha=float(ctx.attr("alpha", 1.0))), [ctx.shape(0)])


def hard_sigmoid(ctx: NodeCtx) -> None:
    attrs = dict(alpha=float(ctx.attr("alpha", 0.2)), beta=float(ctx.attr("beta", 0.5)))
    ctx.emit("HardSigmoid", ctx.inputs, attrs, [ctx.shape(0)])


def prelu(ctx: NodeCtx) -> None:
    ctx.require_static(1, "the slope")
    x, slope = ctx.shape(0), ctx.shape(1)
    if broadcast_shapes(x, slope) != tuple(x):
        raise Unsupported(f"slope shape {slope} does not broadcast to the input {x}")
    ctx.emit("PRelu", ctx.inputs, {}, [x])


def clip(ctx: NodeCtx) -> None:
    if ctx.opset < 11:
        lo, hi = ctx.attr("min", -math.inf), ctx.attr("max", math.inf)
    else:
        lo = float(ctx.require_const(1, "min").reshape(())) if ctx.has(1) else -math.inf
        hi = float(ctx.require_const(2, "max").reshape(())) if ctx.has(2) else math.inf
    ctx.emit("Clip", ctx.inputs[:1], dict(min=float(lo), max=float(hi)), [ctx.shape(0)])


HANDLERS = {
    **{k: binary for k in BINARY}, **{k: variadic for k in VARIADIC}, **{k: unary for k in UNARY},
    **{k: compare for k in COMPARE}, "Not": logical_not, "Where": where,
    "LeakyRelu": leaky_relu, "Elu": elu, "HardSigmoid": hard_sigmoid, "PRelu": prelu, "Clip": clip,
}
