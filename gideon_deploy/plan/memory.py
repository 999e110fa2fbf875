"""Placement of buffers into memory pools (offline dynamic storage allocation).

Each buffer b has an aligned size s_b and a lifetime [start_b, end_b]. A
placement gives offsets o_b (multiples of the pool's alignment) such that two
buffers whose lifetimes overlap never overlap in memory:

    [o_a, o_a + s_a) and [o_b, o_b + s_b) disjoint whenever the lifetimes meet.

Its height is max(o_b + s_b). Every placement is at least as high as the
*lower bound* LB = max over steps of the sum of s_b live at that step.

Greedy best fit: take the buffers in some order; put each in the smallest gap
between the already-placed buffers that overlap it in time (lowest offset on a
tie), or on top of them. The placement that is optimal for DSA is reached by
"lowest feasible offset" in the order of its own offsets (each buffer lands at
or below its optimal offset, by induction), so the improvement step searches
over orders: several sorted seeds (size, area, lifetime length), then seeded
random swaps of the best order, stopping at LB or after ``budget`` tries.

``check_no_overlap`` is an independent O(n^2) test of the result.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ..errors import InternalError
from .types import Lifetime


def align_up(n: int, alignment: int) -> int:
    return -(-n // alignment) * alignment


def lower_bound(sizes: Mapping[str, int], lifetimes: Mapping[str, Lifetime]) -> int:
    events: dict[int, int] = {}
    for b, s in sizes.items():
        life = lifetimes[b]
        events[life.start] = events.get(life.start, 0) + s
        events[life.end + 1] = events.get(life.end + 1, 0) - s
    peak = running = 0
    for k in sorted(events):
        running += events[k]
        peak = max(peak, running)
    return peak


def _conflicts(names: Sequence[str], lifetimes: Mapping[str, Lifetime]) -> list[np.ndarray]:
    starts = np.array([lifetimes[b].start for b in names])
    ends = np.array([lifetimes[b].end for b in names])
    overlap = (starts[:, None] <= ends[None, :]) & (starts[None, :] <= ends[:, None])
    np.fill_diagonal(overlap, False)
    return [np.flatnonzero(row) for row in overlap]


def _greedy(order: Sequence[int], sizes: Sequence[int], conflicts: Sequence[np.ndarray],
            alignment: int) -> tuple[list[int], int]:
    offsets = [-1] * len(sizes)
    height = 0
    for i in order:
        size = sizes[i]
        busy = sorted((offsets[j], offsets[j] + sizes[j]) for j in conflicts[i] if offsets[j] >= 0)
        best, best_gap, cursor = None, None, 0
        for lo, hi in busy:
            if lo - cursor >= size and (best_gap is None or lo - cursor < best_gap):
                best, best_gap = cursor, lo - cursor
            cursor = max(cursor, align_up(hi, alignment))
        offsets[i] = cursor if best is None else best
        height = max(height, offsets[i] + size)
    return offsets, height


def place(sizes: Mapping[str, int], lifetimes: Mapping[str, Lifetime], alignment: int = 1,
          budget: int = 200, seed: int = 0) -> tuple[dict[str, int], int]:
    """Offsets for every buffer (sizes already aligned) and the height of the placement."""
    names = sorted(sizes)
    if not names:
        return {}, 0
    size = [sizes[b] for b in names]
    conflicts = _conflicts(names, lifetimes)
    target = lower_bound(sizes, lifetimes)
    length = [lifetimes[b].end - lifetimes[b].start + 1 for b in names]
    seeds = [
        sorted(range(len(names)), key=lambda i: (-size[i], -length[i], names[i])),
        sorted(range(len(names)), key=lambda i: (-size[i] * length[i], names[i])),
        sorted(range(len(names)), key=lambda i: (-length[i], -size[i], names[i])),
        sorted(range(len(names)), key=lambda i: (lifetimes[names[i]].start, -size[i], names[i])),
    ]
    best_order, best = None, None
    for order in seeds:
        offsets, height = _greedy(order, size, conflicts, alignment)
        if best is None or height < best[1]:
            best_order, best = order, (offsets, height)
        if height <= target:
            break
    rng = np.random.default_rng(seed)
    tries = 0
    while best[1] > target and tries < budget and len(names) > 1:
        tries += 1
        order = list(best_order)
        for _ in range(int(rng.integers(1, 4))):
            a, b = (int(x) for x in rng.integers(0, len(order), size=2))
            order[a], order[b] = order[b], order[a]
        offsets, height = _greedy(order, size, conflicts, alignment)
        if height <= best[1]:
            best_order, best = order, (offsets, height)
    offsets, height = best
    return {names[i]: offsets[i] for i in range(len(names))}, height


def check_no_overlap(sizes: Mapping[str, int], lifetimes: Mapping[str, Lifetime],
                     offsets: Mapping[str, int], capacity: int | None = None,
                     alignment: int = 1, pool: str = "") -> None:
    """Raise InternalError if two time-overlapping buffers share bytes, or one leaves the pool."""
    names = sorted(sizes)
    for b in names:
        if offsets[b] < 0 or offsets[b] % alignment:
            raise InternalError(f"buffer {b!r} in pool {pool!r} has a bad offset {offsets[b]}")
        if capacity is not None and offsets[b] + sizes[b] > capacity:
            raise InternalError(f"buffer {b!r} ends at {offsets[b] + sizes[b]}, past pool {pool!r} ({capacity} B)")
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if lifetimes[a].overlaps(lifetimes[b]) and sizes[a] and sizes[b]:
                if offsets[a] < offsets[b] + sizes[b] and offsets[b] < offsets[a] + sizes[a]:
                    raise InternalError(f"buffers {a!r} and {b!r} overlap in pool {pool!r} while both live")


def assign_pools(sizes: Mapping[str, int], lifetimes: Mapping[str, Lifetime],
                 pools: Sequence[tuple[str, int, int]], pinned: Mapping[str, str] | None = None,
                 ) -> dict[str, tuple[str, int]]:
    """Place buffers into pools tried in order [(name, capacity, alignment)], the last one unbounded.

    Everything goes to the first pool; while its placement is too high, the
    largest buffer alive where the placement overflows moves on to the next
    pool (so spill pools get as little as possible). Returns buffer -> (pool, offset).
    """
    todo = dict(sizes)
    result: dict[str, tuple[str, int]] = {}
    for k, (pool, capacity, alignment) in enumerate(pools):
        last = k == len(pools) - 1
        here = {b: align_up(s, alignment) for b, s in todo.items()}
        moved: dict[str, int] = {}
        while here:
            offsets, height = place(here, lifetimes, alignment)
            if last or height <= capacity:
                break
            over = [b for b in here if offsets[b] + here[b] > capacity]
            step = lifetimes[max(over, key=lambda b: (here[b], b))]
            live = [b for b in here if lifetimes[b].overlaps(step)]
            victim = max(live, key=lambda b: (here[b], lifetimes[b].end - lifetimes[b].start, b))
            moved[victim] = todo[victim]
            del here[victim]
        else:
            offsets = {}
        for b in here:
            result[b] = (pool, offsets[b])
        todo = moved
        if not todo:
            break
    return result
