"""Load a model for planning: float ONNX is folded and quantized, QDQ ONNX imported.

- QDQ ONNX (QuantizeLinear/DequantizeLinear nodes, like the ST model zoo's):
  ``quant.import_qdq`` gives the int8 graph as the file quantized it.
- float ONNX: ``quant.prefold.fold_for_int8`` (``passes.fold_model`` keeping
  consumer-side BatchNorms as Affine, as ``gideon-deploy quantize`` does) then
  ``quant.quantize_model`` with the documented default calibration
  (``quant.default_calibration_source()``: the real photos of
  ../shared/images/calib, min/max observer; ``samples`` of them, 8 by default,
  see docs/quantization.md).

The planner needs only shapes and dtypes; the integer params (``derive_params``)
are derived lazily, for the tiled executor.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from ..ir import Graph


def is_qdq(graph: Graph) -> bool:
    return any(op.kind in ("QuantizeLinear", "DequantizeLinear") for op in graph.ops)


def load_quantized(path: str | Path, input_shapes: Mapping[str, tuple[int, ...]] | None = None,
                   calibration: str | Path | None = None, samples: int | None = 8) -> tuple[Graph, str]:
    """The int8 graph of the model at ``path`` and how it was obtained ("qdq" or "quantized")."""
    from ..frontend import load_model

    graph = load_model(str(path), input_shapes=input_shapes or None)
    from .. import quant
    from ..quant.prefold import fold_for_int8

    if is_qdq(graph):
        return quant.import_qdq(graph), "qdq"
    folded = fold_for_int8(graph)
    # quantize_model's steps without its report (the planner needs only the int8 graph)
    source = calibration or quant.default_calibration_source()
    cal = quant.calibrate(folded, source, samples=samples, quiet=True)
    return quant.quantize_graph(folded, cal.ranges), "quantized"
