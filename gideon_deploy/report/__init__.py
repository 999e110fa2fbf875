"""The build report: ``gideon-deploy report BUILD`` -> BUILD/report.html, one self-contained page.

It reads what ``compile`` wrote into BUILD (build.py): plan.json (the memory
plan, ``plan.types.plan_to_json``), estimate.json (``cost.Estimate.to_json``),
quant_report.json (``quant.report.build_report``) and, when present,
summary.json (the pipeline's summary, e.g. the verification result). The page
(html.py) has the summary, the memory-over-time picture (``plan.report.plan_to_svg``
on the plan rebuilt from plan.json), per-layer latency bars, SQNR per layer
and the memory map; charts.py draws the bar charts as inline SVG. No external
URLs, no scripts, no timestamps: the same BUILD gives the same bytes.
"""
from __future__ import annotations

from .build import REPORT_FILE, BuildData, read_build, write_report
from .html import render_report

__all__ = ["REPORT_FILE", "BuildData", "read_build", "render_report", "write_report"]
