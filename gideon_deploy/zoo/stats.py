"""Size figures of a zoo model, measured on the module and on its exported ONNX.

- ``params``: every learnable parameter of the torch module (conv weights and
  biases, affine gamma/beta, BatchNorm weight/bias; not BN running statistics).
- ``int8_weight_bytes``: what the deployed int8 network stores once norm layers
  are folded into the convolutions: sum over convs of
  Cout * Cin/groups * kh * kw bytes (int8 weights) + 4 * Cout bytes (an int32
  bias per output channel; every conv has one after folding).
  KB in reports = 1024 bytes.
- ``macs``: sum over convs of Hout * Wout * Cout * Cin/groups * kh * kw, measured
  with forward hooks on a 1x1xHxW input. Norm layers fold away; activations,
  pooling, softmax and normalisation are not multiply-accumulates and are not
  counted.
- ``largest_activation``: the largest non-constant tensor of the exported ONNX
  graph (input, outputs and every intermediate value, shapes from ONNX shape
  inference) in elements = int8 bytes.
- ``peak_live_bytes``: the most int8 bytes alive at once when the ONNX nodes
  run in file order, each tensor alive from its producer to its last consumer
  (graph outputs to the end), nothing computed in place. A rough upper figure;
  the planner's order and tiling give the real peak.
"""
from __future__ import annotations

import math

import onnx


def conv_figures(model, height: int, width: int) -> dict:
    """params, int8 weight bytes and MACs of a torch module at 1x1xHxW (torch)."""
    import torch
    from torch import nn

    convs = [m for m in model.modules() if isinstance(m, nn.Conv2d)]
    macs = []

    def hook(mod, args, out):
        k = mod.kernel_size[0] * mod.kernel_size[1] * (mod.in_channels // mod.groups)
        macs.append(out[0].numel() * k)

    hooks = [c.register_forward_hook(hook) for c in convs]
    was_training = model.training
    try:
        model.eval()
        with torch.no_grad():
            model(torch.zeros(1, 1, height, width))
    finally:
        for h in hooks:
            h.remove()
        model.train(was_training)
    int8 = sum(c.weight.numel() for c in convs) + 4 * sum(c.out_channels for c in convs)
    return {
        "params": sum(p.numel() for p in model.parameters()),
        "conv_layers": len(convs),
        "int8_weight_bytes": int8,
        "macs": sum(macs),
    }


def activation_figures(proto: onnx.ModelProto) -> dict:
    """The largest non-constant tensor of an ONNX graph with fixed shapes."""
    inferred = onnx.shape_inference.infer_shapes(proto, strict_mode=True)
    consts = {i.name for i in inferred.graph.initializer}
    consts |= {o for n in inferred.graph.node if n.op_type == "Constant" for o in n.output}
    best_name, best_size = "", 0
    graph = inferred.graph
    for vi in list(graph.input) + list(graph.value_info) + list(graph.output):
        if vi.name in consts or not vi.type.tensor_type.HasField("shape"):
            continue
        dims = [d.dim_value for d in vi.type.tensor_type.shape.dim]
        if not dims or any(d <= 0 for d in dims):
            continue
        size = math.prod(dims)
        if vi.type.tensor_type.elem_type in (onnx.TensorProto.INT64, onnx.TensorProto.INT32):
            continue  # shape arithmetic, not a feature map
        if size > best_size:
            best_name, best_size = vi.name, size
    return {"largest_activation": best_name, "largest_activation_bytes": best_size,
            "peak_live_bytes": _peak_live(graph, sizes_by_name(graph, consts))}


def sizes_by_name(graph: onnx.GraphProto, consts: set[str]) -> dict[str, int]:
    sizes = {}
    for vi in list(graph.input) + list(graph.value_info) + list(graph.output):
        tt = vi.type.tensor_type
        if vi.name in consts or tt.elem_type in (onnx.TensorProto.INT64, onnx.TensorProto.INT32):
            continue
        dims = [d.dim_value for d in tt.shape.dim]
        if dims and all(d > 0 for d in dims):
            sizes[vi.name] = math.prod(dims)
    return sizes


def _peak_live(graph: onnx.GraphProto, sizes: dict[str, int]) -> int:
    last_use = {}
    for i, node in enumerate(graph.node):
        for name in node.input:
            last_use[name] = i
    for out in graph.output:
        last_use[out.name] = len(graph.node)
    live = {i.name for i in graph.input if i.name in sizes}
    peak = sum(sizes[n] for n in live)
    for i, node in enumerate(graph.node):
        live |= {o for o in node.output if o in sizes}
        peak = max(peak, sum(sizes[n] for n in live))
        live = {n for n in live if last_use.get(n, -1) > i}
    return peak


def format_figures(fig: dict) -> str:
    return (f"params {fig['params']:,}, int8 weights {fig['int8_weight_bytes'] / 1024:.2f} KB "
            f"({fig['int8_weight_bytes']:,} B), MACs {fig['macs'] / 1e6:.1f} M, largest activation "
            f"{fig['largest_activation_bytes'] / 1024:.1f} KB int8 ({fig['largest_activation']}), "
            f"peak live {fig['peak_live_bytes'] / 1024:.1f} KB int8 in ONNX order")
