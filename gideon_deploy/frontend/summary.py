"""Per-layer summary of a graph: op, output shape, parameters, MACs, ops, activation bytes.

Parameters are the elements of an op's constant inputs, except integer shape
constants and the scales/zero points of QuantizeLinear/DequantizeLinear (whose
quantized constant input, the int8 weight, does count). Activation bytes are the
op's outputs at 4 bytes (float32) and 1 byte (int8) per element. MACs and ops
follow gideon_deploy.macs.
"""
from __future__ import annotations

from ..ir import Graph, Op
from ..macs import op_macs, op_ops


def op_params(graph: Graph, op: Op) -> int:
    names = op.inputs[:1] if op.kind in ("DequantizeLinear", "QuantizeLinear") else op.inputs
    total = 0
    for name in names:
        t = graph.tensors.get(name) if name else None
        if t is not None and t.is_const and t.dtype not in ("int64", "int32", "bool"):
            total += t.size
    return total


def summarize_graph(graph: Graph) -> dict:
    """A JSON-ready dict: ``layers`` (one per op, in order) and ``totals``."""
    layers = []
    for op in graph.ops:
        size = sum(graph.tensors[o].size for o in op.outputs)
        layers.append({
            "name": op.name, "op": op.kind,
            "output_shape": list(graph.tensors[op.outputs[0]].shape) if op.outputs else [],
            "params": op_params(graph, op), "macs": op_macs(graph, op), "ops": op_ops(graph, op),
            "act_bytes_f32": 4 * size, "act_bytes_i8": size,
        })
    inputs = sum(graph.tensors[n].size for n in graph.inputs)
    totals = {key: sum(layer[key] for layer in layers)
              for key in ("params", "macs", "ops", "act_bytes_f32", "act_bytes_i8")}
    totals.update(layers=len(layers), input_elements=inputs,
                  largest_act_bytes_f32=max((l["act_bytes_f32"] for l in layers), default=0),
                  largest_act_bytes_i8=max((l["act_bytes_i8"] for l in layers), default=0))
    return {"model": graph.name, "inputs": {n: list(graph.tensors[n].shape) for n in graph.inputs},
            "outputs": {n: list(graph.tensors[n].shape) for n in graph.outputs},
            "layers": layers, "totals": totals}


def format_summary(summary: dict) -> str:
    """The summary as an aligned text table."""
    head = f"{'#':>4} {'name':<36} {'op':<18} {'output':<18} {'params':>9} {'MACs':>13} {'ops':>11} " \
           f"{'act f32':>11} {'act i8':>10}"
    lines = [f"model {summary['model']}: inputs " +
             ", ".join(f"{k} {'x'.join(map(str, v))}" for k, v in summary["inputs"].items()), head]
    for i, l in enumerate(summary["layers"]):
        name = l["name"] if len(l["name"]) <= 36 else "..." + l["name"][-33:]
        lines.append(f"{i:>4} {name:<36} {l['op']:<18} {'x'.join(map(str, l['output_shape'])):<18} "
                     f"{l['params']:>9,} {l['macs']:>13,} {l['ops']:>11,} {l['act_bytes_f32']:>11,} "
                     f"{l['act_bytes_i8']:>10,}")
    t = summary["totals"]
    lines.append(f"{'':>4} {'total (' + str(t['layers']) + ' layers)':<36} {'':<18} {'':<18} {t['params']:>9,} "
                 f"{t['macs']:>13,} {t['ops']:>11,} {t['act_bytes_f32']:>11,} {t['act_bytes_i8']:>10,}")
    lines.append(f"MACs {t['macs'] / 1e9:.4f} G, params {t['params']:,}, largest activation "
                 f"{t['largest_act_bytes_f32']:,} B float32 / {t['largest_act_bytes_i8']:,} B int8")
    return "\n".join(lines) + "\n"
