"""Plan a graph on a target: order, tiling and streaming, placement of activations and weights.

1. Steps: one per op, or one per tiled/streamed segment plus the other ops;
   buffers shared by views and in-place ops (schedule.py, inplace.py).
2. Order: the lowest-peak order (order.py), reported against the model's own.
3. Placement: activation buffers into the target's pools, on chip first
   (assemble.py); weights above them or in flash. Kernel scratch (``scratch``:
   op -> bytes from the code generator's back end) is one buffer
   ``<step>@scratch`` per step that needs any, placed like the others (schedule.py).
4. Which segments (search.py), ``tile=``:
   - ``"off"``: none (no tiling, no streaming).
   - ``"on"``: the high-resolution part of every region tiled at its least
     line-buffer memory, even where that costs more than the untiled plan.
   - ``"auto"`` without a budget: the untiled schedule, with the stem streamed
     when that lowers the peak (free in the latency model: stream.py); tiled
     only when that does not fit the on-chip activation pool: the region at
     the peak step gets more and more bands until the schedule fits, first
     aiming to leave room for the weights on chip too; when nothing fits, the
     candidate with the fewest spilled bytes wins.
   - ``"auto"`` with ``max_activations=X``: among the candidate plans (the
     default ones, then the band-raising walk down to X and a few steps past
     it, and every region tiled) those with an activation peak <= X; the one
     ``price(plan)`` (the latency model, passed in by the pipeline: plan/
     never imports cost/) finds fastest wins. No candidate meets X:
     BudgetExceededError (exit 5) naming the smallest peak found.
   With a budget, ``"off"`` and ``"on"`` have one candidate each, checked against X.
"""
from __future__ import annotations

from typing import Callable, Mapping

from ..errors import BadInputError, BudgetExceededError
from ..ir import Graph
from ..target import Target, format_size
from .assemble import assemble_plan, weight_tensors
from .schedule import Schedule, best_schedule
from .search import stream_stem, tile_everything, tile_trajectory, tile_until_fits
from .types import Plan

TILE_MODES = ("auto", "off", "on")
Price = Callable[[Plan], float]


class Planner:
    """The inputs every decision shares: graph, target, alignment, order beam, weights policy."""

    def __init__(self, graph: Graph, target: Target, beam: int | None = None, weights_policy: str | None = None,
                 scratch: Mapping[str, int] | None = None, share_io: bool = True):
        self.graph, self.target, self.beam = graph, target, beam
        self.primary = target.activation_pools()[0]
        self.align = self.primary.alignment
        self.policy = weights_policy or target.weights_policy
        self.untiled = best_schedule(graph, (), self.align, beam, scratch, share_io)

    def plan(self, s: Schedule, tile: str) -> Plan:
        return assemble_plan(self.graph, self.target, s, self.untiled, tile, self.policy)

    def base(self) -> Schedule:
        """The untiled schedule with the stem streamed when that lowers the peak."""
        return stream_stem(self.graph, self.target, self.untiled, self.align, self.beam) or self.untiled

    def everything(self) -> Schedule:
        return tile_everything(self.graph, self.align, self.beam, self.untiled.inplace, self.untiled.scratch,
                               self.untiled.share_io)

    def default(self, tile: str) -> Plan:
        if tile == "off":
            return self.plan(self.untiled, tile)
        if tile == "on":
            return self.plan(self.everything(), tile)
        base = self.base()
        if base.peak <= self.primary.size:
            return self.plan(base, tile)
        wbytes = sum(weight_tensors(self.graph).values())
        goals = [self.primary.size - wbytes] if self.policy == "sram-if-room" and wbytes < self.primary.size // 2 else []
        for goal in goals + [self.primary.size]:
            schedule = tile_until_fits(self.graph, self.untiled, goal, self.align, self.beam)
            if schedule.peak <= goal:
                return self.plan(schedule, tile)
        plans = self.plans((schedule, self.everything(), base), tile)   # the least spilled bytes win
        return min(plans, key=lambda p: (p.spilled_bytes, p.activations_peak_bytes, len(p.segments)))

    def plans(self, schedules, tile: str) -> list[Plan]:
        """The plans of the schedules that fit the target's pools at all (assemble.check_fits);
        none does: the error of the first."""
        plans, first = [], None
        for s in schedules:
            try:
                plans.append(self.plan(s, tile))
            except BudgetExceededError as exc:
                first = first or exc
        if not plans:
            raise first
        return plans

    def candidates(self, tile: str, budget: int | None = None) -> list[Plan]:
        """The plans a budget or the frontier chooses from (see the module docstring)."""
        if tile == "off":
            return [self.plan(self.untiled, tile)]
        if tile == "on":
            return [self.plan(self.everything(), tile)]
        base = self.base()
        found = [base] + ([self.untiled] if base is not self.untiled else [])
        if budget is None or min(s.peak for s in found) > budget:
            walk = tile_trajectory(self.graph, self.untiled, 0 if budget is None else budget,
                                   self.align, self.beam, extra=64 if budget is None else 2)
            found += [s for s in walk[1:]] + [self.everything()]
        return self.plans(found, tile)


def structural_price(plan: Plan) -> float:
    """Without a latency model: fewest re-issued epochs (bands x ops of tiled segments), then spilled bytes."""
    return sum(s.bands * len(s.ops) for s in plan.segments if not s.streamed) + plan.spilled_bytes / 2 ** 30


def plan_graph(graph: Graph, target: Target, tile: str = "auto", beam: int | None = None,
               weights_policy: str | None = None, max_activations: int | None = None,
               price: Price | None = None, scratch: Mapping[str, int] | None = None,
               share_io: bool = True) -> Plan:
    """The memory plan of a (quantized) graph on ``target`` (see the module docstring);
    ``scratch``: op -> kernel scratch bytes (the code generator's back end); ``share_io``
    False: no tensor reuses the bytes of a graph input or output (liveness.compute_lifetimes).
    The default here is True (intermediates may reuse them, as ST's internal-RAM figures count
    them; the planner tests' hand-computed peaks assume it); pipeline.plan_model, and so every
    command, defaults to False (compile --share-io), and passes it explicitly."""
    if tile not in TILE_MODES:
        raise BadInputError(f"--tile {tile!r}: choose one of {list(TILE_MODES)}")
    planner = Planner(graph, target, beam, weights_policy, scratch, share_io)
    if max_activations is None:
        return planner.default(tile)
    return choose_within(planner.candidates(tile, max_activations), max_activations, price or structural_price,
                         graph.name, tile)


def choose_within(plans: list[Plan], budget: int, price: Price, what: str, tile: str = "auto") -> Plan:
    """The fastest plan whose activation peak is at most ``budget``; exit 5 when there is none."""
    fits = [p for p in plans if p.activations_peak_bytes <= budget]
    if not fits:
        low = min(p.activations_peak_bytes for p in plans)
        raise BudgetExceededError(
            f"over budget: activations > limit {budget:,} B ({format_size(budget)}) in every plan of {what} "
            f"(--tile {tile}): the smallest activation peak found is {low:,} B ({format_size(low)}); raise the limit"
            + (", try --tile auto" if tile != "auto" else "") + " or use a smaller input")
    priced = [(price(p), p.activations_peak_bytes, i) for i, p in enumerate(fits)]
    return fits[min(priced)[2]]
