"""Placement: hand-computed offsets and peaks, brute-force optimum, no-overlap checks."""
from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings, strategies as st

from gideon_deploy.errors import InternalError
from gideon_deploy.plan.memory import align_up, check_no_overlap, lower_bound, place
from gideon_deploy.plan.types import Lifetime


def L(a, b):
    return Lifetime(a, b)


def test_chain_reuses_memory_hand_computed():
    # a(100) live 0-1, b(50) live 1-2, c(100) live 2-3: a and c never meet, so c takes a's place
    sizes = {"a": 100, "b": 50, "c": 100}
    life = {"a": L(0, 1), "b": L(1, 2), "c": L(2, 3)}
    offsets, height = place(sizes, life)
    assert lower_bound(sizes, life) == 150
    assert height == 150
    assert offsets["a"] == offsets["c"]
    assert offsets["b"] in (0, 100) and offsets["b"] != offsets["a"]
    check_no_overlap(sizes, life, offsets)


def test_best_fit_fills_the_gap_hand_computed():
    # big(64) 0-4 and top(32) 0-4 sit together; small(32) 1-1 and other(32) 3-3 both fit beside
    sizes = {"big": 64, "top": 32, "small": 32, "other": 32}
    life = {"big": L(0, 4), "top": L(0, 4), "small": L(1, 1), "other": L(3, 3)}
    offsets, height = place(sizes, life)
    assert height == lower_bound(sizes, life) == 128
    assert offsets["small"] == offsets["other"]


def test_alignment_rounds_offsets():
    sizes = {"a": align_up(10, 16), "b": align_up(20, 16)}
    life = {"a": L(0, 1), "b": L(1, 2)}
    offsets, height = place(sizes, life, alignment=16)
    assert offsets == {"b": 0, "a": 32}  # largest first: b (32 B) at 0, a (16 B) on top
    assert height == 48
    assert all(o % 16 == 0 for o in offsets.values())


def test_no_overlap_check_catches_a_collision():
    sizes = {"a": 10, "b": 10}
    life = {"a": L(0, 2), "b": L(1, 3)}
    with pytest.raises(InternalError, match="overlap"):
        check_no_overlap(sizes, life, {"a": 0, "b": 5})
    check_no_overlap(sizes, life, {"a": 0, "b": 10})
    check_no_overlap({"a": 10, "b": 10}, {"a": L(0, 0), "b": L(1, 1)}, {"a": 0, "b": 0})
    with pytest.raises(InternalError, match="past pool"):
        check_no_overlap(sizes, life, {"a": 0, "b": 10}, capacity=15)


def brute_force(sizes, life):
    """Optimal DSA height: lowest-feasible-offset over every insertion order (exact; see memory.py)."""
    names = sorted(sizes)
    best = None
    for perm in itertools.permutations(names):
        placed = {}
        for b in perm:
            busy = sorted((placed[o], placed[o] + sizes[o]) for o in placed if life[o].overlaps(life[b]))
            off = 0
            for lo, hi in busy:
                if off + sizes[b] <= lo:
                    break
                off = max(off, hi)
            placed[b] = off
        h = max(placed[b] + sizes[b] for b in names)
        best = h if best is None else min(best, h)
    return best


cases = st.lists(st.tuples(st.integers(1, 8), st.integers(0, 6), st.integers(0, 3)), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(cases)
def test_placement_matches_brute_force_optimum(items):
    sizes = {f"t{i}": s * 16 for i, (s, _, _) in enumerate(items)}
    life = {f"t{i}": L(a, a + d) for i, (_, a, d) in enumerate(items)}
    offsets, height = place(sizes, life, alignment=16)
    check_no_overlap(sizes, life, offsets, alignment=16)
    optimum = brute_force(sizes, life)
    assert lower_bound(sizes, life) <= optimum <= height
    assert height == max(offsets[b] + sizes[b] for b in sizes)
    # the improvement step reaches the optimum on these small cases
    assert height == optimum
