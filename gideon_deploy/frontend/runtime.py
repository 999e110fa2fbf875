"""Run a float IR graph with onnxruntime (on its export_onnx form): the float oracle.

Sessions are cached per (graph object, requested outputs); the CPU provider with
one thread, sequential execution and only basic graph optimisations keeps results
deterministic and keeps QuantizeLinear/DequantizeLinear as written (simulated in float).
"""
from __future__ import annotations

import weakref
from typing import Mapping, Sequence

import numpy as np
import onnxruntime as ort

from ..errors import BadInputError
from ..ir import Graph
from .onnx_export import export_onnx

_SESSIONS: "weakref.WeakKeyDictionary[Graph, dict[tuple[str, ...], ort.InferenceSession]]" = \
    weakref.WeakKeyDictionary()


def _session(graph: Graph, outputs: tuple[str, ...]) -> ort.InferenceSession:
    per_graph = _SESSIONS.setdefault(graph, {})
    if outputs not in per_graph:
        model = export_onnx(graph, extra_outputs=outputs)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.log_severity_level = 3
        # basic level: constant folding only; the extended level fuses QDQ into integer kernels,
        # which would change the numbers of a QDQ graph
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_BASIC
        per_graph[outputs] = ort.InferenceSession(model.SerializeToString(), opts,
                                                  providers=["CPUExecutionProvider"])
    return per_graph[outputs]


def _check_inputs(graph: Graph, inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    feeds = {}
    for name in graph.inputs:
        if name not in inputs:
            raise BadInputError(f"run_float: missing input {name!r} (graph inputs: {list(graph.inputs)})")
        t = graph.tensors[name]
        value = np.asarray(inputs[name])
        if tuple(value.shape) != t.shape:
            raise BadInputError(f"run_float: input {name!r} has shape {value.shape}, the graph expects {t.shape}")
        feeds[name] = value.astype(t.dtype, copy=False)
    return feeds


def run_float(graph: Graph, inputs: Mapping[str, np.ndarray],
              outputs: Sequence[str] | None = None) -> dict[str, np.ndarray]:
    """Run ``graph`` on ``inputs``; return the requested tensors (default: the graph outputs)."""
    wanted = tuple(graph.outputs if outputs is None else outputs)
    for name in wanted:
        if name not in graph.tensors:
            raise BadInputError(f"run_float: {name!r} is not a tensor of graph {graph.name!r}")
    feeds = _check_inputs(graph, inputs)
    computed = tuple(n for n in wanted if not graph.tensors[n].is_const and n not in graph.inputs)
    result = {}
    if computed:
        values = _session(graph, computed).run(list(computed), feeds)
        result.update(zip(computed, values))
    for name in wanted:
        if name not in result:
            result[name] = graph.tensors[name].data if graph.tensors[name].is_const else feeds[name]
    return {name: result[name] for name in wanted}
