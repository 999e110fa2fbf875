"""ONNX front end: load ONNX into the float IR, export it back, and run it with onnxruntime.

Public API:

- ``load_model(path, input_shapes=None) -> Graph``
- ``load_proto(model, input_shapes=None, source="<model>") -> Graph``
- ``export_onnx(graph, extra_outputs=()) -> onnx.ModelProto``
- ``run_float(graph, inputs, outputs=None) -> dict[str, np.ndarray]``
- ``SUPPORTED_OPS``: the ONNX op types the importer handles.

See docs/frontend.md for the canonical attributes and the errors.
"""
from __future__ import annotations

from .onnx_export import EXPORT_OPSET, export_onnx
from .onnx_import import SUPPORTED_OPS, load_model, load_proto, read_model
from .runtime import run_float

__all__ = ["EXPORT_OPSET", "SUPPORTED_OPS", "export_onnx", "load_model", "load_proto", "read_model", "run_float"]
