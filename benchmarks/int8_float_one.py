"""Which tensor's int8 grid costs Gideon's keypoint agreement: everything int8 but one tensor (docs/quantization.md).

    python benchmarks/int8_float_one.py [--model PATH] [--photos 16] [--observer minmax] [--threshold model]
                                        [--calib DIR] [--json OUT.json]

The model is folded, calibrated and quantized as `compile` does (quant.prefold,
quant.calibrate, quant.quantize_graph with the Softmax input cut) and exported
as QDQ (quant.qdq.export_qdq). onnxruntime's QDQ reference
(frontend.ort_sessions, optimizations off) runs it as the ONNX definitions say:
every op in float32 on dequantized inputs, every activation rounded to its int8
grid. That is our interpreter's arithmetic up to its integer requantization
(at most 1 LSB per tensor, docs/quantization.md), close enough to attribute
the loss. Variants, each against float32 on the same frames:

- ``all int8``: the QDQ model as exported;
- ``float activations`` / ``float weights``: every activation Q/DQ pair
  removed / every quantized constant replaced by the folded float constant;
- ``float <tensor>``: one activation's Q/DQ pair removed (its consumers read
  the float value), for every quantized activation that is not a graph input
  or output.

Frames and figures as benchmarks/detector_head.py: the synthetic pairs of
--photos photos (never calibrated on), best 1000 detections, NMS 4, border 4,
at --threshold ("model": the metadata threshold), keypoint agreement within 1 px.
Prints a markdown table, the tensors sorted by the agreement they give back.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from detector_head import folded, frame_figures, frames_of, model_path, quantize  # noqa: E402

from gideon_deploy.eval.runners import OrtModel  # noqa: E402
from gideon_deploy.paths import shared_dir  # noqa: E402

SHARED = shared_dir()


def quantized(path: Path, calib: Path, observer: str):
    """(folded float graph, quantized graph, QDQ ModelProto): detector_head's "cut" grid."""
    from gideon_deploy.quant.qdq import export_qdq

    graph = folded(path)
    qgraph, _ = quantize(path, calib, observer, "cut", graph)
    return graph, qgraph, export_qdq(qgraph)


def float_activation(model, names: set[str]):
    """A copy of the QDQ model with the Q/DQ pairs of activations ``names`` removed."""
    import onnx

    m = onnx.ModelProto()
    m.CopyFrom(model)
    g = m.graph
    drop = {n + "__q" for n in names} | {n + "__dq" for n in names}
    keep = [node for node in g.node if not (node.op_type in ("QuantizeLinear", "DequantizeLinear")
                                            and node.output[0] in drop)]
    for node in keep:
        for i, x in enumerate(node.input):
            if x.endswith("__dq") and x[:-4] in names:
                node.input[i] = x[:-4]
    del g.node[:]
    g.node.extend(keep)
    return m


def float_weights(model, graph):
    """A copy of the QDQ model whose dequantized constants are the folded graph's float constants."""
    import onnx
    from onnx import numpy_helper

    m = onnx.ModelProto()
    m.CopyFrom(model)
    g = m.graph
    keep, inits = [], []
    for node in g.node:
        name = node.output[0]
        t = graph.tensors.get(name)
        if node.op_type == "DequantizeLinear" and node.input[0] == name + "__q" and t is not None \
                and t.is_const and np.asarray(t.data).dtype.kind == "f":
            inits.append(numpy_helper.from_array(np.asarray(t.data, np.float32), name))
            continue
        keep.append(node)
    del g.node[:]
    g.node.extend(keep)
    g.initializer.extend(inits)
    return m


def agreement(model_bytes: bytes, imgs, floats, threshold: float) -> dict:
    run = OrtModel(model_bytes, mode="reference")
    figs = [frame_figures(f, run(img).scores, threshold) for f, img in zip(floats, imgs)]
    agree = [g["agree"] for g in figs if g["agree"] is not None]
    return {"agreement": float(np.mean(agree)) if agree else None,
            "exact": float(np.mean([g["exact"] for g in figs if g["exact"] is not None] or [0])),
            "points": float(np.mean([g["n"] for g in figs]))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, help="default: the bundled Gideon")
    ap.add_argument("--photos", type=int, default=16)
    ap.add_argument("--observer", default="minmax")
    ap.add_argument("--threshold", default="model")
    ap.add_argument("--calib", type=Path, default=SHARED / "images" / "calib")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    path = args.model or model_path("gideon", Path("."))
    ref = OrtModel(path)
    t = ref.metadata_threshold if args.threshold == "model" else float(args.threshold)
    imgs = frames_of(args.photos, Path("."), ref.size)
    floats = [ref(img).scores for img in imgs]
    start = time.perf_counter()
    graph, qgraph, qdq = quantized(path, args.calib, args.observer)
    acts = sorted(n for n, x in qgraph.tensors.items() if not x.is_const and x.quant is not None
                  and n not in qgraph.inputs and n not in qgraph.outputs)
    rows = [{"variant": "all int8", **agreement(qdq.SerializeToString(), imgs, floats, t)},
            {"variant": "float activations", **agreement(float_activation(qdq, set(acts)).SerializeToString(),
                                                         imgs, floats, t)},
            {"variant": "float weights", **agreement(float_weights(qdq, graph).SerializeToString(),
                                                     imgs, floats, t)}]
    for r in rows:
        print(json.dumps(r), file=sys.stderr, flush=True)
    for name in acts:
        rows.append({"variant": f"float {name}", **agreement(float_activation(qdq, {name}).SerializeToString(),
                                                               imgs, floats, t)})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    base = rows[0]["agreement"]
    print(f"{path.name}, {args.observer}, threshold {t:.4g}, {len(imgs)} frames, "
          f"{time.perf_counter() - start:.0f} s\n")
    print("| variant | agreement (1 px) | gain | same pixel | points |")
    print("|---|---:|---:|---:|---:|")
    for r in rows[:3] + sorted(rows[3:], key=lambda r: -(r["agreement"] or 0)):
        print(f"| {r['variant']} | {r['agreement']:.3f} | {r['agreement'] - base:+.3f} | {r['exact']:.3f} | "
              f"{r['points']:.0f} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
