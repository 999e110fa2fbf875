"""The library entry of the quantization stage: folded float graph -> int8 graph, params, report.

``quantize_model(graph, calib_source)`` calibrates (quant/calibrate.py),
chooses the qparams (quant/quantize.py), derives the integer op parameters
(intparams.derive_params), exports the QDQ model (quant/qdq.py) and builds the
quantization report (quant/report.py) on the first ``report_samples``
calibration inputs. The graph must already be folded: ``quant.prefold.fold_for_int8``
(better for int8) or ``passes.fold_model``; a conv read only through channel
slices is split first (``split_channel_slices``, exact in float).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import BadInputError
from ..fileio import check_output_path, write_atomically
from ..ir import Graph
from ..paths import calibration_dir
from .calibrate import calibrate
from .data import Preprocess
from .quantize import quantize_graph


def default_calibration_source() -> Path:
    """The built-in calibration set: 34 real photos shipped in the package (paths.calibration_dir)."""
    path = calibration_dir()
    if not any(path.glob("*.png")):
        raise BadInputError(f"the bundled calibration photos are missing from {path} (a broken install?): "
                            "reinstall gideon-deploy, or pass --calib DIR")
    return path


def quantize_model(graph: Graph, calib_source: str | Path | None = None, observer: str = "model",
                   samples: int | None = None, quiet: bool = False, report_samples: int = 2,
                   preprocess: Preprocess | None = None, fixed_nonlinear: bool = False,
                   sqnr_threshold_db: float = 20.0, with_qdq: bool = True) -> tuple[Graph, dict[str, Any], dict[str, Any]]:
    """(qgraph, params, report) for a folded float graph; see the module docstring."""
    from ..intparams import derive_params
    from .qdq import export_qdq
    from .report import build_report

    from .prefold import split_channel_slices

    graph = split_channel_slices(graph)  # exact; a no-op after fold_for_int8
    source = default_calibration_source() if calib_source is None else Path(calib_source)
    cal = calibrate(graph, source, observer=observer, samples=samples, preprocess=preprocess, quiet=quiet,
                    keep_inputs=report_samples)
    qgraph = quantize_graph(graph, cal.ranges, fixed_nonlinear=fixed_nonlinear, softmax_floor=cal.softmax_floor)
    params = derive_params(qgraph)
    qdq = export_qdq(qgraph) if with_qdq else None
    meta = {"model": graph.name, "observer": cal.observer, "samples": cal.samples, "preprocess": cal.preprocess,
            "calibration_source": str(source)}
    report = build_report(graph, qgraph, params, cal.inputs, observed=cal.observed, qdq_model=qdq,
                          sqnr_threshold_db=sqnr_threshold_db, meta=meta)
    report["calibration_seconds"] = round(cal.seconds, 3)
    return qgraph, params, report


def quantize_file(model: str | Path, output: str | Path, calib_source: str | Path | None = None,
                  observer: str = "model", samples: int | None = None, quiet: bool = False,
                  input_shapes=None, report_samples: int = 8, report_path: str | Path | None = None,
                  sqnr_threshold_db: float = 20.0, fixed_nonlinear: bool = False) -> dict[str, Any]:
    """Load, fold (``fold_for_int8``), calibrate, quantize MODEL; write the QDQ ONNX (and JSON report) atomically."""
    from ..frontend import load_model
    from .prefold import fold_for_int8
    from .qdq import export_qdq
    from .report import report_json

    if not str(output).endswith(".onnx"):
        raise BadInputError(f"output {output} must end in .onnx (e.g. model.qdq.onnx)")
    check_output_path(output)
    if report_path is not None:
        check_output_path(report_path, "--report")
    graph = load_model(str(model), input_shapes=input_shapes or None)
    if any(op.kind in ("QuantizeLinear", "DequantizeLinear") for op in graph.ops):
        raise BadInputError(f"{model} is already quantized (it has QuantizeLinear/DequantizeLinear); "
                            "give the float model")
    folded = fold_for_int8(graph)
    qgraph, _params, report = quantize_model(folded, calib_source, observer=observer, samples=samples,
                                             quiet=quiet, report_samples=report_samples,
                                             fixed_nonlinear=fixed_nonlinear, sqnr_threshold_db=sqnr_threshold_db)
    report["model"] = str(model)
    write_atomically(output, export_qdq(qgraph).SerializeToString())
    if report_path is not None:
        clean = {k: v for k, v in report.items() if k != "calibration_seconds"}  # deterministic JSON
        write_atomically(report_path, report_json(clean).encode(), "--report")
    return report
