"""report.html: the summary, the memory picture, latency bars, SQNR per layer, the memory map.

Every value comes from the BUILD's JSON files (build.py); nothing is
recomputed except sums and minima. Sections have fixed ids (``summary``,
``memory``, ``latency``, ``sqnr``, ``memory-map``) that the browser test
looks for. Rows are sorted (execution order, or pool/offset/name), so the
same BUILD gives the same bytes.
"""
from __future__ import annotations

from html import escape
from typing import Any

from ..plan.report import plan_to_svg
from ..target import Target, format_size
from .build import BuildData, plan_from_json
from .charts import Bar, Point, bar_chart, step_chart

ENGINE_COLOURS = {"npu": "#3b78c4", "cpu": "#e08a2c"}
CSS = """
body{font-family:sans-serif;margin:24px;color:#222;max-width:1100px}
h1{font-size:22px}h2{font-size:17px;margin-top:32px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:13px}td,th{padding:3px 10px;border-bottom:1px solid #eee;text-align:left}
td.n,th.n{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#17752c;font-weight:bold}.bad{color:#b3261e;font-weight:bold}
.note{color:#555;font-size:12px}svg{display:block;margin:8px 0}
"""


def _row(cells: list[str], numeric: set[int] = frozenset(), head: bool = False) -> str:
    tag = "th" if head else "td"
    num = ' class="n"'
    return "<tr>" + "".join(f"<{tag}{num if i in numeric else ''}>{c}</{tag}>"
                            for i, c in enumerate(cells)) + "</tr>"


def _bytes(n: int) -> str:
    return f"{n:,} B ({format_size(n)})"


def _flatten(data: Any, prefix: str = "") -> list[tuple[str, str]]:
    """summary.json as sorted (dotted key, value) pairs of scalars."""
    if isinstance(data, dict):
        out = []
        for k in sorted(data):
            out += _flatten(data[k], f"{prefix}.{k}" if prefix else str(k))
        return out
    if isinstance(data, list):
        return [(prefix, ", ".join(str(x) for x in data))]
    return [(prefix, str(data))]


def _verification(summary: dict[str, Any] | None) -> str:
    """summary.json's ``verification`` ({"identical": true/false/null, "on": ..., "note": ...})."""
    value = (summary or {}).get("verification")
    if not isinstance(value, dict):
        return ('<span class="note">not run (no verification result in summary.json)</span>' if value is None
                else escape(str(value)))
    identical = value.get("identical")
    where = f" on {value['on']}" if value.get("on") else ""
    if identical is True:
        return f'<span class="ok">bit-exact{escape(where)}</span> (C against the int8 interpreter)'
    if identical is False:
        detail = "; ".join(f"{k} {v}" for k, v in _flatten(value) if k not in ("identical", "on"))
        return f'<span class="bad">MISMATCH{escape(where)}</span> {escape(detail)}'
    return f'<span class="note">{escape(str(value.get("note", "not run")))}</span>'


def _worst_sqnr(quant: dict[str, Any], key: str) -> str:
    entries = {n: e for n, e in (quant.get(key) or {}).items() if e["sqnr_db"] is not None}
    if not entries:
        return "n/a"
    name = min(entries, key=lambda n: (entries[n]["sqnr_db"], n))
    return f"{entries[name]['sqnr_db']:.2f} dB ({escape(name)})"


def render_summary(data: BuildData, target: Target) -> str:
    plan, est, quant = data.plan, data.estimate, data.quant
    rows = [("model", escape(str(plan["graph"]))), ("target", escape(f"{target.name} ({target.board})")),
            ("weights", _bytes(int(plan["weights_bytes"]))),
            ("activations peak (all pools)", _bytes(int(plan["activations_peak_bytes"])))]
    for name in sorted(plan["pools"]):
        u = plan["pools"][name]
        if u["activations_bytes"] or u["weights_bytes"]:
            rows.append((f"pool {escape(name)}", f"activations {_bytes(int(u['activations_bytes']))}, weights "
                         f"{_bytes(int(u['weights_bytes']))}, of {format_size(int(u['size_bytes']))}"))
    rows += [("latency", f"{est['latency_ms']:.3f} ms (profile {escape(str(est.get('profile', '')))})"),
             ("frames per second", f"{est['fps']:.1f}"), ("energy per frame", f"{est['energy_mj']:.3f} mJ"),
             ("worst output SQNR", _worst_sqnr(quant, "outputs")),
             ("worst tensor SQNR", _worst_sqnr(quant, "tensors"))]
    if quant.get("preprocess"):
        rows.append(("calibration", escape(f"{quant.get('samples', '?')} sample(s) from "
                                           f"{quant.get('calibration_source', '?')}: {quant['preprocess']}")))
    agree = quant.get("ort_agreement")
    if agree:
        rows.append(("onnxruntime agreement (QDQ reference)", f"{100 * agree['identical_fraction']:.2f}% identical, "
                     f"max {agree['max_lsb']} LSB"))
    rows.append(("C kernels", escape(str((data.summary or {}).get("kernels", "not recorded (older build)")))))
    stack = (data.summary or {}).get("stack_bytes")
    if isinstance(stack, dict) and all(isinstance(stack.get(k), int) for k in ("deepest_path", "largest_function")):
        rows.append(("stack (Cortex-M55)", escape(f"deepest call path {stack['deepest_path']:,} B, largest frame "
                                                  f"{stack['largest_function']:,} B ({stack['largest']})")))
    rows.append(("verification", _verification(data.summary)))
    out = ['<section id="summary"><h2>Summary</h2><table>']
    out += [_row([k, v]) for k, v in rows]
    out.append("</table>")
    for w in plan.get("warnings", []):
        out.append(f'<p class="bad">{escape(w)}</p>')
    if data.summary:
        out.append("<details><summary>summary.json</summary><table>")
        out += [_row([escape(k), escape(v)]) for k, v in _flatten(data.summary)]
        out.append("</table></details>")
    out.append("</section>")
    return "\n".join(out)


def render_memory(data: BuildData, target: Target) -> str:
    svg = plan_to_svg(plan_from_json(data.plan), target)
    return ('<section id="memory"><h2>Memory over time</h2><p class="note">Each column is a step of the '
            'schedule; each live buffer sits at its real offset in its pool. Red: the pool size; dashed: the '
            'activation peak; grey: weights placed in the pool.</p>\n' + svg + "</section>")


def render_frontier(data: BuildData, target: Target) -> str:
    """The memory/latency frontier of the candidate plans (frontier.json), the chosen plan in red."""
    if not data.frontier or not data.frontier.get("points"):
        return ""
    chosen = int(data.frontier.get("chosen_peak_bytes", -1))
    points = []
    for p in data.frontier["points"]:
        segs = ", ".join(f"{s['name']}: {s['ops']} ops " + ("streamed" if s["streamed"] else f"in {s['bands']} bands")
                         for s in p["segments"]) or "untiled"
        kib = p["activations_peak_bytes"] / 1024
        points.append(Point(kib, float(p["latency_ms"]), f"{kib:,.1f} KiB, {p['latency_ms']:.3f} ms, "
                            f"recompute {p['extra_macs']:,} MACs, spilled {p['spilled_bytes']:,} B; {segs}",
                            highlight=p["activations_peak_bytes"] == chosen))
    markers = [(target.activation_pools()[0].size / 1024, "on-chip pool")]
    if data.frontier.get("max_activations"):
        markers.append((int(data.frontier["max_activations"]) / 1024, "--max-activations"))
    table = ["<table>", _row(["activation peak", "latency ms", "recompute MACs", "spilled", "segments"],
                             {0, 1, 2, 3}, head=True)]
    for p, pt in zip(data.frontier["points"], points):
        table.append(_row([_bytes(p["activations_peak_bytes"]) + (" (chosen)" if pt.highlight else ""),
                           f"{p['latency_ms']:.3f}", f"{p['extra_macs']:,}", _bytes(p["spilled_bytes"]),
                           escape(pt.tooltip.split("; ", 1)[1])], {0, 1, 2, 3}))
    table.append("</table>")
    return ('<section id="frontier"><h2>Memory / latency frontier</h2><p class="note">The candidate plans no other '
            'beats on both activation peak and predicted latency (plan --pareto); red: the plan compiled. '
            'Choose another with --max-activations.</p>\n'
            + step_chart(points, "predicted latency against activation peak", "activation peak (KiB)", "ms",
                         markers=tuple(markers)) + "\n".join(table) + "</section>")


def render_latency(data: BuildData) -> str:
    layers = data.estimate["layers"]
    bars = [Bar(l["name"], float(l["time_us"]), f"{l['time_us']:.1f} us",
                ENGINE_COLOURS.get(l.get("engine"), "#888"),
                f"{l['name']} ({l.get('kind')}, {l.get('engine')}, {l.get('bound')}-bound): {l['time_us']:.2f} us, "
                f"{l.get('macs', 0):,} MACs") for l in layers]
    total = sum(float(l["time_us"]) for l in layers)
    legend = ", ".join(f'<span style="color:{c}">{e}</span>' for e, c in sorted(ENGINE_COLOURS.items()))
    return (f'<section id="latency"><h2>Latency per layer</h2><p class="note">{len(layers)} layers in execution '
            f'order, {total / 1000:.3f} ms in layers of {data.estimate["latency_ms"]:.3f} ms in all '
            f'(latency model, {escape(str(data.estimate.get("profile", "")))} clocks); engine: {legend}.</p>\n'
            + bar_chart(bars, "estimated time per layer (us)") + "</section>")


def _sqnr_order(data: BuildData) -> list[str]:
    position = {op: i for i, op in enumerate(data.plan.get("order", []))}
    tensors = data.quant["tensors"]
    return sorted(tensors, key=lambda n: (position.get(tensors[n].get("op"), len(position)), n))


def render_sqnr(data: BuildData) -> str:
    tensors = data.quant["tensors"]
    threshold = float(data.quant.get("sqnr_threshold_db", 20.0))
    outputs = set(data.quant.get("outputs", {}))
    bars = []
    for n in _sqnr_order(data):
        if tensors[n]["sqnr_db"] is None:
            continue  # not evaluated (no report samples)
        db = float(tensors[n]["sqnr_db"])
        colour = "#b3261e" if db < threshold else "#2f8f4e"
        label = f"{n} (output)" if n in outputs else n
        bars.append(Bar(label, db, f"{db:.1f} dB", colour, f"{n} ({tensors[n].get('kind')}): {db:.2f} dB"))
    low = data.quant.get("low_sqnr_ops", [])
    return ('<section id="sqnr"><h2>SQNR per layer</h2><p class="note">int8 against float on '
            f'{data.quant.get("samples_evaluated", "?")} calibration input(s); red: under {threshold:g} dB '
            f'({len(low)} op(s)).</p>\n'
            + bar_chart(bars, "SQNR of each activation tensor (dB)", marker=(threshold, f"{threshold:g} dB"))
            + "</section>")


def render_memory_map(data: BuildData) -> str:
    tensors = data.plan["tensors"]
    order = sorted(tensors, key=lambda n: (tensors[n]["pool"], tensors[n]["offset"], n))
    out = ['<section id="memory-map"><h2>Memory map</h2>',
           f'<p class="note">{len(tensors)} activation tensors and line buffers; offsets from the pool base; '
           f'lifetimes in steps (inclusive). Weights: {len(data.plan.get("weights", {}))} constants, '
           f'{_bytes(int(data.plan["weights_bytes"]))}.</p><table>',
           _row(["tensor", "pool", "offset", "size", "lifetime", "view of"], {2, 3}, head=True)]
    for n in order:
        t = tensors[n]
        out.append(_row([escape(n), escape(t["pool"]), f"{t['offset']:,}", f"{t['size']:,}",
                         f"{t['start']}\u2013{t['end']}", escape(t.get("alias_of") or "")], {2, 3}))
    out.append("</table></section>")
    return "\n".join(out)


def render_report(data: BuildData, target: Target) -> str:
    """The whole page as a string (UTF-8, self-contained, deterministic)."""
    title = f"gideon-deploy report: {data.plan['graph']} on {target.name}"
    body = [render_summary(data, target), render_memory(data, target), render_frontier(data, target),
            render_latency(data),
            render_sqnr(data), render_memory_map(data)]
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{CSS}</style></head>\n<body>\n<h1>{escape(title)}</h1>\n"
            + "\n".join(body) + "\n</body></html>\n")
