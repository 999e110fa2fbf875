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
