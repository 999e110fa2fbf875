"""Network variants as extractors: float32 and ORT-quantized int8 on onnxruntime.

``OrtModel(path)`` runs the original ONNX file with onnxruntime (CPU, one
thread, all graph optimisations: frontend.default_session) and turns each image
into a ``Frame``; ``mode='reference'`` runs a QDQ file as the QDQ reference
instead (optimizations off; frontend.qdq_reference_session). The ort_int8 row
runs onnxruntime's QDQ model as a user's onnxruntime does (default mode), so on
x86 its figures depend on the CPU's integer instructions (docs/quantization.md).
``ort_quantize(path, calib)`` is the reference third row: onnxruntime's
``quantize_static`` with QDQ format, per-channel int8 weights, int8
activations and MinMax calibration over the calibration photos, preprocessed
exactly as the evaluation images are (adapters.prepare_input), after
onnxruntime's recommended ``quant_pre_process`` (shape inference and graph
optimisation, which folds BatchNormalization into convolutions where it can).
"""
from __future__ import annotations

import contextlib
import logging
import tempfile
from pathlib import Path

import numpy as np

from ..errors import BadInputError, UnsupportedModelError
from .adapters import Layout, decode_heatmap, descriptor_map, detect_layout, prepare_input
from .datasets import list_images, read_image
from .keypoints import fixed_point_scores, metadata_threshold_value
from .protocol import Frame


def _session(model: str | Path | bytes, mode: str):
    from ..frontend.ort_sessions import mode_session

    try:
        return mode_session(model, mode)
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises several unrelated types
        where = "the quantized model" if isinstance(model, bytes) else str(model)
        raise BadInputError(f"{where}: onnxruntime cannot load it ({str(exc).splitlines()[0]})") from None


def model_input(session, input_shapes: dict | None = None, source: str = "the model") -> tuple[str, int, tuple[int, int]]:
    """(input name, channels, (H, W)) of a single-image NCHW model; ``source`` names it in errors."""
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise UnsupportedModelError(f"eval needs a model with one image input, this one has "
                                    f"{', '.join(i.name for i in inputs)}")
    inp = inputs[0]
    given = (input_shapes or {}).get(inp.name)
    if given is not None and any(isinstance(d, int) and d != g for d, g in zip(inp.shape, given)):
        raise BadInputError(f"--input-shape {inp.name}={','.join(map(str, given))}: the model fixes "
                            f"{inp.shape}; only its free dimensions can be set")
    shape = tuple(given if given is not None else inp.shape)
    if len(shape) != 4:
        raise UnsupportedModelError(f"{source}: input {inp.name!r} has shape {inp.shape}; eval takes one "
                                    "NCHW image input")
    if not all(isinstance(d, int) and d > 0 for d in shape):
        raise BadInputError(f"{source}: input {inp.name!r} has dynamic dimensions {inp.shape}; give a fixed "
                            f"shape with --input-shape {inp.name}=1,C,H,W")
    if shape[0] != 1:
        raise UnsupportedModelError(f"input {inp.name!r}: batch {shape[0]}, eval runs batch 1")
    return inp.name, int(shape[1]), (int(shape[2]), int(shape[3]))


def metadata_threshold(session, source: str = "the model") -> float | None:
    """The model's trained adaptive threshold (metadata_props 'adaptive_threshold'), if any."""
    return metadata_threshold_value(session.get_modelmeta().custom_metadata_map, source)


class OrtModel:
    """An ONNX model on onnxruntime as an extractor: image -> Frame."""

    def __init__(self, model: str | Path | bytes, input_shapes: dict | None = None,
                 heatmap_output: str | None = None, desc_output: str | None = None,
                 layout: Layout | None = None, mode: str = "default"):
        self.session = _session(model, mode)
        source = "the quantized model" if isinstance(model, bytes) else str(model)
        self.input_name, self.channels, self.size = model_input(self.session, input_shapes, source)
        self.output_names = [o.name for o in self.session.get_outputs()]
        self.metadata_threshold = metadata_threshold(self.session, source)
        self._names = (heatmap_output, desc_output)
        self.layout = layout

    def run(self, x: np.ndarray) -> dict[str, np.ndarray]:
        outs = self.session.run(None, {self.input_name: x})
        return dict(zip(self.output_names, outs))

    def outputs(self, img: np.ndarray) -> dict[str, np.ndarray]:
        outs = self.run(prepare_input(img, self.channels, self.size))
        if self.layout is None:
            self.layout = detect_layout(outs, self.size, *self._names)
        return outs

    def __call__(self, img: np.ndarray) -> Frame:
        outs = self.outputs(img)
        return Frame(fixed_point_scores(decode_heatmap(self.layout, outs)),
                     descriptor_map(self.layout, outs))


@contextlib.contextmanager
def _quiet_root_logger():
    """onnxruntime.quantization logs advice to the root logger; keep it off the user's terminal."""
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.ERROR)
    try:
        yield
    finally:
        root.setLevel(level)


def ort_quantize(model: str | Path, calib: str | Path, input_shapes: dict | None = None) -> bytes:
    """onnxruntime quantize_static (QDQ, per-channel, int8, MinMax) -> the QDQ model's bytes."""
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod, QuantFormat,
                                          QuantType, quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    probe = OrtModel(model, input_shapes)
    files = iter(list_images(calib))

    class Reader(CalibrationDataReader):
        def get_next(self):
            path = next(files, None)
            if path is None:
                return None
            return {probe.input_name: prepare_input(read_image(path), probe.channels, probe.size)}

    reader = Reader()
    with tempfile.TemporaryDirectory(prefix="gideon-ort-int8-") as tmp, _quiet_root_logger():
        pre, out = Path(tmp) / "model_pre.onnx", Path(tmp) / "model_qdq.onnx"
        quant_pre_process(str(model), str(pre))
        quantize_static(str(pre), str(out), reader, quant_format=QuantFormat.QDQ, per_channel=True,
                        activation_type=QuantType.QInt8, weight_type=QuantType.QInt8,
                        calibrate_method=CalibrationMethod.MinMax)
        return out.read_bytes()
