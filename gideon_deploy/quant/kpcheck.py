"""Keypoint agreement of the int8 network with float32, at the C's own post-processing (compile).

The output SQNR of a probability heatmap says little about keypoints: most pixels
sit below one int8 step, and the ones that matter are the peaks. So ``compile``
also measures, on up to ``SAMPLES`` calibration inputs (the first ones, in the
calibration order), what the firmware will get:

    float32 keypoints: the folded float graph's heatmap as Q16 levels
                       (eval.keypoints.fixed_point_scores), threshold level
                       offset + ceil(t / 2^-16)
    int8 keypoints:    the int8 interpreter's heatmap, levels q + 128, threshold
                       level offset + ceil(t / scale) (codegen/postprocess.py,
                       what the C runs, bit for bit)
    both:              NMS radius r, border b, top-K (the C's GD_KP_* values);
                       for ``adaptive`` each side's own EMA over the samples

    agreement  = mean over samples of the share of int8 keypoints within 1 px of
                 a float32 keypoint (eval.agreement.keypoint_agreement)
    floor      = the same share for float32 on the sample moved by d/255,
                 d in {-1, 0, +1} per pixel (eval.perturb.dither_unit), against
                 float32: how far one grey level of input noise moves the points

A sample where the int8 side finds no keypoint is left out (as in eval). The
figures go into summary.json ``keypoints`` and the summary's "keypoints (C)" line.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..eval import keypoints as K
from ..eval.agreement import keypoint_agreement
from ..eval.perturb import dither_unit
from ..ir import Graph

SAMPLES = 8


def _float_xy(heat: np.ndarray, cfg: Mapping[str, Any], threshold, ema):
    smap = K.fixed_point_scores(np.asarray(heat, np.float64).reshape(cfg["height"], cfg["width"]))
    if cfg["adaptive"]:
        ema = K.ema_update(ema, K.top_pixel_mean(smap.levels))
        level = ema
    else:
        level = K.threshold_level(float(threshold), smap)
    kps = K.detect_keypoints(smap, level, radius=cfg["radius"], border=cfg["border"], top_k=cfg["top_k"])
    return np.stack([kps.xs, kps.ys], axis=1), ema


def keypoint_check(folded: Graph, qgraph: Graph, params: Mapping[str, Any], samples: Sequence[np.ndarray],
                   cfg: Mapping[str, Any], threshold) -> dict[str, Any]:
    """{"agreement", "floor", "samples"} for the enabled keypoint config ``cfg`` (keypoint_config)."""
    from ..codegen.postprocess import expected_keypoints
    from ..frontend import run_float
    from ..interp.int8 import quantize_array, run_int8

    name, heat = folded.inputs[0], qgraph.outputs[cfg["heat_output"]]
    agree, floor = [], []
    ema_q = ema_f = ema_d = None
    for x in samples:
        x = np.asarray(x, np.float32)
        outs = run_int8(qgraph, params, {name: quantize_array(x, qgraph.tensor(name).quant)})
        kps, _, ema_q = expected_keypoints(dict(cfg, desc_output=-1), [outs[n] for n in qgraph.outputs], ema_q)
        ref, ema_f = _float_xy(run_float(folded, {name: x}, [heat])[heat], cfg, threshold, ema_f)
        noisy, ema_d = _float_xy(run_float(folded, {name: dither_unit(x)}, [heat])[heat], cfg, threshold, ema_d)
        a = keypoint_agreement(np.stack([kps.xs, kps.ys], axis=1), ref)
        f = keypoint_agreement(noisy, ref)
        if a is not None:
            agree.append(a)
        if f is not None:
            floor.append(f)
    return {"agreement": round(float(np.mean(agree)), 4) if agree else None,
            "floor": round(float(np.mean(floor)), 4) if floor else None, "samples": len(agree)}
