"""The int8 row: our quantizer and our int8 interpreter as an extractor.

``Int8Model(qgraph, params, float_model)`` quantizes the prepared float input
with the graph input's quantization (``quantize_array``), runs ``run_int8`` and
reads the outputs in their integer form:

- a full-resolution heatmap quantized per tensor becomes score levels directly
  (``keypoints.quantized_scores``: no float on the detector path); a
  SuperPoint cell output is dequantized, softmaxed and turned into Q16 levels;
- a per-tensor quantized descriptor map becomes ``q - zero_point`` (int32) and
  is sampled with the integer bilinear rule (the scale cancels in the
  renormalisation); a per-channel one is dequantized.

``load_int8(model, source)``: ``source`` is a QDQ ONNX file (imported with
``import_qdq``, integer params from ``derive_params``) or a folder of
calibration images: the model is folded as the compile pipeline folds it
(``quant.prefold.fold_for_int8``: ``passes.fold_model`` keeping a BatchNorm that
follows a ReLU as an Affine) and quantized with ``quant.quantize_model`` and its
defaults (the observer the model names, else min/max; every calibration image), or, where that entry
point is absent, ``quant.calibrate`` + ``quantize_graph`` + ``derive_params``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BadInputError, InternalError, UnsupportedModelError
from .adapters import Layout, cells_to_heatmap, detect_layout, prepare_input
from .keypoints import fixed_point_scores, quantized_scores
from .protocol import Frame


def _per_tensor(quant) -> bool:
    return quant is not None and np.asarray(quant.scale).size == 1


class Int8Model:
    """A quantized graph on the int8 interpreter as an extractor: image -> Frame."""

    def __init__(self, qgraph, params: dict[str, Any], channels: int, size: tuple[int, int],
                 layout: Layout):
        if len(qgraph.inputs) != 1:
            raise UnsupportedModelError(f"quantized graph {qgraph.name!r} has inputs "
                                        f"{', '.join(qgraph.inputs)}; eval needs one image input")
        self.qgraph, self.params = qgraph, params
        self.channels, self.size = channels, size
        self.input_name = qgraph.inputs[0]
        missing = [n for n in (layout.heatmap, layout.descriptors) if n not in qgraph.outputs]
        self.layout = layout if not missing else None
        self._float_layout = layout

    def outputs(self, img: np.ndarray) -> dict[str, np.ndarray]:
        """The graph outputs as produced (integers) for one image."""
        from ..interp.int8 import quantize_array, run_int8

        x = prepare_input(img, self.channels, self.size)
        quant = self.qgraph.tensors[self.input_name].quant
        xq = quantize_array(x, quant) if quant is not None else x
        outs = run_int8(self.qgraph, self.params, {self.input_name: xq})
        for name, arr in outs.items():
            want = self.qgraph.tensors[name].shape
            if tuple(np.shape(arr)) != tuple(want):
                raise InternalError(f"int8 interpreter output {name!r} has shape {np.shape(arr)}, "
                                    f"the graph declares {want}")
        return outs

    def dequantized(self, outs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        from ..interp.int8 import dequantize_array

        res = {}
        for name, arr in outs.items():
            quant = self.qgraph.tensors[name].quant
            res[name] = dequantize_array(arr, quant) if quant is not None else np.asarray(arr, np.float32)
        return res

    def __call__(self, img: np.ndarray) -> Frame:
        outs = self.outputs(img)
        if self.layout is None:
            f = self._float_layout
            self.layout = detect_layout(self.dequantized(outs), self.size)
            self.layout = Layout(self.layout.heatmap, self.layout.heatmap_kind, self.layout.descriptors,
                                 self.layout.cell, f.softmax)
        return Frame(self._scores(outs), self._descriptors(outs))

    def _scores(self, outs: dict[str, np.ndarray]):
        name = self.layout.heatmap
        quant = self.qgraph.tensors[name].quant
        arr = np.asarray(outs[name])
        if self.layout.heatmap_kind == "dense" and _per_tensor(quant) and arr.dtype in (np.int8, np.uint8):
            return quantized_scores(arr.reshape(self.size), float(np.asarray(quant.scale).ravel()[0]),
                                    int(np.asarray(quant.zero_point).ravel()[0]))
        deq = self.dequantized({name: arr})[name]
        if self.layout.heatmap_kind == "cells":
            return fixed_point_scores(cells_to_heatmap(deq.reshape(deq.shape[-3:]), self.layout.softmax))
        return fixed_point_scores(deq.reshape(self.size))

    def _descriptors(self, outs: dict[str, np.ndarray]) -> np.ndarray:
        name = self.layout.descriptors
        quant = self.qgraph.tensors[name].quant
        arr = np.asarray(outs[name])
        arr = arr.reshape(arr.shape[-3:])
        if _per_tensor(quant) and np.issubdtype(arr.dtype, np.integer):
            return arr.astype(np.int32) - int(np.asarray(quant.zero_point).ravel()[0])
        return self.dequantized({name: arr})[name].reshape(arr.shape)


def load_int8(model: str | Path, source: str | Path, input_shapes: dict | None = None,
              samples: int | None = None):
    """(qgraph, params): from a QDQ ONNX file, or by folding and quantizing ``model`` on a folder."""
    from ..frontend import load_model
    from ..intparams import derive_params

    source = Path(source)
    if source.is_file() and source.suffix.lower() == ".onnx":
        from ..quant.qdq import import_qdq

        qgraph = import_qdq(load_model(str(source), input_shapes=input_shapes or None))
        return qgraph, derive_params(qgraph)
    if not source.is_dir():
        raise BadInputError(f"--int8 {source}: expected a QDQ .onnx file or a folder of calibration images")
    from ..quant import quantize_model
    from ..quant.prefold import fold_for_int8

    folded = fold_for_int8(load_model(str(model), input_shapes=input_shapes or None))
    qgraph, params, _report = quantize_model(folded, str(source), samples=samples, quiet=True, with_qdq=False)
    return qgraph, params

