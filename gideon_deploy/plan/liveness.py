"""Steps, buffers and lifetimes over an execution order.

A *step* runs one op or one tiled segment. A *buffer* is the storage of one
activation tensor, shared by the no-copy views of it (Reshape, Flatten,
Squeeze, Unsqueeze, Identity that leave every stored byte in place: the C
stores 4-D tensors NHWC, see layout.py). A buffer is allocated
at the step that writes its root tensor and freed after the last step that
reads any tensor sharing it; graph inputs are live from step 0 and graph
outputs until the last step. Rolling line buffers of tiled segments
(``Step.scratch``) live during their own step only.

For an order s_0..s_{n-1} the memory during step k is the sum of the sizes of
the buffers whose lifetime [start, end] contains k; its maximum over k is the
*lower bound* of any placement of that schedule (every placement must hold all
live buffers at once, so it needs at least that many bytes).
"""
from __future__ import annotations

from typing import Iterable, Mapping, Sequence

import numpy as np

from ..ir import Graph
from ..layout import same_storage
from .types import Lifetime, Step

VIEW_OPS = ("Reshape", "Flatten", "Squeeze", "Unsqueeze", "Identity")


def find_views(graph: Graph) -> dict[str, str]:
    """Map every activation tensor to the root tensor whose buffer it shares.

    A view keeps its input's bytes and grid; a Reshape or Identity that
    requantizes (another scale or zero point) writes new values, so it is no
    view (inplace.find_inplace_elementwise may still put it over a dying input).
    """
    root: dict[str, str] = {t.name: t.name for t in graph.activations()}
    for op in graph.ops:
        if op.kind in VIEW_OPS and op.inputs and op.inputs[0] in root and len(op.outputs) == 1:
            src, dst = graph.tensors[op.inputs[0]], graph.tensors[op.outputs[0]]
            if (src.nbytes == dst.nbytes and src.dtype == dst.dtype and same_storage(src.shape, dst.shape)
                    and same_grid(src.quant, dst.quant)):
                root[op.outputs[0]] = root[op.inputs[0]]
    return root


def same_grid(a, b) -> bool:
    """Two tensors' quantizations give the same integers the same meaning (or neither is quantized)."""
    if a is None or b is None:
        return a is None and b is None
    return (a.dtype == b.dtype and a.axis == b.axis and np.array_equal(np.asarray(a.scale), np.asarray(b.scale))
            and np.array_equal(np.asarray(a.zero_point), np.asarray(b.zero_point)))


def op_steps(graph: Graph) -> list[Step]:
    """One step per op, in the graph's own order, reading and writing activation tensors."""
    steps = []
    for op in graph.ops:
        reads = tuple(dict.fromkeys(n for n in op.inputs if n and not graph.tensors[n].is_const))
        steps.append(Step(name=op.name, ops=(op.name,), reads=reads, writes=tuple(op.outputs)))
    return steps


def compute_lifetimes(steps: Sequence[Step], root: Mapping[str, str], graph_inputs: Iterable[str],
                      graph_outputs: Iterable[str], share_io: bool = True) -> dict[str, Lifetime]:
    """Lifetime of every buffer (named by its root tensor) and of every scratch buffer.

    ``share_io`` False: the graph's inputs and outputs are live from the first step to the
    last, so no other tensor ever uses their bytes (the application may fill the next
    input, or read the last output, while a run goes on)."""
    last = len(steps) - 1
    graph_inputs, graph_outputs = list(graph_inputs), list(graph_outputs)
    start: dict[str, int] = {root[n]: 0 for n in graph_inputs}
    end: dict[str, int] = dict(start)
    for k, step in enumerate(steps):
        for t in step.writes:
            b = root[t]
            start.setdefault(b, k)
            end[b] = max(end.get(b, k), k)
        for t in step.reads:
            end[root[t]] = max(end.get(root[t], 0), k)
        for b in step.scratch:
            start[b], end[b] = k, k
    for t in graph_outputs:
        if t in root:
            end[root[t]] = last
    if not share_io:
        for t in graph_inputs + graph_outputs:
            if t in root and root[t] in start:
                start[root[t]], end[root[t]] = 0, last
    return {b: Lifetime(start[b], end[b]) for b in start}


def live_bytes(lifetimes: Mapping[str, Lifetime], sizes: Mapping[str, int], n_steps: int) -> list[int]:
    """Bytes live during each step (difference array over the lifetimes)."""
    delta = [0] * (n_steps + 1)
    for b, life in lifetimes.items():
        delta[life.start] += sizes[b]
        delta[life.end + 1] -= sizes[b]
    out, running = [], 0
    for k in range(n_steps):
        running += delta[k]
        out.append(running)
    return out


def peak_bytes(lifetimes: Mapping[str, Lifetime], sizes: Mapping[str, int], n_steps: int) -> int:
    return max(live_bytes(lifetimes, sizes, n_steps), default=0)
