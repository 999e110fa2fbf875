"""Searching the tiling and streaming decisions: which segments, how many bands.

- ``stream_stem``: the stem prefix (plan/stream.py) whose streaming gives the
  lowest peak, kept only when it lowers the peak of the given schedule.
- ``tile_trajectory``: starting untiled, repeatedly give the region at the
  peak step its next band count (2, 3, 4, 6, 9, ...); every schedule that
  lowers the peak is a point of the memory/latency trade (the frontier).
- ``tile_everything``: every region tiled at its least line-buffer memory,
  the high-resolution cut (all, or the maps >= 1/16 .. 1/2 of the largest)
  with the lowest peak (``--tile on``).
"""
from __future__ import annotations

from typing import Mapping

from ..ir import Graph
from ..target import Target
from .schedule import Schedule
from .stream import stem_candidates
from .tiling import band_candidates, find_regions, plan_segment, split_convex, worth_alone


def stream_stem(graph: Graph, target: Target, base: Schedule, align: int, beam: int | None) -> Schedule | None:
    """The schedule with the streamed stem of the lowest peak, if any is lower than ``base``'s.

    Streaming changes the memory only while the chain runs: a chain whose ops
    neither run at ``base``'s peak step nor have an output live there cannot
    lower the peak, and is not planned (each try is an order search).
    """
    best = None
    step, live = base.live_at_peak()
    running = set(base.steps[step].ops)
    for segments in stem_candidates(graph, target):
        ops = segments[0].ops
        if not running & set(ops) and not {base.root.get(graph.op(o).outputs[0]) for o in ops[:-1]} & live:
            continue
        s = Schedule(graph, list(base.segments) + segments, align, beam, base.inplace, scratch=base.scratch,
                     share_io=base.share_io)
        if s.peak < (best or base).peak:
            best = s
    return best


def tile_everything(graph: Graph, align: int, beam: int | None, inplace: bool,
                    scratch: Mapping[str, int] | None = None, share_io: bool = True) -> Schedule:
    """Tile the high-resolution part of every region; the cut giving the lowest peak wins.

    A cut keeps the ops whose output is at least a fraction (all, 1/16, 1/8, 1/4,
    1/2) of the region's largest map: tiling the small maps at the end of a
    network can cost more line buffers than the whole maps it saves.
    """
    regions = find_regions(graph)
    best = None
    for frac in (0.0, 1 / 16, 1 / 8, 1 / 4, 1 / 2):
        segments = []
        for k, ops in enumerate(regions):
            top = max(graph.tensors[graph.op(o).outputs[0]].nbytes for o in ops)
            keep = [o for o in ops if graph.tensors[graph.op(o).outputs[0]].nbytes >= frac * top]
            for j, piece in enumerate(split_convex(graph, keep)):
                if len(piece) > 1 or worth_alone(graph, piece):
                    segments.append(min((plan_segment(graph, piece, n, f"segment{k}_{j}")
                                         for n in band_candidates(graph, piece)),
                                        key=lambda seg: (seg.line_buffer_bytes(), seg.bands)))
        schedule = Schedule(graph, segments, align, beam, inplace, scratch=scratch, share_io=share_io)
        if best is None or schedule.peak < best.peak:
            best = schedule
    return best


def tile_until_fits(graph: Graph, untiled: Schedule, capacity: int, align: int,
                    beam: int | None) -> Schedule:
    """The lowest-peak schedule of the band-raising walk that stops once the peak fits ``capacity``."""
    return min(tile_trajectory(graph, untiled, capacity, align, beam), key=lambda s: s.peak)


def tile_trajectory(graph: Graph, untiled: Schedule, capacity: int, align: int, beam: int | None,
                    extra: int = 0) -> list[Schedule]:
    """The schedules of the walk that raises the bands of the region at the peak step (2, 3, 4, 6, ...).

    Each step tiles the region running (or owning most bytes) at the peak step
    with its next band count. Returned: the untiled schedule and every schedule
    that lowered the best peak so far, until a peak fits ``capacity``, then
    ``extra`` more steps (their latency may still be lower), at most 64 steps.
    """
    regions = {f"segment{k}": ops for k, ops in enumerate(find_regions(graph))}
    owner = {graph.op(o).outputs[0]: name for name, ops in regions.items() for o in ops}
    bands: dict[str, int] = {}
    visited, best, current, after = [untiled], untiled, untiled, 0
    for _ in range(64):
        if best.peak <= capacity:
            if after >= extra:
                break
            after += 1
        name = region_at(current, owner)
        if name is None:
            break
        options = [n for n in band_candidates(graph, regions[name]) if n > bands.get(name, 1)]
        if not options:
            break
        bands[name] = options[0]
        segments = [plan_segment(graph, regions[r], n, r) for r, n in sorted(bands.items())]
        current = Schedule(graph, segments, align, beam, untiled.inplace, scratch=untiled.scratch,
                           share_io=untiled.share_io)
        if current.peak < best.peak:
            best = current
            visited.append(current)
    return visited


def region_at(schedule: Schedule, owner: dict[str, str]) -> str | None:
    """The region running at the peak step, else the one owning most bytes live there."""
    step, live = schedule.live_at_peak()
    running = schedule.steps[step].name
    if running in set(owner.values()):
        return running
    share: dict[str, int] = {}
    for b in live:
        name = owner.get(b.split("@rows")[0])
        if name is not None:
            share[name] = share.get(name, 0) + schedule.sizes[b]
    op_owner = owner.get(schedule.graph.op(schedule.steps[step].ops[0]).outputs[0])
    if op_owner is not None:
        share[op_owner] = share.get(op_owner, 0) + (1 << 40)
    return max(share, key=lambda n: (share[n], n)) if share else None
