"""The memory/latency frontier of the candidate plans (``plan --pareto``).

The candidates are the planner's (planner.Planner.candidates without a
budget: the default plan, the untiled one, every point of the band-raising
walk down to the smallest peak it reaches, every region tiled). Each is
priced by ``price`` (the latency model, passed in: plan/ never imports
cost/). A point is on the frontier when no other point has an activation
peak at most as high and a latency strictly lower (Pareto): going down the
list, memory falls and latency rises. Per point: activation peak (summed
over pools), predicted latency, spilled bytes, the segments with their bands
and whether they stream, and the recomputed MACs.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ..ir import Graph
from ..target import Target, format_size
from .planner import Planner
from .types import Plan


@dataclass(frozen=True)
class FrontierPoint:
    peak_bytes: int
    latency_ms: float
    spilled_bytes: int
    segments: tuple[tuple[str, int, int, bool], ...]   # (name, bands, ops, streamed)
    extra_macs: int
    plan: Plan = field(compare=False, repr=False)

    @property
    def label(self) -> str:
        if not self.segments:
            return "untiled"
        return ", ".join(f"{name}: {n} ops {'streamed' if streamed else f'in {bands} bands'}"
                         for name, bands, n, streamed in self.segments)


def point_of(plan: Plan, latency_ms: float) -> FrontierPoint:
    segs = tuple((s.name, s.bands, len(s.ops), s.streamed) for s in plan.segments)
    return FrontierPoint(plan.activations_peak_bytes, latency_ms, plan.spilled_bytes, segs,
                         sum(s.extra_macs for s in plan.segments), plan)


def pareto(points: list[FrontierPoint]) -> list[FrontierPoint]:
    """The points no other beats on both peak and latency, by falling peak (rising latency)."""
    best: list[FrontierPoint] = []
    for p in sorted(points, key=lambda q: (q.latency_ms, q.peak_bytes, q.label)):
        if not best or p.peak_bytes < best[-1].peak_bytes:
            best.append(p)
    return best


def plan_frontier(graph: Graph, target: Target, price: Callable[[Plan], float], tile: str = "auto",
                  beam: int | None = None, scratch: Mapping[str, int] | None = None,
                  share_io: bool = True) -> list[FrontierPoint]:
    plans = Planner(graph, target, beam, scratch=scratch, share_io=share_io).candidates(tile)
    return pareto([point_of(p, float(price(p))) for p in plans])


def frontier_to_json(points: list[FrontierPoint]) -> list[dict[str, Any]]:
    return [{"activations_peak_bytes": p.peak_bytes, "latency_ms": round(p.latency_ms, 6),
             "spilled_bytes": p.spilled_bytes, "extra_macs": p.extra_macs,
             "segments": [{"name": n, "bands": b, "ops": k, "streamed": s} for n, b, k, s in p.segments]}
            for p in points]


def format_frontier(points: list[FrontierPoint], chosen: Plan | None = None) -> str:
    lines = [f"memory/latency frontier ({len(points)} points; * = the plan above)",
             f"  {'peak B':>12} {'peak':>10} {'latency ms':>11} {'vs fastest':>10} {'recompute MACs':>15}  segments"]
    fastest = min((p.latency_ms for p in points), default=0.0)
    for p in points:
        mark = "*" if chosen is not None and p.peak_bytes == chosen.activations_peak_bytes \
            and p.segments == tuple((s.name, s.bands, len(s.ops), s.streamed) for s in chosen.segments) else " "
        spill = f" ({format_size(p.spilled_bytes)} SPILLED)" if p.spilled_bytes else ""
        lines.append(f"{mark} {p.peak_bytes:>12,} {format_size(p.peak_bytes):>10} {p.latency_ms:>11.3f} "
                     f"{p.latency_ms / fastest - 1 if fastest else 0:>+10.1%} {p.extra_macs:>15,}  {p.label}{spill}")
    return "\n".join(lines) + "\n"
