"""A grid of its own for the ops a QDQ file leaves float.

onnxruntime's ``quantize_static`` quantizes only the ops it has QDQ rules for: a SqueezeNet's
last ReduceMean (or GlobalAveragePool) reads the last DequantizeLinear and writes the float
logits, with no QuantizeLinear after it. The C computes in int8 only, so such an op gets an
int8 output grid chosen here, the way ``compile`` calibrates a float model:

- the file's own grids are kept everywhere else;
- on the calibration samples (the built-in photos, or --calib), the quantized part runs on the
  int8 interpreter (the very integers the C computes) and the float-left ops run in float on
  its dequantized values, as onnxruntime runs the file;
- the observer's range of each float-left tensor gives its grid (``choose_activation_quant``:
  asymmetric int8, clamp and pass-through groups as for any calibrated tensor);
- the op then runs in int8 with our kernels; a float graph output is dequantized from that
  grid, as every int8 output is.

An op with no int8 kernel cannot be given a grid: every such node is named at once (exit 4).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UnsupportedModelError
from ..ir import Graph, Op
from .calibrate import calibrate
from .quantize import choose_activation_quant


def _is_float(g: Graph, name: str) -> bool:
    t = g.tensors.get(name) if name else None
    return t is not None and t.data is None and t.quant is None


def float_left_ops(qgraph: Graph) -> list[Op]:
    """The ops of an imported QDQ graph writing a float activation (no QuantizeLinear after them)."""
    return [op for op in qgraph.ops if any(_is_float(qgraph, o) for o in op.outputs)]


def check_float_left(qgraph: Graph, model: str | Path) -> list[Op]:
    """The float-left ops, after refusing (exit 4, every node at once) what no grid can fix:
    an op with no int8 kernel, a float graph input, a quantized op reading a float value."""
    from ..intparams import HANDLERS

    left = float_left_ops(qgraph)
    names = {op.name for op in left}
    problems = [f"{op.name} ({op.kind}): no int8 kernel for {op.kind}" for op in left if op.kind not in HANDLERS]
    problems += [f"input {n!r} is float and no QuantizeLinear reads it" for n in qgraph.inputs if _is_float(qgraph, n)]
    problems += [f"{op.name} ({op.kind}) reads the float tensor {n!r}" for op in qgraph.ops if op.name not in names
                 for n in op.inputs if _is_float(qgraph, n)]
    if problems:
        raise UnsupportedModelError(
            f"{model}: {len(problems)} float op(s)/tensor(s) of the QDQ model (no QuantizeLinear/DequantizeLinear "
            "around them) cannot be given an int8 grid, and `compile` builds integer-only C: "
            + "; ".join(problems) + ". Quantize those ops too, or compile the float model (calibrated here)")
    return left


class _MixedRunner:
    """calibrate()'s runner: the quantized ops on the int8 interpreter, the float-left ops in float."""

    def __init__(self, qgraph: Graph, left: list[Op]):
        from ..intparams import derive_op

        self.g, self.left = qgraph, {op.name for op in left}
        self.params = {op.name: derive_op(qgraph, op) for op in qgraph.ops if op.name not in self.left}

    def __call__(self, _view: Graph, feed, names) -> dict[str, np.ndarray]:
        from ..interp.float import run_float_op
        from ..interp.int8 import dequantize_array, quantize_array, run_op

        g = self.g
        arrays = {n: quantize_array(feed[n], g.tensor(n).quant) for n in g.inputs}
        reals: dict[str, np.ndarray] = {}
        for op in g.ops:
            if op.name not in self.left:
                arrays.update(run_op(g, op, self.params[op.name], arrays))
                continue
            xs = {n: reals[n] if n in reals else dequantize_array(arrays[n], g.tensor(n).quant).astype(np.float64)
                  for n in op.inputs if n and g.tensor(n).data is None}
            ys = run_float_op(g, op, xs)
            clamp = op.attrs.get("clamp")
            reals.update(zip(op.outputs, (np.clip(y, *clamp) if clamp else y for y in ys)))
        return {n: reals[n] if n in reals else feed[n] for n in names}


def grid_float_left(qgraph: Graph, model: str | Path, source: str | Path, observer: str = "minmax",
                    samples: int | None = None) -> tuple[Graph, list[dict]]:
    """(the graph with a grid for every float-left tensor, one report row per float-left op);
    the graph unchanged and [] when the file quantizes every op."""
    left = check_float_left(qgraph, model)
    if not left:
        return qgraph, []
    # calibrate() feeds the float photos to the graph's input: a view with that input float
    view = qgraph.replace(tensors={**qgraph.tensors, **{n: qgraph.tensor(n).replace(dtype="float32")
                                                         for n in qgraph.inputs}})
    cal = calibrate(view, source, observer=observer, samples=samples, quiet=True, runner=_MixedRunner(qgraph, left))
    grids = choose_activation_quant(view, cal.ranges)
    tensors = dict(qgraph.tensors)
    rows = []
    for op in left:
        for o in op.outputs:
            if not _is_float(qgraph, o):
                continue
            q = grids[o]
            tensors[o] = tensors[o].replace(dtype=q.dtype, quant=q)
            rows.append({"op": op.name, "kind": op.kind, "tensor": o, "observed": [float(v) for v in cal.observed[o]],
                         "scale": float(q.scale), "zero_point": int(q.zero_point),
                         "from": f"{cal.samples} calibration samples of {source} ({observer}; the quantized ops "
                                 "on the int8 interpreter, the float-left ops in float)"})
    return qgraph.replace(tensors=tensors).verify(), rows
