"""The budget gate: compare a plan (and a latency estimate) with the user's limits.

Limits: ``activations`` and ``weights`` in bytes, ``latency_ms`` in ms. The
verdict is JSON-ready: every limit with its actual value and whether it holds,
plus one human line per violated limit ("activations 1,234,567 B > limit ...").
"""
from __future__ import annotations

from typing import Any, Mapping

from ..target import format_size
from .types import Plan


def check_budgets(plan: Plan, limits: Mapping[str, float], latency_ms: float | None = None) -> dict[str, Any]:
    actual = {"activations": plan.activations_peak_bytes, "weights": plan.weights_bytes}
    if latency_ms is not None:
        actual["latency_ms"] = latency_ms
    checks, violations, summary = {}, [], []
    for name in sorted(limits):
        limit, value = limits[name], actual[name]
        ok = value <= limit
        checks[name] = {"actual": value, "limit": limit, "ok": ok}
        text = (f"{value:.3f} ms" if name == "latency_ms" else f"{value:,} B ({format_size(int(value))})")
        bound = (f"{limit:.3f} ms" if name == "latency_ms" else f"{int(limit):,} B ({format_size(int(limit))})")
        label = "latency" if name == "latency_ms" else name
        if ok:
            summary.append(f"{label} {text} <= {bound}")
        else:
            violations.append(f"over budget: {label} {text} > limit {bound}")
    if plan.spilled_bytes:
        summary.append(f"{plan.spilled_bytes:,} B of activations spilled to external PSRAM")
    return {"ok": not violations, "checks": checks, "violations": violations, "summary": summary,
            "activations_peak_bytes": plan.activations_peak_bytes, "weights_bytes": plan.weights_bytes,
            "spilled_bytes": plan.spilled_bytes, "tiled": plan.tiled}
