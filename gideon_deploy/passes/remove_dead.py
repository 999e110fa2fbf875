"""remove_dead: drop ops whose outputs reach no graph output, and tensors nobody uses.

An op is live when one of its outputs is a graph output or is read by a live
op (a backward sweep over the topological order). Kept tensors: graph inputs
(even unused: they are the model's interface), graph outputs, and every input
and output of a live op.
"""
from __future__ import annotations

from ..ir import Graph


def remove_dead(graph: Graph) -> Graph:
    needed = set(graph.outputs)
    live = []
    for op in reversed(graph.ops):
        if needed.intersection(op.outputs):
            live.append(op)
            needed.update(n for n in op.inputs if n)
    live.reverse()
    keep = set(graph.inputs) | set(graph.outputs)
    for op in live:
        keep.update(n for n in op.inputs + op.outputs if n)
    tensors = {name: t for name, t in graph.tensors.items() if name in keep}
    return graph.replace(ops=live, tensors=tensors)
