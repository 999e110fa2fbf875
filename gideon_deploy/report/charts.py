"""Horizontal bar charts as inline SVG, written by hand (no plotting library, no scripts).

``bar_chart(rows, ...)``: one row per item, a bar of length value / max * width,
its label on the left (the tail of long names), its value on the right, an
optional vertical marker line (e.g. the SQNR threshold) and a ``<title>``
tooltip per bar. Negative values are drawn as zero-length bars (SQNR can be
negative when the int8 result is pure noise) but keep their printed value.
"""
from __future__ import annotations

from dataclasses import dataclass
from html import escape

ROW = 16
LABEL_W = 330
VALUE_W = 110


@dataclass(frozen=True)
class Bar:
    label: str
    value: float
    text: str          # the printed value
    colour: str
    tooltip: str = ""


def _tail(name: str, n: int = 52) -> str:
    return name if len(name) <= n else "\u2026" + name[-(n - 1):]


def bar_chart(bars: list[Bar], title: str, width: int = 1000, marker: tuple[float, str] | None = None,
              scale_max: float | None = None) -> str:
    """An SVG bar chart of ``bars`` in the given order."""
    plot_w = width - LABEL_W - VALUE_W
    top = 24
    height = top + max(len(bars), 1) * ROW + 10
    peak = max([b.value for b in bars] + [marker[0] if marker else 0.0, scale_max or 0.0, 1e-12])
    sx = plot_w / peak
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11" role="img">',
           f'<rect width="{width}" height="{height}" fill="white"/>',
           f'<text x="4" y="15" font-size="13">{escape(title)}</text>']
    for i, b in enumerate(bars):
        y = top + i * ROW
        w = max(b.value, 0.0) * sx
        tip = escape(b.tooltip or f"{b.label}: {b.text}")
        out.append(f'<text x="{LABEL_W - 6}" y="{y + 11}" text-anchor="end">{escape(_tail(b.label))}</text>')
        out.append(f'<rect x="{LABEL_W}" y="{y + 2}" width="{w:.1f}" height="{ROW - 4}" fill="{b.colour}">'
                   f'<title>{tip}</title></rect>')
        out.append(f'<text x="{LABEL_W + w + 4:.1f}" y="{y + 11}">{escape(b.text)}</text>')
    if marker is not None:
        mx = LABEL_W + marker[0] * sx
        out.append(f'<line x1="{mx:.1f}" y1="{top - 4}" x2="{mx:.1f}" y2="{height - 6}" stroke="red" '
                   'stroke-dasharray="4 3"/>')
        out.append(f'<text x="{mx + 3:.1f}" y="{top - 6}" fill="red">{escape(marker[1])}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


@dataclass(frozen=True)
class Point:
    x: float
    y: float
    tooltip: str
    highlight: bool = False


def step_chart(points: list[Point], title: str, x_label: str, y_label: str, width: int = 1000,
               height: int = 300, markers: tuple[tuple[float, str], ...] = (), x_min: float = 0.0) -> str:
    """Points joined in x order (a frontier), the highlighted ones larger and red, vertical marker lines.

    The x axis runs from ``x_min`` (default 0) to 5 % past the largest x."""
    left, right, top, bottom = 80, 20, 44, 40       # title at y 15, the y-axis label below it
    xs = [p.x for p in points] + [m[0] for m in markers]
    x0, x1 = x_min, max(xs + [x_min + 1e-12]) * 1.05
    ys = [p.y for p in points]
    y0, y1 = (min(ys) * 0.98, max(ys) * 1.02) if ys else (0.0, 1.0)
    y1 = y1 if y1 > y0 else y0 + 1.0

    def px(x: float) -> float:
        return left + (x - x0) / (x1 - x0) * (width - left - right)

    def py(y: float) -> float:
        return height - bottom - (y - y0) / (y1 - y0) * (height - top - bottom)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11" role="img">',
           f'<rect width="{width}" height="{height}" fill="white"/>',
           f'<text x="4" y="15" font-size="13">{escape(title)}</text>',
           f'<line x1="{left}" y1="{height - bottom}" x2="{width - right}" y2="{height - bottom}" stroke="#999"/>',
           f'<line x1="{left}" y1="{top}" x2="{left}" y2="{height - bottom}" stroke="#999"/>',
           f'<text x="{(left + width - right) / 2:.0f}" y="{height - 8}" text-anchor="middle">{escape(x_label)}</text>',
           f'<text x="4" y="{top - 10}">{escape(y_label)}</text>',
           f'<text x="{left - 4}" y="{py(y0) + 4:.1f}" text-anchor="end">{y0:.3g}</text>',
           f'<text x="{left - 4}" y="{py(y1) + 4:.1f}" text-anchor="end">{y1:.3g}</text>',
           f'<text x="{px(x0):.1f}" y="{height - bottom + 14}">{x0:.4g}</text>',
           f'<text x="{px(x1):.1f}" y="{height - bottom + 14}" text-anchor="end">{x1:.4g}</text>']
    ordered = sorted(points, key=lambda p: p.x)
    if len(ordered) > 1:
        path = " ".join(f"{px(p.x):.1f},{py(p.y):.1f}" for p in ordered)
        out.append(f'<polyline points="{path}" fill="none" stroke="#5b7bd5"/>')
    for p in ordered:
        r, colour = (6, "#b3261e") if p.highlight else (4, "#5b7bd5")
        out.append(f'<circle cx="{px(p.x):.1f}" cy="{py(p.y):.1f}" r="{r}" fill="{colour}">'
                   f'<title>{escape(p.tooltip)}</title></circle>')
    for x, label in markers:
        out.append(f'<line x1="{px(x):.1f}" y1="{top}" x2="{px(x):.1f}" y2="{height - bottom}" stroke="red" '
                   'stroke-dasharray="4 3"/>')
        out.append(f'<text x="{px(x) + 3:.1f}" y="{top + 10}" fill="red">{escape(label)}</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"
