"""Run a plan's schedule on the int8 interpreter, band by band for tiled segments.

Untiled steps call ``interp.int8.run_op`` on whole tensors. A tiled segment
follows ``tiling.band_schedule``: each (op, r0, r1) gathers the input rows its
window needs, from whole tensors or from the rolling line buffers (row r at
r mod rows, as the C kernels address them), pads only the real image border
(``run_op(..., pads=...)``) and writes rows r0..r1-1 of its output. Reading a
row that the line buffer no longer holds raises InternalError, so a run also
proves the line-buffer sizes of the plan. The result must equal
``run_int8`` bit for bit.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from ..errors import InternalError
from ..interp.int8 import check_input, run_op
from ..ir import Graph
from .tiling import band_schedule, row_map
from .types import Plan, Segment


class _Rows:
    """A tensor's rows: a whole array, or a rolling line buffer of ``cap`` rows."""

    def __init__(self, shape: tuple[int, ...], dtype: str, cap: int | None):
        self.height = shape[2]
        self.cap = cap or shape[2]
        self.data = np.zeros((shape[0], shape[1], self.cap, shape[3]), dtype=dtype)
        self.written = 0

    def read(self, lo: int, hi: int, who: str) -> np.ndarray:
        if hi > self.written or lo < self.written - self.cap:
            raise InternalError(f"{who}: rows [{lo}, {hi}) are not in the line buffer "
                                f"(holds [{max(self.written - self.cap, 0)}, {self.written}))")
        return self.data[:, :, [r % self.cap for r in range(lo, hi)], :]

    def write(self, r0: int, rows: np.ndarray) -> None:
        if r0 != self.written:
            raise InternalError(f"rows written out of order: {r0} after {self.written}")
        for k in range(rows.shape[2]):
            self.data[:, :, (r0 + k) % self.cap, :] = rows[:, :, k, :]
        self.written = r0 + rows.shape[2]

    def whole(self) -> np.ndarray:
        if self.cap != self.height or self.written != self.height:
            raise InternalError("a line buffer was asked for its whole tensor")
        return self.data


def run_planned(qgraph: Graph, params: Mapping[str, Any], plan: Plan,
                inputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The graph outputs computed in the plan's order, tiled segments band by band."""
    arrays = {name: check_input(qgraph, name, inputs) for name in qgraph.inputs}
    segments = {s.name: s for s in plan.segments}
    for step in plan.steps:
        if step.name in segments:
            arrays.update(_run_segment(qgraph, params, segments[step.name], arrays))
        else:
            for name in step.ops:
                op = qgraph.op(name)
                arrays.update(run_op(qgraph, op, params[name], arrays))
    out = {}
    for name in qgraph.outputs:
        out[name] = arrays[name] if name in arrays else np.asarray(qgraph.tensors[name].data)
    return out


def _run_segment(g: Graph, params: Mapping[str, Any], seg: Segment,
                 arrays: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    rows: dict[str, _Rows] = {}
    for name in seg.ops:
        t = g.op(name).outputs[0]
        rows[t] = _Rows(g.tensors[t].shape, g.tensors[t].dtype, seg.rows.get(t))
    for work in band_schedule(g, list(seg.ops), seg.bands):
        for op_name, r0, r1 in work:
            op = g.op(op_name)
            m = row_map(g, op)
            lo, hi = m.window(r0, r1)
            local = dict(arrays)
            for src in m.rows_in:
                local[src] = rows[src].read(lo, hi, op_name) if src in rows else arrays[src][:, :, lo:hi, :]
            for src in op.inputs:
                if src in rows and src not in m.rows_in:
                    local[src] = rows[src].whole()
            p, pads = params[op_name], None
            if m.kind == "window":
                top = r0 * m.stride - m.pad_top
                bottom = (r1 - 1) * m.stride - m.pad_top + (m.kernel - 1) * m.dilation + 1
                top, bottom = max(0, -top), max(0, bottom - m.in_height)
                if op.kind == "Pad":   # the band pads only the real border: rewrite the pads of its params
                    a = p.pads
                    p = dataclasses.replace(p, pads=(a[0], a[1], top, a[3], a[4], a[5], bottom, a[7]))
                else:
                    a = op.attrs.get("pads", (0, 0, 0, 0))
                    pads = (top, int(a[1]), bottom, int(a[3]))
            y = run_op(g, op, p, local, pads=pads)[op.outputs[0]]
            first = lo * m.block if m.kind == "depth_to_space" else r0
            y = y[:, :, r0 - first:r1 - first, :]
            if y.shape[2] != r1 - r0:
                raise InternalError(f"{op_name}: computed {y.shape[2]} rows for band [{r0}, {r1})")
            rows[op.outputs[0]].write(r0, y)
    return {t: rows[t].whole() for t in seg.outputs}
