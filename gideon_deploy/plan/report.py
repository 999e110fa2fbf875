"""The memory report (text) and the memory-over-time picture (SVG, written by hand).

Text: per pool used/size and overhead against the lower bound, the order
against the model's own, tiled segments, weights per pool, then one line per
tensor (pool, offset, size, lifetime). SVG: one column per step; the live
buffers of each step stacked at their real offsets, one colour per buffer,
one panel per pool that holds activations, the pool size drawn as a red line,
the activation peak dashed, the weights placed in the pool as a grey band above.
"""
from __future__ import annotations

import hashlib
from html import escape

from ..target import Target, format_size
from .types import Plan


def format_report(plan: Plan, target: Target, tensors: bool = True) -> str:
    lines = [f"plan of {plan.graph_name} on {target.name} ({target.board}), tile={plan.tile_mode}"]
    ratio = plan.activations_peak_bytes / plan.lower_bound_bytes - 1 if plan.lower_bound_bytes else 0.0
    lines.append(f"activations peak {plan.activations_peak_bytes:,} B ({format_size(plan.activations_peak_bytes)}, "
                 f"summed over pools), lower bound {plan.lower_bound_bytes:,} B (all live bytes at the worst step), "
                 f"overhead {ratio:.2%}")
    lines.append(f"order: chosen {'exact' if plan.order_exact else 'beam search'}, peak "
                 f"{plan.notes.get('untiled_order_peak_bytes', 0):,} B untiled vs the model's own order "
                 f"{plan.onnx_order_peak_bytes:,} B")
    if plan.segments:
        lines.append(f"tiling: untiled lower bound {plan.untiled_lower_bound_bytes:,} B -> {plan.lower_bound_bytes:,} B")
        for s in plan.segments:
            lines.append(f"  {s.name}: {len(s.ops)} ops in {s.bands} bands, line buffers "
                         f"{s.line_buffer_bytes():,} B, {s.macs:,} MACs, recompute {s.extra_macs:,} extra MACs "
                         f"({s.extra_macs / max(s.macs, 1):.2%}); inputs {', '.join(s.inputs)}; outputs {', '.join(s.outputs)}")
    lines.append(f"weights {plan.weights_bytes:,} B ({format_size(plan.weights_bytes)}), policy "
                 f"{plan.notes.get('weights_policy')}")
    lines.append(f"{'pool':<10} {'size':>12} {'used':>12} {'activations':>12} {'lower bound':>12} "
                 f"{'overhead':>9} {'weights':>12}")
    for name, u in sorted(plan.pools.items(), key=lambda kv: target.pools[kv[0]].priority):
        lines.append(f"{name:<10} {u.size_bytes:>12,} {u.used_bytes:>12,} {u.activations_bytes:>12,} "
                     f"{u.lower_bound_bytes:>12,} {u.overhead:>9.2%} {u.weights_bytes:>12,}")
    for w in plan.warnings:
        lines.append("WARNING " + w)
    if tensors:
        lines.append(f"{'tensor':<48} {'pool':<10} {'offset':>10} {'size':>10} {'steps':>9}")
        for name, p in sorted(plan.placements.items(), key=lambda kv: (kv[1].pool, kv[1].offset, kv[0])):
            life = plan.lifetimes[name]
            alias = f" (inside {p.alias_of})" if p.alias_of else ""
            lines.append(f"{name[-48:]:<48} {p.pool:<10} {p.offset:>10,} {p.size:>10,} "
                         f"{life.start:>4}-{life.end:<4}{alias}")
    return "\n".join(lines) + "\n"


def _colour(name: str) -> str:
    h = int(hashlib.sha1(name.encode()).hexdigest()[:6], 16)
    return f"hsl({h % 360},{55 + h % 30}%,{55 + (h >> 8) % 20}%)"


def plan_to_svg(plan: Plan, target: Target, width: int = 900, panel_height: int = 260) -> str:
    """Memory over time: live buffers stacked at their offsets per step, pool limits in red."""
    pools = [p for p in target.activation_pools()
             if plan.pools[p.name].activations_bytes or not p.spill]
    n = max(len(plan.steps), 1)
    left, top, gap = 90, 40, 50
    col = (width - left - 20) / n
    height = top + len(pools) * (panel_height + gap) + 20
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
           f'<rect width="{width}" height="{height}" fill="white"/>',
           f'<text x="{left}" y="18" font-size="14">{escape(plan.graph_name)} on {escape(target.name)}: '
           f'activations peak {format_size(plan.activations_peak_bytes)} '
           f'(lower bound {format_size(plan.lower_bound_bytes)}), tile={plan.tile_mode}</text>']
    for k, pool in enumerate(pools):
        y0 = top + k * (panel_height + gap)
        used = plan.pools[pool.name].activations_bytes
        scale_max = max(pool.size if not pool.spill else used, used, 1)
        sy = panel_height / scale_max
        base = y0 + panel_height
        out.append(f'<text x="{left}" y="{y0 - 6}">{escape(pool.name)} ({format_size(pool.size)}'
                   f'{", spill" if pool.spill else ""}): {format_size(used)} of activations</text>')
        out.append(f'<rect x="{left}" y="{y0}" width="{n * col:.1f}" height="{panel_height}" '
                   'fill="none" stroke="#999"/>')
        for b, p in sorted(plan.placements.items()):
            if p.pool != pool.name or p.alias_of or b not in plan.buffer_sizes:
                continue
            life = plan.lifetimes[b]
            x = left + life.start * col
            w = (life.end - life.start + 1) * col
            y = base - (p.offset + p.size) * sy
            out.append(f'<rect x="{x:.1f}" y="{y:.1f}" width="{w:.1f}" height="{max(p.size * sy, 0.5):.1f}" '
                       f'fill="{_colour(b)}" stroke="white" stroke-width="0.3"><title>{escape(b)}: '
                       f'{p.size:,} B at {p.offset:,}, steps {life.start}-{life.end}</title></rect>')
        wbytes = plan.pools[pool.name].weights_bytes
        if wbytes:
            wy = base - (used + wbytes) * sy
            out.append(f'<rect x="{left}" y="{max(wy, y0):.1f}" width="{n * col:.1f}" '
                       f'height="{min(wbytes * sy, base - used * sy - y0):.1f}" fill="#ddd" stroke="#bbb">'
                       f'<title>weights {wbytes:,} B</title></rect>')
            out.append(f'<text x="{left + 4}" y="{max(wy, y0) + 12:.1f}" fill="#555">weights '
                       f'{format_size(wbytes)}</text>')
        if used:
            py = base - used * sy
            out.append(f'<line x1="{left}" y1="{py:.1f}" x2="{left + n * col:.1f}" y2="{py:.1f}" '
                       'stroke="black" stroke-dasharray="4 3"/>')
            out.append(f'<text x="{left - 4}" y="{py + 4:.1f}" text-anchor="end">{format_size(used)}</text>')
        if not pool.spill or pool.size <= scale_max:
            ly = base - pool.size * sy
            out.append(f'<line x1="{left}" y1="{ly:.1f}" x2="{left + n * col:.1f}" y2="{ly:.1f}" '
                       'stroke="red" stroke-width="1.5"/>')
            out.append(f'<text x="{left - 4}" y="{ly + 4:.1f}" text-anchor="end" fill="red">'
                       f'{format_size(pool.size)}</text>')
        out.append(f'<text x="{left - 4}" y="{base:.1f}" text-anchor="end">0</text>')
        out.append(f'<text x="{left + n * col / 2:.1f}" y="{base + 16:.1f}" text-anchor="middle">'
                   f'step (0..{n - 1})</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"
