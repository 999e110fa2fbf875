"""One scheduling decision: the steps (ops and segments), their buffers and the lowest-peak order.

``Schedule(graph, segments, align, beam, inplace, elementwise)`` builds the steps
(one per op, or one per tiled/streamed segment), shares buffers (views, in-place
concat inputs when ``inplace``, in-place element-wise ops when ``elementwise``:
plan/inplace.py), gives a step whose kernels need working memory (``scratch``:
op -> bytes, from the code generator's back end, e.g. CMSIS-NN's im2col buffers)
one buffer ``<step>@scratch`` of the largest need of its ops (the calls of a step
run one after the other and keep nothing there), alive during that step only, sizes
every buffer (aligned; a segment's intermediates are rolling line buffers),
chooses the order (order.py) and computes the lifetimes and the peak of the
sum of live sizes (the lower bound of any placement of that schedule).
``best_schedule`` keeps in-place concatenation only when it lowers the peak
(reserving the output early can cost more).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Mapping, Sequence

from ..ir import Graph
from .inplace import find_inplace_concats, find_inplace_elementwise
from .liveness import compute_lifetimes, find_views, op_steps
from .memory import align_up, lower_bound
from .order import choose_order
from .tiling import segment_sizes
from .types import Segment, Step


class Schedule:
    """Steps, buffer sizes and the chosen order for one tiling decision."""

    def __init__(self, graph: Graph, segments: Sequence[Segment], align: int, beam: int | None,
                 inplace: bool = True, elementwise: bool = True, scratch: Mapping[str, int] | None = None,
                 share_io: bool = True):
        self.graph, self.segments, self.share_io = graph, tuple(segments), share_io
        self.scratch = dict(scratch or {})
        self.root = find_views(graph)
        self.offsets: dict[str, int] = {}
        tiled = {o for seg in segments for o in seg.ops}
        if inplace:
            for t, (y, off) in find_inplace_concats(graph, self.root, tiled).items():
                if off % align == 0:
                    self.root[t], self.offsets[t] = y, off
        self.inplace = bool(self.offsets)
        self.overwrites = find_inplace_elementwise(graph, self.root, self.offsets, tiled) if elementwise else {}
        self.root.update(self.overwrites)
        steps = with_scratch(steps_with_segments(graph, segments), self.scratch)
        self.sizes = {b: align_up(graph.tensors[b].nbytes, align) for b in set(self.root.values())}
        self.sizes.update({b: align_up(n, align) for b, n in step_scratch(steps, self.scratch).items()})
        for seg in segments:
            for b, s in segment_sizes(seg).items():
                self.sizes[b] = align_up(s, align)
            for t in seg.rows:
                self.sizes.pop(t, None)
        result, self.given_peak = choose_order(steps, self.root, self.sizes, graph.inputs, graph.outputs, beam)
        self.steps = [steps[i] for i in result.order]
        self.exact = result.exact
        self.lifetimes = compute_lifetimes(self.steps, self.root, graph.inputs, graph.outputs, share_io)
        self.sizes = {b: s for b, s in self.sizes.items() if b in self.lifetimes}
        self.peak = lower_bound(self.sizes, self.lifetimes)

    def live_at_peak(self) -> tuple[int, set[str]]:
        best, step = -1, 0
        for k in range(len(self.steps)):
            live = sum(s for b, s in self.sizes.items() if self.lifetimes[b].start <= k <= self.lifetimes[b].end)
            if live > best:
                best, step = live, k
        return step, {b for b in self.sizes if self.lifetimes[b].start <= step <= self.lifetimes[b].end}


def steps_with_segments(graph: Graph, segments: Sequence[Segment]) -> list[Step]:
    in_seg = {o: seg for seg in segments for o in seg.ops}
    steps, emitted = [], set()
    for step in op_steps(graph):
        seg = in_seg.get(step.ops[0])
        if seg is None:
            steps.append(step)
        elif seg.name not in emitted:
            emitted.add(seg.name)
            steps.append(Step(name=seg.name, ops=seg.ops, reads=seg.inputs, writes=seg.outputs,
                              scratch=tuple(sorted(segment_sizes(seg)))))
    return topological(steps)


def step_scratch(steps: Sequence[Step], scratch: Mapping[str, int]) -> dict[str, int]:
    """``<step>@scratch`` -> bytes: the largest kernel scratch of the step's ops (steps that need any)."""
    need = {f"{s.name}@scratch": max((scratch.get(o, 0) for o in s.ops), default=0) for s in steps}
    return {b: n for b, n in need.items() if n}


def with_scratch(steps: list[Step], scratch: Mapping[str, int]) -> list[Step]:
    """Each step with its kernel scratch buffer (alive during that step only)."""
    need = step_scratch(steps, scratch)
    return [replace(s, scratch=s.scratch + (f"{s.name}@scratch",)) if f"{s.name}@scratch" in need else s
            for s in steps]


def topological(steps: list[Step]) -> list[Step]:
    """A topological order of the steps, as close to the given one as the dependencies allow."""
    writer = {t: i for i, s in enumerate(steps) for t in s.writes}
    deps = [{writer[t] for t in s.reads if t in writer and writer[t] != i} for i, s in enumerate(steps)]
    done, out = set(), []
    while len(out) < len(steps):
        for i, s in enumerate(steps):
            if i not in done and deps[i] <= done:
                done.add(i)
                out.append(s)
                break
    return out


def best_schedule(graph: Graph, segments: Sequence[Segment], align: int, beam: int | None,
                  scratch: Mapping[str, int] | None = None, share_io: bool = True) -> Schedule:
    """With in-place concat inputs when that lowers the peak, else without."""
    first = Schedule(graph, segments, align, beam, True, scratch=scratch, share_io=share_io)
    if not first.inplace:
        return first
    return min((first, Schedule(graph, segments, align, beam, False, scratch=scratch, share_io=share_io)),
               key=lambda s: (s.peak, not s.inplace))
