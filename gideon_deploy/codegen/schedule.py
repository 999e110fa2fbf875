"""The banded schedule of a tiled segment, as kernel calls on rolling line buffers.

It replays the planner's simulation (plan/tiling.py, ``plan_segment``) exactly: in band
i of N every segment output T advances to row ceil(i * H_T / N); walking the ops
backwards, each op computes the rows [done, need) its consumers still lack. The ops
then run forwards on those row ranges. Intermediate tensors live in their line buffers
``<t>@rows`` of ``rows(t)`` rows, addressed modulo rows(t) by the kernels; segment
inputs and outputs are whole tensors (rows = height, so the modulo is the identity).
"""
from __future__ import annotations

from typing import Any, Mapping

from ..errors import UnsupportedModelError
from ..ir import Graph
from ..plan.tiling import row_map
from .bindings import Call


def band_ranges(g: Graph, seg: Any) -> list[list[tuple[str, int, int]]]:
    """Per band, the (op, row_begin, row_end) to run, in forward order."""
    oplist = [g.op(o) for o in seg.ops]
    produced = {op.outputs[0] for op in oplist}
    maps = {op.name: row_map(g, op) for op in oplist}
    height = {t: g.tensor(t).shape[2] for t in produced}
    done = {t: 0 for t in produced}
    bands = []
    for i in range(1, seg.bands + 1):
        need_hi = {t: 0 for t in produced}
        for t in seg.outputs:
            need_hi[t] = max(done[t], -(-i * height[t] // seg.bands))
        runs = []
        for op in reversed(oplist):
            t = op.outputs[0]
            hi = min(max(need_hi[t], done[t]), height[t])
            if hi <= done[t]:
                continue
            for src in maps[op.name].rows_in:
                _, hi_in = maps[op.name].window(done[t], hi)
                if src in produced:
                    need_hi[src] = max(need_hi[src], hi_in)
            runs.append((op.name, done[t], hi))
            done[t] = hi
        bands.append(runs[::-1])
    return bands


def band_schedule(g: Graph, seg: Any, calls: Mapping[str, list[Call]], slots: Mapping[str, Any]) -> list[str]:
    """C lines running ``seg`` band by band."""
    from .emit import resolve

    def buffer(t: str) -> tuple[str, int]:
        if t in seg.rows:
            return slots[f"{t}@rows"].cid, int(seg.rows[t])
        return slots[t].cid, g.tensor(t).shape[2]

    lines = []
    for i, runs in enumerate(band_ranges(g, seg)):
        lines.append(f"/* band {i + 1}/{seg.bands} */")
        for name, r0, r1 in runs:
            op_calls = calls[name]
            if len(op_calls) != 1 or not op_calls[0].banded:
                raise UnsupportedModelError(
                    f"op {name!r} ({g.op(name).kind}) is in tiled segment {seg.name!r} but its C kernel "
                    "runs on whole tensors only; plan without tiling (--tile off) for now")
            c = op_calls[0]
            op = g.op(name)
            src, in_rows = buffer(c.reads[0])
            dst, out_rows = buffer(op.outputs[0])
            ins = [src if n == c.reads[0] else "NULL" for n in op.inputs]
            band = f"&(const gd_band_t){{{r0}, {r1}, {in_rows}, {out_rows}}}"
            lines.append(resolve(c, g, ins, [dst], band))
    return lines
