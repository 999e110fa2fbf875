"""Graph surgery shared by the passes: the fixed-point driver and safe splicing.

Every helper returns a new Graph; none edits one in place. The two renaming
rules keep the contract of ARCHITECTURE.md: when an op disappears, the tensor
that survives carries the name of the *last* op of the chain, so graph outputs
and activations keep their ONNX names.
"""
from __future__ import annotations

from typing import Callable, Iterable

import numpy as np

from ..errors import InternalError
from ..ir import Graph, Op, Tensor, unique_name

Rule = Callable[[Graph, Op], "Graph | None"]


def rewrite(graph: Graph, rule: Rule, max_iter: int = 10_000) -> Graph:
    """Apply ``rule(graph, op)`` until no op matches; each match returns a new Graph.

    A rule returns None when it does not apply to ``op``. After every change the
    sweep restarts on the new graph. Raise InternalError after ``max_iter``
    changes: a rule that keeps matching its own output is a bug.
    """
    for _ in range(max_iter):
        for op in graph.ops:
            changed = rule(graph, op)
            if changed is not None:
                graph = changed
                break
        else:
            return graph
    name = getattr(rule, "__name__", repr(rule))
    raise InternalError(f"rewrite rule {name} did not converge in {max_iter} changes on {graph.name!r}")


def single_consumer(graph: Graph, name: str) -> Op | None:
    """The only op reading ``name``, or None when zero or several read it or it is a graph output."""
    if name in graph.outputs:
        return None
    readers = graph.consumers(name)
    if len(readers) != 1 or readers[0].inputs.count(name) != 1:
        return None
    return readers[0]


def substitute(graph: Graph, old: str, new: str) -> Graph:
    """Make every reader of ``old`` (ops and graph outputs) read ``new`` instead."""
    ops = [op.replace(inputs=tuple(new if n == old else n for n in op.inputs)) if old in op.inputs else op
           for op in graph.ops]
    outputs = tuple(new if n == old else n for n in graph.outputs)
    return graph.replace(ops=ops, outputs=outputs)


def rename(graph: Graph, old: str, new: str) -> Graph:
    """Rename the tensor ``old`` (an op output) to ``new``, which must be unused by any op."""
    tensors = dict(graph.tensors)
    tensors[new] = tensors.pop(old).replace(name=new)
    ops = [op.replace(inputs=tuple(new if n == old else n for n in op.inputs),
                      outputs=tuple(new if n == old else n for n in op.outputs)) for op in graph.ops]
    outputs = tuple(new if n == old else n for n in graph.outputs)
    return graph.replace(tensors=tensors, ops=ops, outputs=outputs)


def drop_ops(graph: Graph, names: Iterable[str]) -> Graph:
    names = set(names)
    return graph.replace(ops=[op for op in graph.ops if op.name not in names])


def bypass(graph: Graph, op: Op, src: str) -> Graph | None:
    """Remove ``op`` whose single output equals tensor ``src``; None when that is impossible.

    Readers of the output read ``src``. When the output is a graph output, ``src``
    is renamed to it instead (so the output keeps its name); that needs ``src``
    to be produced by an op and to be no graph output itself.
    """
    (out,) = op.outputs
    if out not in graph.outputs:
        return drop_ops(substitute(graph, out, src), [op.name])
    src_t, out_t = graph.tensor(src), graph.tensor(out)
    if (src in graph.inputs or src in graph.outputs or src_t.is_const
            or src_t.shape != out_t.shape or src_t.dtype != out_t.dtype):
        return None
    graph = drop_ops(graph, [op.name])
    tensors = dict(graph.tensors)
    del tensors[out]
    return rename(graph.replace(tensors=tensors), src, out)


def replace_chain(graph: Graph, chain: list[Op], new_ops: list[Op], new_tensors: Iterable[Tensor] = ()) -> Graph:
    """Replace the ops of ``chain`` by ``new_ops``, placed where the last op of the chain was.

    The new ops may read anything defined before the chain's last op and must
    write only names the chain wrote (readers after the chain stay valid).
    """
    gone = {op.name for op in chain}
    last = max(i for i, op in enumerate(graph.ops) if op.name in gone)
    ops: list[Op] = []
    for i, op in enumerate(graph.ops):
        if op.name not in gone:
            ops.append(op)
        if i == last:
            ops.extend(new_ops)
    return graph.with_tensors(new_tensors).replace(ops=ops)


def add_const(graph: Graph, base: str, value: np.ndarray) -> tuple[Graph, str]:
    """Add a constant tensor named after ``base`` (made unique); return the graph and its name."""
    name = unique_name(graph.tensors, base)
    value = np.ascontiguousarray(value)
    return graph.with_tensors([Tensor(name, tuple(value.shape), str(value.dtype), data=value)]), name


def unique_op_name(graph: Graph, base: str) -> str:
    return unique_name({op.name for op in graph.ops}, base)
