"""The pipeline, readable in one file: the only module that imports more than one stage.

    load (ONNX) -> passes (fold)  -> quant (calibrate, int8)  -> plan (order, tiles, pools)
                -> cost (latency, energy) -> codegen (C) -> verify (C vs int8 interpreter)

Commands call these functions; each stage's own module holds the work.
"""
from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping

from .codegen.backend import select_backend
from .cost import estimate as estimate_cost
from .cost.coeffs import coefficients_from, load_fixed
from .cost.fit import FitReport, Row, read_rows, run_fit
from .cost.fit_report import render_fit_toml, render_table
from .cost.model import Coefficients, EpochFeatures, epoch_features
from .errors import BadInputError, BudgetExceededError, UnsupportedModelError
from .fileio import check_output_dir, check_replaceable_dir
from .ir import Graph
from .plan.planner import plan_graph
from .plan.types import Plan
from .target import Target, format_size, load_target


def is_qdq(graph: Graph) -> bool:
    return any(op.kind in ("QuantizeLinear", "DequantizeLinear") for op in graph.ops)


def load_int8(model: str | Path, input_shapes: Mapping[str, tuple[int, ...]] | None = None,
              calibration: str | Path | None = None, samples: int | None = 8) -> tuple[Graph, str]:
    """The int8 graph of a model and how it was obtained ("qdq" or "quantized").

    A QDQ ONNX (like the ST model zoo's) is imported with its own scales; a float
    ONNX is folded for int8 and calibrated on ``calibration`` (default: the
    built-in real photos), quantize_model's steps without its report: planning
    and estimating need only the int8 graph.
    """
    from . import quant
    from .frontend import load_model
    from .quant.prefold import fold_for_int8

    graph = load_model(str(model), input_shapes=input_shapes or None)
    if is_qdq(graph):
        return quant.import_qdq(graph), "qdq"
    folded = fold_for_int8(graph)
    source = calibration or quant.default_calibration_source()
    from .quant.observers import MODEL_OBSERVER

    cal = quant.calibrate(folded, source, observer=MODEL_OBSERVER, samples=samples, quiet=True)
    return quant.quantize_graph(folded, cal.ranges, softmax_floor=cal.softmax_floor), "quantized"


def kernel_scratch(qgraph: Graph, target: Target, kernels: str | None = None, cmsis_nn: str | None = None,
                   cmsis_core: str | None = None, note: Callable[[str], None] | None = None) -> dict[str, int]:
    """op -> kernel scratch bytes of the back end ``compile`` would choose (the planner's ``scratch``)."""
    from .intparams import derive_params

    backend = select_backend(kernels, target, cmsis_nn, cmsis_core, note=note)
    # the integer params only when the library's kernels need scratch (our kernels need none)
    return backend.scratch_map(qgraph, derive_params(qgraph)) if backend.library is not None else {}


def plan_model(qgraph: Graph, target: Target, tile: str = "auto", max_activations: int | None = None,
               profile: str | None = None, scratch: Mapping[str, int] | None = None, share_io: bool = False) -> Plan:
    """The plan; with ``max_activations`` the fastest candidate within it, priced by the latency model;
    ``scratch``: the kernels' working memory per op (kernel_scratch); ``share_io`` (compile --share-io):
    intermediates may reuse the input/output bytes, else those are live from the first step to the last."""
    from .cost import pricer

    price = pricer(qgraph, target, profile) if max_activations is not None else None
    return plan_graph(qgraph, target, tile=tile, max_activations=max_activations, price=price, scratch=scratch,
                      share_io=share_io)


def frontier(qgraph: Graph, target: Target, tile: str = "auto", profile: str | None = None,
             scratch: Mapping[str, int] | None = None, share_io: bool = False):
    """The memory/latency frontier of the candidate plans (plan.frontier), priced by the latency model."""
    from .cost import pricer
    from .plan.frontier import plan_frontier

    return plan_frontier(qgraph, target, pricer(qgraph, target, profile), tile, scratch=scratch, share_io=share_io)


def plan_and_estimate(qgraph: Graph, target: Target, tile: str = "auto", profile: str | None = None,
                      max_activations: int | None = None):
    plan: Plan = plan_model(qgraph, target, tile, max_activations, profile)
    return plan, estimate_cost(qgraph, plan, target, profile)


def benchmark_rows(bench_dir: Path) -> list[Row]:
    """ST's published rows with the epoch features of their QDQ models (weights in flash, on chip)."""
    rows, features = [], {}
    for row in read_rows(bench_dir):
        if row.onnx not in features:   # a check row reuses its model's file
            features[row.onnx] = tuple(epoch_features(load_int8(row.onnx)[0]))
        rows.append(replace(row, features=features[row.onnx]))
    return rows


def latency_fit_start(target: Target) -> Coefficients:
    """The coefficients the latency fit starts from: the fixed ones and a neutral guess for the fitted."""
    fixed, fixed_path = load_fixed(target)
    start = {"fitted": {"epoch_overhead_us": 20.0, "in_elems_per_cycle": 2.0, "pool_in_elems_per_cycle": 1.0,
                        "mac_efficiency": {"conv3x3": 0.3, "conv1x1": 0.2, "depthwise": 0.03, "strided": 0.2},
                        "out_elems_per_cycle": {"conv": 1.0, "stream": 2.0},
                        "tool_version_factor": {"2": 1.05, "4": 1.0}}}
    return coefficients_from(fixed, start, fixed_path, fixed_path, target.npu.macs_per_cycle)


def fit_latency(target: Target | None, bench_dir: Path,
                leave_one_out: bool = True, fit_checks: bool = False) -> tuple[FitReport, str, str]:
    """Refit the latency coefficients: (report, cost_fit.toml text, markdown table)."""
    from .cost import clocks_of

    target = target or load_target("stm32n6")
    base = latency_fit_start(target)
    # ST's zoo runs use the overdrive clocks (benchmarks README caveats).
    report = run_fit(benchmark_rows(bench_dir), base, clocks_of(target, "dk-overdrive"), leave_one_out, fit_checks)
    return report, render_fit_toml(report), render_table(report)


def latency_doc_path() -> Path:
    return Path(__file__).resolve().parent.parent / "docs" / "latency_fit.md"


def latency_doc(table: str) -> str:
    return ("# Latency model: fit against ST's published STM32N6570-DK times\n\n"
            "GENERATED by `gideon-deploy fit-latency --bench ../shared/benchmarks/stm32n6 --write` "
            "(a test regenerates it and compares). Method: gideon_deploy/cost/fit.py; model: "
            "gideon_deploy/cost/model.py; see docs/latency.md.\n\n"
            "Columns: the fit on all rows; a fit with every third zoo model held back "
            "(rows marked held out are predicted by a fit that never saw them); and leave-one-out "
            "(each zoo model and each single layer predicted by a fit on all the other rows, each check row "
            "by the fit without its network).\n\n" + table)


# --------------------------------------------------------------------------------------
# compile: every stage in one go, written to a temporary folder and moved into place.
# --------------------------------------------------------------------------------------

STOP_POINTS = ("fold", "quantize", "plan", "estimate", "codegen")
BUILD_MARKER = ".gideon-build"   # in every build: `compile -o` replaces only folders that hold it
MARKER_TEXT = "written by `gideon-deploy compile`; compile -o replaces only folders that hold this file\n"
LOW_SQNR_DB = 20.0   # the quantization report's default threshold for naming layers


@dataclass
class Build:
    """What the compile stages hand each other (stage results beside the IR, not on it)."""

    model: Path
    out: Path                      # the temporary folder being written
    target: Target
    input_shapes: Mapping[str, tuple[int, ...]] | None = None
    calibration: Path | None = None
    samples: int | None = None
    observer: str = "model"        # quant.observers.resolve_observer: stage_quantize resolves it
    tile: str = "auto"
    profile: str | None = None
    budgets: Mapping[str, float] = field(default_factory=dict)
    dump_ir: Path | None = None
    verify_on: str | None = None
    backend: Any = None            # codegen.backend.Backend: the kernel library (chosen once, up front)
    dropin: Any = None             # codegen.dropin.DropIn: the C name, arena mode, weight placement
    share_io: bool = False         # intermediates may reuse the input/output bytes (--share-io)
    kp_threshold: float | str = "model"   # the C post-processing's threshold (--kp-threshold)
    log: Callable[[str], None] = print
    graph: Graph | None = None
    from_qdq: bool = False         # the model is QDQ: its scales are kept, no calibration
    folded: Graph | None = None
    qgraph: Graph | None = None
    params: dict | None = None
    quant_report: dict | None = None
    plan: Plan | None = None
    estimate: Any = None
    generated: Any = None
    verification: dict | None = None
    keypoints: dict | None = None  # the C post-processing's parameters, when the model has a heatmap
    sizes: dict | None = None
    stack: dict | None = None      # size_report.json's "stack" (codegen/stack.py)
    seconds: dict[str, float] = field(default_factory=dict)


def _write(path: Path, text: str) -> None:
    path.write_text(text)


def _json(data: Any) -> str:
    return json.dumps(data, indent=2, sort_keys=True) + "\n"


def stage_load(b: Build) -> None:
    from .frontend import load_model

    b.graph = load_model(str(b.model), input_shapes=b.input_shapes or None)
    keypoint_threshold(b)   # a bad metadata threshold fails here, before any work
    b.from_qdq = is_qdq(b.graph)
    if b.from_qdq:
        b.log(f"{b.model.name} is already quantized (QDQ): keeping its scales and zero points, "
              "skipping calibration")


def stage_fold(b: Build) -> None:
    from .frontend import export_onnx
    from .quant.prefold import fold_for_int8

    if b.from_qdq:
        return   # the QDQ import folds what it absorbs (quant/qdq.py); there is no float model to fold
    b.folded = fold_for_int8(b.graph)
    if b.dump_ir is not None:
        from .passes import run_passes

        run_passes(b.graph, dump_dir=b.dump_ir)
        _write(b.dump_ir / "zz_fold_for_int8.txt", b.folded.to_text())
    (b.out / "model.folded.onnx").write_bytes(export_onnx(b.folded).SerializeToString())


def stage_quantize(b: Build) -> None:
    from .quant import default_calibration_source, export_qdq, quantize_model, report_json

    if b.from_qdq:
        return stage_import_qdq(b)
    source = b.calibration
    if source is None:
        source = default_calibration_source()
        b.log(f"calibrating on the built-in real photos in {source} (pass --calib DIR for your own data)")
    from .quant.observers import MODEL_OBSERVER, OBSERVER_METADATA

    b.qgraph, b.params, report = quantize_model(b.folded, source, observer=b.observer, samples=b.samples,
                                                quiet=True)
    if b.observer == MODEL_OBSERVER and OBSERVER_METADATA in b.folded.metadata:
        b.log(f"observer {report['observer']} (the model's metadata {OBSERVER_METADATA}; --observer minmax for min-max)")
    b.observer = report["observer"]                   # quantize_model resolved "model"
    if report.get("preprocess"):
        b.log(f"calibration: {report.get('samples')} samples from {source}; {report['preprocess']}")
    b.quant_report = {k: v for k, v in report.items() if k != "calibration_seconds"}
    (b.out / "model.qdq.onnx").write_bytes(export_qdq(b.qgraph).SerializeToString())
    _write(b.out / "quant_report.json", report_json(b.quant_report))
    b.keypoints = keypoint_summary(b)
    if b.dump_ir is not None:
        _write(b.dump_ir / "zz_int8.txt", b.qgraph.to_text())


def stage_import_qdq(b: Build) -> None:
    """A QDQ model's own grids (quant.import_qdq), and a grid of their own for the ops it leaves float
    (quant.float_left); the report holds the interpreter's agreement with onnxruntime's QDQ reference
    on the file, there being no float model to compare with."""
    from .intparams import derive_params
    from .quant import export_qdq, import_qdq, report_json
    from .quant.compare import qdq_file_agreement
    from .quant.float_left import check_float_left
    from .quant.storage import int8_inputs

    b.qgraph, changed = int8_inputs(import_qdq(b.graph))
    left = check_float_left(b.qgraph, b.model)
    if not left and (b.calibration is not None or b.samples is not None):
        b.log("--calib/--samples ignored: a QDQ model keeps its own scales")
    for name in changed:
        q = b.qgraph.tensor(name).quant
        b.log(f"input {name!r} is uint8 in the file; the build takes it as int8 with zero point "
              f"{int(q.zero_point)} (the same real values: q - 128, i.e. flip the top bit of each byte)")
    b.quant_report = {"quantization": "qdq", "calibration": "skipped (the QDQ model's own scales)"}
    if left:
        _grid_float_left(b)
    b.qgraph = _constant_outputs_to_file(b)
    b.params = derive_params(b.qgraph)
    b.quant_report["ort_agreement"] = qdq_file_agreement(b.model, b.qgraph, b.params)
    (b.out / "model.qdq.onnx").write_bytes(export_qdq(b.qgraph).SerializeToString())
    _write(b.out / "quant_report.json", report_json(b.quant_report))
    b.keypoints = keypoint_summary(b)
    if b.dump_ir is not None:
        _write(b.dump_ir / "zz_int8.txt", b.qgraph.to_text())


def _grid_float_left(b: Build) -> None:
    """The float-left tensors of a QDQ model get grids calibrated on --calib (default: the built-in photos)."""
    from .quant import default_calibration_source
    from .quant.float_left import grid_float_left
    from .quant.observers import resolve_observer

    source = b.calibration or default_calibration_source()
    b.observer = resolve_observer(b.observer, b.graph.metadata)       # "model": the model's metadata, else minmax
    b.qgraph, own = grid_float_left(b.qgraph, b.model, source, b.observer, b.samples)
    b.quant_report["calibration"] = (f"skipped for the QDQ model's own scales; {len(own)} float-left tensor(s) "
                                     f"given a grid of their own from {own[0]['from']}")
    b.quant_report["own_grids"] = own
    for row in own:
        b.log(f"op {row['op']!r} ({row['kind']}) is float in the file: its output {row['tensor']!r} gets a grid "
              f"of its own (scale {row['scale']:.6g}, zero point {row['zero_point']}) from {row['from']}")


CONSTANT_OUTPUTS = "constant_outputs.npz"


def _constant_outputs_to_file(b: Build) -> Graph:
    """The graph without its constant outputs (an SSD's anchors in ST's zoo), which the C does not
    compute: their real values go to BUILD/constant_outputs.npz, one array per output name."""
    import numpy as np

    from .arrayfile import npz_bytes
    from .interp.int8 import dequantize_array

    g = b.qgraph
    const = [n for n in g.outputs if g.tensor(n).data is not None]
    if not const:
        return g
    if len(const) == len(g.outputs):
        raise UnsupportedModelError(f"{b.model}: every output is a constant ({', '.join(const)}): nothing to compute")
    arrays = {}
    for n in const:
        t = g.tensor(n)
        arrays[n] = (dequantize_array(np.asarray(t.data), t.quant) if t.quant is not None
                     else np.asarray(t.data)).astype(np.float32)
    (b.out / CONSTANT_OUTPUTS).write_bytes(npz_bytes(arrays))
    b.log(f"output(s) {', '.join(repr(n) for n in const)} are constants of the model (not computed by the C): "
          f"their values are in {CONSTANT_OUTPUTS}")
    return g.replace(outputs=tuple(n for n in g.outputs if n not in const))


def stage_plan(b: Build) -> None:
    from .plan.budget import check_budgets
    from .plan.report import plan_to_svg
    from .plan.types import plan_to_json

    from .plan.frontier import frontier_to_json

    scratch = b.backend.scratch_map(b.qgraph, b.params)
    b.plan = plan_model(b.qgraph, b.target, b.tile, b.budgets.get("activations"), b.profile, scratch, b.share_io)
    _write(b.out / "plan.json", _json(plan_to_json(b.plan)))
    _write(b.out / "frontier.json", _json({"tile_mode": b.tile, "chosen_peak_bytes": b.plan.activations_peak_bytes,
                                           "max_activations": b.budgets.get("activations"),
                                           "points": frontier_to_json(frontier(b.qgraph, b.target, b.tile,
                                                                               b.profile, scratch, b.share_io))}))
    _write(b.out / "memory.svg", plan_to_svg(b.plan, b.target))
    memory_limits = {k: v for k, v in b.budgets.items() if k in ("activations", "weights")}
    if memory_limits:
        verdict = check_budgets(b.plan, memory_limits)
        if not verdict["ok"]:
            raise BudgetExceededError("; ".join(verdict["violations"]))


def stage_estimate(b: Build) -> None:
    b.estimate = estimate_cost(b.qgraph, b.plan, b.target, b.profile)
    _write(b.out / "estimate.json", _json(b.estimate.to_json()))
    if "latency_ms" in b.budgets and b.estimate.latency_ms > b.budgets["latency_ms"]:
        raise BudgetExceededError(f"over budget: latency {b.estimate.latency_ms:.3f} ms > limit "
                                  f"{b.budgets['latency_ms']:.3f} ms")


def keypoint_threshold(b: Build) -> tuple[float | str, str]:
    """(the C post-processing's threshold, where it comes from): ``--kp-threshold model`` takes the
    model's metadata adaptive_threshold (the one eval applies), else the default 0.005."""
    from .codegen.postprocess import DEFAULT_THRESHOLD
    from .eval.keypoints import METADATA_KEY, metadata_threshold_value

    if b.kp_threshold != "model":
        return (b.kp_threshold if b.kp_threshold == "adaptive" else float(b.kp_threshold)), "--kp-threshold"
    value = metadata_threshold_value(b.graph.metadata, str(b.model))
    if value is None:
        return DEFAULT_THRESHOLD, f"default: the model has no {METADATA_KEY} metadata"
    return value, f"the model's metadata {METADATA_KEY}"


def keypoint_summary(b: Build) -> dict | None:
    """The C post-processing's parameters and, for a calibrated model, its keypoint agreement with
    float32 on the first calibration inputs (quant/kpcheck.py); None without a heatmap output."""
    from .codegen.postprocess import keypoint_config

    threshold, source = keypoint_threshold(b)
    kp = keypoint_config(b.qgraph, threshold)
    if not kp["enabled"]:
        return None
    out = {"threshold": kp["threshold"], "threshold_source": source, "threshold_level": kp["threshold_level"],
           "top_k": kp["top_k"], "nms_radius": kp["radius"], "border": kp["border"]}
    if b.folded is not None:
        from .quant import default_calibration_source
        from .quant.calibrate import input_shape
        from .quant.data import count_samples, iter_calibration
        from .quant.kpcheck import SAMPLES, keypoint_check

        calib = b.calibration or default_calibration_source()
        n = min(SAMPLES, count_samples(calib) or SAMPLES)   # each input once, never a file repeated
        samples = list(iter_calibration(calib, input_shape(b.folded), samples=n))
        out["int8_vs_float32"] = keypoint_check(b.folded, b.qgraph, b.params, samples, kp, threshold)
    return out


def stage_codegen(b: Build) -> None:
    from .codegen.compile import write_build, write_size_report

    cost = {layer.name: layer.time_us * 1e-6 for layer in b.estimate.layers}
    threshold, _ = keypoint_threshold(b)
    b.generated = write_build(b.out, b.qgraph, b.params, b.plan, b.target, cost, threshold=threshold,
                              backend=b.backend, dropin=b.dropin, share_io=b.share_io)
    report = write_size_report(b.out, b.generated.arenas, b.dropin.arena == "static")
    b.sizes, b.stack = report.get("sizes"), report.get("stack")


def stage_verify(b: Build) -> None:
    from .codegen.verify import verify_build

    if b.verify_on is None:
        return
    report = verify_build(b.out, on=b.verify_on)
    b.verification = {"on": b.verify_on, "identical": report.identical, "samples": report.samples,
                      "input_source": report.input_source,
                      "compared": {f"{c.platform} {c.what}": c.compared for c in report.checks}}


STAGES: list[tuple[str, Callable[[Build], None]]] = [
    ("load", stage_load), ("fold", stage_fold), ("quantize", stage_quantize), ("plan", stage_plan),
    ("estimate", stage_estimate), ("codegen", stage_codegen), ("verify", stage_verify),
]


def summary_of(b: Build) -> dict[str, Any]:
    """The compile summary (summary.json and the printed table); no timings, so it is deterministic."""
    s: dict[str, Any] = {"model": str(b.model.name), "target": b.target.name, "kernels": b.backend.name}
    if b.plan is not None:
        s["weights_bytes"] = b.plan.weights_bytes
        s["activations_peak_bytes"] = b.plan.activations_peak_bytes
        s["pools"] = {n: {"used_bytes": u.used_bytes, "size_bytes": u.size_bytes,
                          "activations_bytes": u.activations_bytes, "weights_bytes": u.weights_bytes}
                      for n, u in sorted(b.plan.pools.items()) if u.used_bytes}
        s["tiled"] = b.plan.tiled
        s["spilled_bytes"] = b.plan.spilled_bytes
    if b.estimate is not None:
        s.update(latency_ms=round(b.estimate.latency_ms, 4), fps=round(b.estimate.fps, 2),
                 energy_mj=round(b.estimate.energy_mj, 4), profile=b.estimate.profile)
    s["quantization"] = "qdq" if b.from_qdq else "calibrated"
    if b.quant_report is not None and b.from_qdq:
        s["calibration"] = b.quant_report["calibration"]
        s["ort_agreement"] = b.quant_report["ort_agreement"]
        if b.quant_report.get("own_grids"):
            s["own_grids"] = [f"{r['op']} ({r['kind']})" for r in b.quant_report["own_grids"]]
    elif b.quant_report is not None:
        outs = {n: o.get("sqnr_db") for n, o in b.quant_report.get("outputs", {}).items()}
        finite = [v for v in outs.values() if v is not None]
        s["outputs_sqnr_db"] = outs
        s["observer"] = b.observer
        s["worst_sqnr_db"] = min(finite) if finite else None
    if b.sizes:
        s["code_size_bytes"] = dict(sorted(b.sizes.items()))
    if b.stack:
        frames = b.stack["functions"]
        s["stack_bytes"] = {"deepest_path": b.stack["deepest_path"]["bytes"],
                            "largest_function": frames[0]["bytes"] if frames else 0,
                            "largest": frames[0]["function"] if frames else None}
    s["c"] = {"name": b.dropin.name, "arena": b.dropin.arena, "weights_in_sram": b.dropin.weights_in_sram,
              "share_io": b.share_io}
    if b.keypoints:
        s["keypoints"] = dict(b.keypoints)
    s["verification"] = b.verification or {"identical": None, "note": "not run (pass --verify)"}
    return s


def format_summary(s: Mapping[str, Any]) -> str:
    rows = [("model", s["model"]), ("target", s["target"]), ("kernels", s["kernels"])]
    if "weights_bytes" in s:
        rows.append(("weights", format_size(s["weights_bytes"])))
        rows.append(("activations peak", format_size(s["activations_peak_bytes"])
                     + (" (tiled)" if s["tiled"] else "")
                     + (f", {format_size(s['spilled_bytes'])} SPILLED to PSRAM" if s["spilled_bytes"] else "")))
        for name, u in s["pools"].items():
            rows.append((f"  pool {name}", f"{format_size(u['used_bytes'])} of {format_size(u['size_bytes'])}"))
    if "latency_ms" in s:
        rows.append(("latency", f"{s['latency_ms']:.3f} ms ({s['fps']:.1f} fps, {s['profile']})"))
        rows.append(("energy", f"{s['energy_mj']:.3f} mJ per inference"))
    if s.get("code_size_bytes"):
        rows.append(("code size (ARM)", ", ".join(f"{k} {v:,} B" for k, v in s["code_size_bytes"].items())))
    if s.get("stack_bytes"):
        st = s["stack_bytes"]
        rows.append(("stack (ARM)", f"deepest call path {st['deepest_path']:,} B, largest frame "
                                    f"{st['largest_function']:,} B ({st['largest']})"))
    if s.get("c"):
        rows.append(("C", f"BUILD/c, prefix {s['c']['name']}_, arena {s['c']['arena']}"
                          + (", weights in SRAM" if s["c"]["weights_in_sram"] else "")
                          + (", io shared" if s["c"]["share_io"] else "")))
    if s.get("keypoints"):
        k = s["keypoints"]
        window = 2 * k["nms_radius"] + 1
        rows.append(("keypoints (C)", f"threshold {_score(k['threshold'])} ({k['threshold_source']}), "
                                      f"top-K {k['top_k']}, NMS {window}x{window}, border {k['border']}"))
        c = k.get("int8_vs_float32") or {}
        if c.get("agreement") is not None:
            floor = ("" if c.get("floor") is None
                     else f" (float32 under one grey level of input noise: {c['floor']:.2f})")
            rows.append(("  int8 keypoints", f"{c['agreement']:.2f} within 1 px of float32's on {c['samples']} "
                                             f"calibration inputs{floor}"))
    if s.get("worst_sqnr_db") is not None:
        hint = "" if s.get("observer") == "percentile" else "; try --observer percentile"
        low = f" (LOW: see quant_report.json low_sqnr_ops{hint})" if s["worst_sqnr_db"] < LOW_SQNR_DB else ""
        rows.append(("worst output SQNR", f"{s['worst_sqnr_db']:.1f} dB{low}"))
    if s.get("quantization") == "qdq":
        agree = s.get("ort_agreement") or {}
        rows.append(("quantization", f"kept the QDQ model's scales (calibration skipped); interpreter vs "
                                     f"onnxruntime QDQ reference: {100 * agree.get('identical_fraction', 0):.1f}% "
                                     f"identical, max {agree.get('max_lsb')} LSB"))
        if s.get("own_grids"):
            rows.append(("own grids", f"{', '.join(s['own_grids'])}: float in the file, int8 here on a grid "
                                      "calibrated on the photos (quant_report.json own_grids)"))
    v = s["verification"]
    rows.append(("verification", "bit-exact on " + v["on"] if v.get("identical") else v.get("note", "-")))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows) + "\n"


def compile_model(model: str | Path, out_dir: str | Path, target: str | Path = "stm32n6", *,
                  input_shapes: Mapping[str, tuple[int, ...]] | None = None,
                  calibration: str | Path | None = None, samples: int | None = None,
                  observer: str = "model", tile: str = "auto", profile: str | None = None,
                  budgets: Mapping[str, float] | None = None, verify_on: str | None = None,
                  stop_after: str | None = None, dump_ir: str | Path | None = None, force: bool = False,
                  kernels: str | None = None, cmsis_nn: str | Path | None = None,
                  cmsis_core: str | Path | None = None, name: str | None = None, arena: str = "static",
                  weights_in_sram: bool = False, share_io: bool = False, kp_threshold: float | str = "model",
                  log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run the stages into a temporary folder beside ``out_dir``, then move it into place.

    ``kernels`` ("portable", "cmsis-nn", None = the target's default) and ``cmsis_nn`` /
    ``cmsis_core`` (else CMSIS_NN_PATH / CMSIS_CORE_PATH) choose the C kernel library.
    ``name`` (default: from the model file name) prefixes the C symbols of BUILD/c; ``arena``
    "static" or "external" (NAME_init_arena); ``weights_in_sram``: weights copied from flash
    by NAME_init(); ``share_io``: intermediates may reuse the input/output bytes; ``kp_threshold``:
    the keypoint threshold of the C post-processing ("model", "adaptive" or a score in [0, 1]).

    A failure at any stage (or an interrupt) leaves ``out_dir`` as it was: the
    temporary folder is removed and a previous good build is never touched.
    ``out_dir`` is replaced only when it is new, empty or a previous build (it
    holds BUILD_MARKER), unless ``force``; never when it holds the model, the
    calibration data or the current folder (fileio.check_replaceable_dir).
    """
    from .codegen.dropin import DropIn, check_arena, check_name, name_from_model

    if stop_after is not None and stop_after not in STOP_POINTS:
        raise BadInputError(f"--stop-after {stop_after!r}: choose one of {list(STOP_POINTS)}")
    dropin = DropIn(check_name(name) if name is not None else name_from_model(model), check_arena(arena),
                    bool(weights_in_sram))
    real_out = check_replaceable_dir(out_dir, BUILD_MARKER, {"model": model, "calibration data": calibration,
                                                             "--dump-ir folder": dump_ir}, force=force)
    out = Path(out_dir)
    dump = check_output_dir(dump_ir, "--dump-ir") if dump_ir is not None else None
    target = load_target(target) if not isinstance(target, Target) else target
    notes: list[str] = []   # said once the build is in place (an error stays the first line of stderr)
    backend = select_backend(kernels, target, cmsis_nn and str(cmsis_nn), cmsis_core and str(cmsis_core),
                             note=notes.append)
    tmp = Path(tempfile.mkdtemp(prefix=f"gideon-build-{real_out.name}-"))   # the system temp folder
    b = Build(model=Path(model), out=tmp, target=target,
              input_shapes=input_shapes, calibration=Path(calibration) if calibration else None,
              samples=samples, observer=observer, tile=tile, profile=profile, budgets=dict(budgets or {}),
              dump_ir=dump, verify_on=verify_on, backend=backend, dropin=dropin, share_io=bool(share_io),
              kp_threshold=_kp_threshold(kp_threshold), log=log)
    try:
        _write(tmp / BUILD_MARKER, MARKER_TEXT)
        for name, stage in STAGES:
            t0 = time.perf_counter()
            stage(b)
            b.seconds[name] = round(time.perf_counter() - t0, 3)
            if name == stop_after:
                break
        summary = summary_of(b)
        _write(tmp / "summary.json", _json(summary))
        _replace_dir(tmp, real_out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for line in notes:
        log(line)
    summary = dict(summary, seconds=b.seconds, build=str(out))
    return summary


def _score(threshold: str) -> str:
    return threshold if threshold == "adaptive" else f"{float(threshold):g}"


def _kp_threshold(value: float | str) -> float | str:
    if value in ("model", "adaptive"):
        return value
    from .eval.keypoints import parse_threshold

    return parse_threshold(value)


def _replace_dir(new: Path, final: Path) -> None:
    """Move ``new`` to ``final``; an existing ``final`` is removed only once ``new`` is in place.

    Both folders are renamed within the system temp folder when it shares a file
    system with ``final`` (the usual case); otherwise ``new`` is first copied beside
    ``final`` so that the last step is still a single rename.
    """
    try:
        _move_into_place(new, final)
    except OSError as exc:
        raise BadInputError(f"-o {final}: cannot put the build in place ({exc.strerror})") from None


def _move_into_place(new: Path, final: Path) -> None:
    os.chmod(new, 0o755)
    if os.stat(new).st_dev != os.stat(final.parent).st_dev:
        staged = Path(tempfile.mkdtemp(prefix=f".{final.name}.tmp-", dir=final.parent))
        os.rmdir(staged)
        try:
            shutil.copytree(new, staged)
            _swap(staged, final)
        finally:
            shutil.rmtree(staged, ignore_errors=True)
        return
    _swap(new, final)


def _swap(new: Path, final: Path) -> None:
    if not final.exists():
        os.replace(new, final)
        return
    old = Path(tempfile.mkdtemp(prefix=f"gideon-old-{final.name}-", dir=new.parent))
    os.rmdir(old)
    os.replace(final, old)
    try:
        os.replace(new, final)
    except BaseException:
        os.replace(old, final)
        raise
    shutil.rmtree(old, ignore_errors=True)
