"""Load a model for planning: float ONNX is folded and quantized, QDQ ONNX imported.

- QDQ ONNX (QuantizeLinear/DequantizeLinear nodes, like the ST model zoo's):
  ``quant.import_qdq`` gives the int8 graph as the file quantized it.
- float ONNX: ``passes.fold_model`` then ``quant.quantize_model`` with the
  documented default calibration (``quant.default_calibration_source()``: the
  real photos of ../shared/images/calib, see docs/quantization.md). Before that
  API lands, the same steps through ``quant.calibrate`` + ``quant.quantize_graph``
  with min/max ranges over ../shared/images/calib.

The planner needs only shapes and dtypes; the integer params (``derive_params``)
are derived lazily, for the tiled executor.
"""
from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, Mapping

from ..errors import BadInputError
from ..ir import Graph
from ..paths import shared_dir


def is_qdq(graph: Graph) -> bool:
    return any(op.kind in ("QuantizeLinear", "DequantizeLinear") for op in graph.ops)


def load_quantized(path: str | Path, input_shapes: Mapping[str, tuple[int, ...]] | None = None,
                   calibration: str | Path | None = None, samples: int | None = 8) -> tuple[Graph, str]:
    """The int8 graph of the model at ``path`` and how it was obtained ("qdq" or "quantized")."""
    from ..frontend import load_model

    graph = load_model(str(path), input_shapes=input_shapes or None)
    quant = importlib.import_module("gideon_deploy.quant")
    if is_qdq(graph):
        import_qdq = getattr(quant, "import_qdq", None)
        if import_qdq is None:
            from ..quant.qdq import import_qdq
        return import_qdq(graph), "qdq"
    from ..passes import fold_model

    folded = fold_model(graph)
    if hasattr(quant, "quantize_model"):
        source = calibration or quant.default_calibration_source()
        qgraph, *_ = quant.quantize_model(folded, source, samples=samples)
        return qgraph, "quantized"
    from ..quant.calibrate import calibrate
    from ..quant.quantize import quantize_graph

    source = calibration or shared_dir() / "images" / "calib"
    if not Path(source).exists():
        raise BadInputError(f"calibration data {source} does not exist: pass --calibration DIR")
    cal = calibrate(folded, source, samples=samples, quiet=True)
    return quantize_graph(folded, _ranges(cal)), "quantized"


def _ranges(cal: Any) -> Mapping[str, tuple[float, float]]:
    for attr in ("ranges", "range_map"):
        if hasattr(cal, attr):
            value = getattr(cal, attr)
            return value() if callable(value) else value
    raise BadInputError("calibration result has no ranges (quant API changed?)")
