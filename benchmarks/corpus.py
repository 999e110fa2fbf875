"""The generality corpus: generate it, compile and verify every file, tabulate the figures.

    python benchmarks/corpus.py generate [--cache DIR] [--models a,b]
    python benchmarks/corpus.py run [--cache DIR] [--models a,b] [--kinds opset17,ort_pc] [--eval 6] [--no-sqnr]
                                    [--json out.json] [--markdown out.md]
    python benchmarks/corpus.py st [--json out.json] [--markdown out.md]

``generate`` writes, into the cache folder (default ~/.cache/gideon-deploy/corpus; never
committed), every network of gideon_deploy/zoo/corpus exported at opsets 11, 13, 17 and 20
(the TorchScript exporter's newest) with dynamic batch and spatial axes, plus two QDQ
versions of the opset-17 export by onnxruntime's ``quantize_static`` (QDQ, int8, MinMax,
per-channel and per-tensor weights) calibrated on the 34 bundled calibration photos.

``run`` compiles every file with ``gideon-deploy compile --input-shape input=1,3,160,160
--verify`` (host C, bit-exact with the interpreter) and records: ops, MACs, weights,
activation peak, fit/spill, the latency estimate; for the float files the worst output SQNR
against float of ours (default calibration: the same 34 photos) next to quantize_static's
(the reference mode, optimizations off, is the score; the default mode, onnxruntime's
CPU-dependent integer kernels, is shown beside it), on ``--eval`` photos of
../shared/images/train that no calibration saw; and the interpreter against onnxruntime's QDQ
reference: every op alone on the interpreter's inputs (max LSB) and end to end.

``st`` compiles the 15 QDQ networks of ../shared/benchmarks/stm32n6 the same way.
Run it under ``nice -n 10`` with OMP_NUM_THREADS=1 (a shared 2-core machine).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gideon_deploy.frontend import load_model  # noqa: E402
from gideon_deploy.frontend.ort_sessions import DEFAULT, REFERENCE  # noqa: E402
from gideon_deploy.interp.int8 import run_int8  # noqa: E402
from gideon_deploy.intparams import derive_params  # noqa: E402
from gideon_deploy.macs import graph_macs  # noqa: E402
from gideon_deploy.paths import shared_dir  # noqa: E402
from gideon_deploy.pipeline import compile_model  # noqa: E402
from gideon_deploy.quant import default_calibration_source, import_qdq  # noqa: E402
from gideon_deploy.quant.compare import (op_distances, ort_output_sqnr, ort_quantize_static,  # noqa: E402
                                         qdq_file_agreement, random_int8_inputs)
from gideon_deploy.quant.data import iter_calibration  # noqa: E402
from gideon_deploy.quant.storage import int8_inputs  # noqa: E402

SHAPE = (1, 3, 160, 160)
QDQ_KINDS = {"ort_pc": True, "ort_pt": False}   # quantize_static per-channel / per-tensor weights


def default_cache() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gideon-deploy" / "corpus"


def calibration_feeds(n: int | None = None) -> list[dict[str, np.ndarray]]:
    return [{"input": x} for x in iter_calibration(default_calibration_source(), SHAPE, samples=n)]


def eval_feeds(n: int) -> list[dict[str, np.ndarray]]:
    return [{"input": x} for x in iter_calibration(shared_dir() / "images" / "train", SHAPE, samples=n)][:n]


def generate(cache: Path, names: list[str]) -> None:
    from gideon_deploy.zoo import corpus
    from gideon_deploy.zoo.corpus.export import OPSETS, onnx_bytes, parameter_count

    cache.mkdir(parents=True, exist_ok=True)
    feeds = calibration_feeds()
    for name in names:
        spec = corpus.MODELS[name]
        module = corpus.build(name)
        print(f"{name}: {parameter_count(module) / 1e6:.2f} M parameters", flush=True)
        for opset in OPSETS:
            (cache / f"{name}.opset{opset}.onnx").write_bytes(onnx_bytes(module, spec.size, spec.outputs, opset, name))
        for kind, per_channel in QDQ_KINDS.items():
            qdq = ort_quantize_static(cache / f"{name}.opset17.onnx", feeds, per_channel=per_channel)
            (cache / f"{name}.{kind}.qdq.onnx").write_bytes(qdq.SerializeToString())


def files_of(cache: Path, names: list[str], kinds: list[str] | None = None) -> list[Path]:
    """The cached files of ``names``; ``kinds`` (opset11, ..., ort_pc, ort_pt) keeps those only."""
    files = [p for n in names for p in sorted(cache.glob(f"{n}.*.onnx"))]
    if kinds:
        files = [p for p in files if p.name.split(".")[1] in kinds]
    if not files:
        raise SystemExit(f"no corpus files in {cache} for {','.join(names)}: run `corpus.py generate` first")
    return files


def graph_figures(path: Path, shapes) -> dict:
    g = load_model(str(path), input_shapes=shapes)
    return {"ops": len(g.ops), "macs": int(graph_macs(g))}


def agreement(path: Path, shapes, seed: int = 0) -> dict:
    """The interpreter against onnxruntime's QDQ reference: per op (max LSB) and end to end, the ops
    the file leaves float on grids of their own as compile gives them; {"error": ...} when compile
    refuses those ops."""
    from gideon_deploy.errors import UnsupportedModelError
    from gideon_deploy.quant.float_left import grid_float_left

    qgraph, _ = int8_inputs(import_qdq(load_model(str(path), input_shapes=shapes)))
    try:
        qgraph, _ = grid_float_left(qgraph, path, default_calibration_source())
    except UnsupportedModelError as exc:
        return {"error": str(exc)[:300]}
    params = derive_params(qgraph)
    values = run_int8(qgraph, params, random_int8_inputs(qgraph, 1, seed)[0], outputs="all")
    rows = op_distances(qgraph, values)
    worst = max(rows)
    return {"per_op_max_lsb": worst[0], "per_op_worst": worst[1], "ops_over_1_lsb": sum(r[0] > 1 for r in rows),
            "end_to_end": qdq_file_agreement(path, qgraph, params)}


def compile_one(path: Path, shapes, work: Path) -> dict:
    t0 = time.perf_counter()
    try:
        s = compile_model(path, work / path.stem, input_shapes=shapes, verify_on="host", log=lambda m: None)
    except Exception as exc:  # noqa: BLE001 - a benchmark records every failure and goes on
        return {"ok": False, "error": f"{type(exc).__name__}: {str(exc).replace(str(path), path.name)}"[:400]}
    row = {"ok": bool(s["verification"].get("identical")), "weights_bytes": s.get("weights_bytes"),
           "activations_peak_bytes": s.get("activations_peak_bytes"), "spilled_bytes": s.get("spilled_bytes"),
           "tiled": s.get("tiled"), "latency_ms": s.get("latency_ms"), "worst_sqnr_db": s.get("worst_sqnr_db"),
           "quantization": s.get("quantization"), "seconds": round(time.perf_counter() - t0, 1)}
    if s.get("quantization") == "qdq":
        row["ort_agreement"] = s.get("ort_agreement")
        if s.get("own_grids"):
            row["own_grids"] = s["own_grids"]
    return row


def sqnr_row(path: Path, feeds_cal, feeds_eval, shapes) -> dict:
    """Worst output SQNR against float on the eval photos: ours (compile's default calibration) and
    quantize_static's (reference and default modes), the same calibration photos."""
    from gideon_deploy.quant import calibrate, quantize_graph
    from gideon_deploy.quant.compare import our_output_sqnr
    from gideon_deploy.quant.prefold import fold_for_int8

    folded = fold_for_int8(load_model(str(path), input_shapes=shapes))
    cal = calibrate(folded, default_calibration_source(), quiet=True)
    qgraph = quantize_graph(folded, cal.ranges)
    ours = our_output_sqnr(folded, qgraph, derive_params(qgraph), feeds_eval)
    ort = ort_quantize_static(path, feeds_cal)
    return {"ours": min(ours.values()), "ort_reference": min(ort_output_sqnr(path, ort, feeds_eval, REFERENCE).values()),
            "ort_default": min(ort_output_sqnr(path, ort, feeds_eval, DEFAULT).values())}


def run(cache: Path, names: list[str], n_eval: int, sqnr: bool, kinds: list[str] | None = None) -> list[dict]:
    shapes = {"input": SHAPE}
    feeds_cal, feeds_eval = (calibration_feeds(), eval_feeds(n_eval)) if sqnr else (None, None)
    rows = []
    with tempfile.TemporaryDirectory(prefix="gideon-corpus-") as tmp:
        for path in files_of(cache, names, kinds):
            row = {"file": path.name, **graph_figures(path, shapes), **compile_one(path, shapes, Path(tmp))}
            if path.name.endswith(".qdq.onnx"):
                row["agreement"] = agreement(path, shapes)
            elif sqnr and ".opset17." in path.name:
                row["sqnr_db"] = sqnr_row(path, feeds_cal, feeds_eval, shapes)
            print(json.dumps(row, sort_keys=True), flush=True)
            rows.append(row)
    return rows


def run_st(n_inputs: int = 2) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="gideon-st-") as tmp:
        for path in sorted((shared_dir() / "benchmarks" / "stm32n6" / "models").glob("*.onnx")):
            row = {"file": path.name, **graph_figures(path, None), **compile_one(path, None, Path(tmp)),
                   "agreement": agreement(path, None)}
            print(json.dumps(row, sort_keys=True), flush=True)
            rows.append(row)
    return rows


def _cell(value, fmt: str = "{}") -> str:
    return "-" if value is None else fmt.format(value)


def _mib(n) -> str:
    return _cell(None if n is None else n / 2**20, "{:.2f}")


def corpus_table(rows: list[dict]) -> str:
    """Markdown: one line per file. SQNR (dB, worst output, against float, photos no calibration saw)
    for the float opset-17 files; onnxruntime agreement (the interpreter against onnxruntime's QDQ
    reference: worst op alone in LSB, and end to end identical fraction / max LSB) for the QDQ files."""
    head = ("| file | ok | ops | MMACs | weights MiB | act. peak MiB | spilled MiB | latency ms | "
            "SQNR ours | SQNR ort ref | SQNR ort default | per-op max LSB | end-to-end identical / max LSB |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        q = r.get("sqnr_db") or {}
        a = r.get("agreement") or {}
        e = a.get("end_to_end") or {}
        ok = "yes" if r.get("ok") else "NO: " + str(r.get("error", "not identical")).replace("|", "/")[:120]
        if r.get("own_grids"):
            ok += " (own grid: " + ", ".join(r["own_grids"]) + ")"
        lines.append("| " + " | ".join([
            r["file"], ok, _cell(r.get("ops")), _cell(None if r.get("macs") is None else r["macs"] / 1e6, "{:.1f}"),
            _mib(r.get("weights_bytes")), _mib(r.get("activations_peak_bytes")), _mib(r.get("spilled_bytes")),
            _cell(r.get("latency_ms"), "{:.2f}"), _cell(q.get("ours"), "{:.1f}"),
            _cell(q.get("ort_reference"), "{:.1f}"), _cell(q.get("ort_default"), "{:.1f}"),
            _cell(a.get("per_op_max_lsb")),
            "-" if not e else f"{100 * e['identical_fraction']:.1f}% / {e['max_lsb']}"]) + " |")
    ok = sum(bool(r.get("ok")) for r in rows)
    return "\n".join(lines) + f"\n\n{ok} of {len(rows)} files compile and verify bit-exact on the host.\n"


def main() -> None:
    from gideon_deploy.zoo import corpus

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=["generate", "run", "st"])
    ap.add_argument("--cache", type=Path, default=default_cache())
    ap.add_argument("--models", default=",".join(corpus.names()))
    ap.add_argument("--eval", type=int, default=6, help="evaluation photos (../shared/images/train)")
    ap.add_argument("--no-sqnr", action="store_true")
    ap.add_argument("--kinds", default="", help="only these files, e.g. opset17,ort_pc (default: all)")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args()
    names = [n for n in args.models.split(",") if n]
    if args.command == "generate":
        generate(args.cache, names)
        return
    kinds = [k for k in args.kinds.split(",") if k]
    rows = run(args.cache, names, args.eval, not args.no_sqnr, kinds) if args.command == "run" else run_st()
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n")
    if args.markdown:
        args.markdown.write_text(corpus_table(rows))
    ok = sum(r["ok"] for r in rows)
    print(f"{ok} of {len(rows)} files compile and verify bit-exact on the host")


if __name__ == "__main__":
    main()
