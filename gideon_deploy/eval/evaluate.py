"""``evaluate(model, dataset, int8=...)``: the paper's table for one model, float32 against int8.

Rows: float32 (onnxruntime on the original model), int8 (our quantizer and
int8 interpreter), optionally ort_int8 (onnxruntime's quantize_static),
optionally float32_dither (float32 on inputs moved by one grey level,
perturb.py: the network's own floor for the quantized rows' changes), and ORB.
Each row holds, per kind (``_i`` illumination, ``_v`` viewpoint; None for
a kind without pairs), ``rep``, ``mma1``/``mma2``/``mma3`` (mean matching
accuracy at 1/2/3 px), ``ms`` (matching score) and ``cor``, their 95 %
intervals under ``ci`` (bootstrap.py), the descriptor spread and timing. The
quantized rows also hold ``delta_pct`` (relative change against float32 in
percent), ``delta_ci_pct`` (its paired 95 % interval) and ``agreement``
(agreement.py: keypoints within 1 px of float32's, matches float32 repeats).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from ..errors import BadInputError
from ..imageio import optional_import
from .datasets import ILLUMINATION, VIEWPOINT, Dataset, read_hpatches, read_pairs, synthetic_sequences
from .agreement import run_agreement
from .bootstrap import change_ci
from .keypoints import parse_threshold
from .orb import OrbDetector
from .perturb import Dithered
from .protocol import KINDS, PAIR_FIGURES, Run, run_detector, run_models
from .runners import OrtModel, ort_quantize

METRICS = tuple(f"{name}_{key}" for _, key in KINDS for name in PAIR_FIGURES)
LABELS = {"rep": "Rep", "mma1": "MMA@1", "mma2": "MMA@2", "mma3": "MMA@3", "ms": "MS", "cor": "Cor"}


def default_calibration() -> Path:
    """The bundled calibration photos (the same default as `quantize` and `compile`)."""
    from ..quant.api import default_calibration_source

    return default_calibration_source()


def load_dataset(hpatches: str | Path | None = None, pairs: str | Path | None = None,
                 synthetic: str | Path | list | None = None, seed: int = 0, limit: int | None = None,
                 warps: int = 1) -> Dataset:
    """Exactly one of the three sources (``synthetic``: a folder, a file, or a list of them)."""
    given = [x for x in (hpatches, pairs, synthetic) if x is not None and x != [] and x != ()]
    if len(given) != 1:
        raise BadInputError("give exactly one of --hpatches DIR, --pairs DIR, --synthetic IMAGES")
    if hpatches is not None:
        return read_hpatches(hpatches)
    if pairs is not None:
        return read_pairs(pairs)
    return synthetic_sequences(synthetic, seed=seed, limit=limit, warps=warps)


def _as_dataset(dataset: Dataset | str | Path) -> Dataset:
    if isinstance(dataset, Dataset):
        return dataset
    root = Path(dataset)
    if root.is_dir() and any(d.name[:2] in ("i_", "v_") and (d / "1.ppm").is_file() for d in root.iterdir()):
        return read_hpatches(root)
    return read_pairs(root)


def delta_pct(row: dict, base: dict) -> dict:
    out = {}
    for k in METRICS:
        a, b = row.get(k), base.get(k)
        out[k] = None if a is None or b is None or b == 0 else round(100.0 * (a - b) / b, 2)
    return out


def _row(run: Run, details: bool, seed: int) -> dict:
    row = run.summary(seed)
    if details:
        row["per_pair"] = [{"sequence": p.sequence, "kind": p.kind, "k": p.index,
                            "repeatability": p.repeatability, "correct": p.correct,
                            "corner_error": None if math.isinf(p.corner_error) else p.corner_error,
                            "mma": list(p.mma), "matching_score": p.matching_score,
                            "points": list(p.points), "matches": p.matches} for p in run.pairs]
    return row


def compare_rows(row: dict, run: Run, base: Run, base_row: dict, seed: int) -> None:
    """Add delta_pct, its paired interval and the agreement of ``run`` with the float32 ``base``."""
    row["delta_pct"] = delta_pct(row, base_row)
    row["delta_ci_pct"] = {}
    for kind, key in KINDS:
        for name in PAIR_FIGURES:
            q, seqs = run.values(kind, name)
            f, _ = base.values(kind, name)
            row["delta_ci_pct"][f"{name}_{key}"] = change_ci(q, f, seqs, seed) if len(q) == len(f) else None
    row["agreement"] = run_agreement(run, base, seed)


def evaluate(model_path: str | Path, dataset: Dataset | str | Path, int8: Any = None,
             threshold: str | float = "adaptive", ort_int8: bool = False, orb: bool = True,
             calib: str | Path | None = None, input_shapes: dict | None = None,
             heatmap_output: str | None = None, desc_output: str | None = None,
             details: bool = False, progress: Callable[[str], None] | None = None,
             bootstrap_seed: int = 0, noise_floor: bool = False) -> dict:
    """The table for one model as a dict (keys float32/int8/ort_int8/orb -> rep_i, ..., cor_v).

    ``int8``: None (no int8 row), a QDQ .onnx path, a calibration folder, or a
    ``(qgraph, params)`` pair already quantized. ``threshold``: 0.005, 0.1, 0.3,
    any value in [0, 1] or "adaptive". ``bootstrap_seed`` seeds the intervals.
    ``noise_floor`` adds the float32_dither row.
    """
    optional_import("cv2", "eval", "the evaluation (warps, homographies, ORB)")
    ds = _as_dataset(dataset)
    thr = parse_threshold(threshold)
    _check_int8_source(int8)
    say = progress or (lambda _msg: None)
    seed = bootstrap_seed
    model = OrtModel(model_path, input_shapes, heatmap_output, desc_output)
    result: dict = {"model": Path(model_path).name, "dataset": ds.name,
                    "pairs": {ILLUMINATION: ds.count(ILLUMINATION), VIEWPOINT: ds.count(VIEWPOINT)},
                    "threshold": thr, "input": [model.channels, *model.size],
                    "adaptive_source": _adaptive_source(thr, model), "bootstrap_seed": seed}
    say("float32 (onnxruntime)")
    fp = run_models(ds, model.size, model, thr, model.metadata_threshold)
    result["float32"] = _row(fp, details, seed)
    result["layout"] = {"heatmap": model.layout.heatmap, "heatmap_kind": model.layout.heatmap_kind,
                        "descriptors": model.layout.descriptors, "cell": model.layout.cell,
                        "family": model.layout.family}
    if noise_floor:
        say("float32 on inputs dithered by one grey level (onnxruntime)")
        run = run_models(ds, model.size, Dithered(model), thr, model.metadata_threshold)
        result["float32_dither"] = _row(run, details, seed)
        compare_rows(result["float32_dither"], run, fp, result["float32"], seed)
    if int8 is not None:
        say("int8 (gideon-deploy interpreter)")
        run, source = _int8_run(model_path, model, ds, int8, thr, input_shapes)
        result["int8"] = _row(run, details, seed)
        result["int8"]["source"] = source
        compare_rows(result["int8"], run, fp, result["float32"], seed)
    if ort_int8:
        say("int8 (onnxruntime quantize_static)")
        source = calib or (int8 if _is_dir(int8) else None) or default_calibration()
        qmodel = OrtModel(ort_quantize(model_path, source, input_shapes), input_shapes,
                          layout=model.layout)
        run = run_models(ds, model.size, qmodel, thr, model.metadata_threshold)
        result["ort_int8"] = _row(run, details, seed)
        compare_rows(result["ort_int8"], run, fp, result["float32"], seed)
        result["ort_int8"]["calibration"] = str(source)
    if orb:
        say("ORB (OpenCV)")
        result["orb"] = _row(run_detector(ds, model.size, OrbDetector()), details, seed)
    return result


def _check_int8_source(int8: Any) -> None:
    if int8 is None or (isinstance(int8, tuple) and len(int8) == 2):
        return
    path = Path(int8)
    if not (path.is_dir() or (path.is_file() and path.suffix.lower() == ".onnx")):
        raise BadInputError(f"--int8 {int8}: expected a QDQ .onnx file or a folder of calibration images")


def _is_dir(x: Any) -> bool:
    return isinstance(x, (str, Path)) and Path(x).is_dir()


def _adaptive_source(thr, model: OrtModel) -> str | None:
    if thr != "adaptive":
        return None
    if model.metadata_threshold is not None:
        return f"metadata adaptive_threshold={model.metadata_threshold}"
    return "per-sequence EMA of the top-pixel mean"


def _int8_run(model_path, model: OrtModel, ds: Dataset, int8: Any, thr, input_shapes) -> tuple[Run, str]:
    from .int8 import Int8Model, load_int8

    if isinstance(int8, tuple) and len(int8) == 2:
        qgraph, params = int8
        source = "given (qgraph, params)"
    else:
        qgraph, params = load_int8(model_path, int8, input_shapes)
        source = str(int8)
    extractor = Int8Model(qgraph, params, model.channels, model.size, model.layout)
    return run_models(ds, model.size, extractor, thr, model.metadata_threshold), source


ROWS = (("float32", "float32"), ("float32_dither", "f32 +-1 grey"), ("int8", "int8"), ("ort_int8", "ort-int8"),
        ("orb", "ORB"))


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _fmt_ci(ci) -> str:
    return "" if ci is None else f" [{ci[0]:.3f},{ci[1]:.3f}]"


def _fmt_change(row: dict, key: str) -> str:
    d, ci = row["delta_pct"].get(key), row.get("delta_ci_pct", {}).get(key)
    if d is None:
        return "-"
    return f"{d:+.1f}%" + ("" if ci is None else f" [{ci[0]:+.1f},{ci[1]:+.1f}]")


def _metric_lines(result: dict, rows: list[tuple[str, str]]) -> list[str]:
    width = 22
    head = f"{'':8s}" + "".join(f"{label:>{width}s}" for _, label in rows)
    quant = [(k, label) for k, label in rows if "delta_pct" in result[k]]
    head += "".join(f"{'change ' + label:>{width}s}" for _, label in quant)
    lines = [head]
    for kind_key, kind_label in (("i", "I"), ("v", "V")):
        for name in PAIR_FIGURES:
            key = f"{name}_{kind_key}"
            cells = [f"{_fmt(result[k].get(key)) + _fmt_ci(result[k]['ci'].get(key)):>{width}s}" for k, _ in rows]
            cells += [f"{_fmt_change(result[k], key):>{width}s}" for k, _ in quant]
            lines.append(f"{LABELS[name] + '(' + kind_label + ')':8s}" + "".join(cells))
    return lines


def format_table(result: dict) -> str:
    """The figures (Rep, MMA@1/2/3, MS, Cor per kind) with 95 % intervals, one column per row."""
    p = result["pairs"]
    rows = [(k, label) for k, label in ROWS if result.get(k) is not None]
    lines = [f"model {result['model']}  input {'x'.join(map(str, result['input']))}  "
             f"family {result['layout']['family']}",
             f"dataset {result['dataset']}: {p[ILLUMINATION]} illumination, {p[VIEWPOINT]} viewpoint pairs; "
             f"threshold {result['threshold']}"
             + (f" ({result['adaptive_source']})" if result.get("adaptive_source") else "")
             + "; [95 % interval, sequences resampled]"]
    lines += _metric_lines(result, rows)
    for k, label in rows:
        row = result[k]
        spread = (f"desc std {row['desc_std']:.4f} (ratio {row['desc_std_ratio']:.3f})" if "desc_std" in row
                  else "desc std -")
        extra = ""
        a = row.get("agreement")
        if a and a["keypoints"] is not None:
            extra = (f"; agreement with float32: keypoints {a['keypoints']:.3f}{_fmt_ci(a['keypoints_ci'])}"
                     + (f", matches {a['matches']:.3f}{_fmt_ci(a['matches_ci'])}" if a["matches"] is not None else ""))
        lines.append(f"{label}: {spread}, {row['ms_per_frame']:.1f} ms/frame{extra}")
    return "\n".join(lines)
