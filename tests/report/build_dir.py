"""Make a real BUILD directory for the report tests by running the real stages on a shared model."""
from __future__ import annotations

import json
from pathlib import Path

from gideon_deploy import pipeline
from gideon_deploy.frontend import load_model
from gideon_deploy.plan.types import plan_to_json
from gideon_deploy.quant.api import quantize_model
from gideon_deploy.quant.prefold import fold_for_int8
from gideon_deploy.quant.report import report_json
from gideon_deploy.target import load_target


def write_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")


def quantize(model: Path, samples: int = 4):
    """(int8 graph, quantization report) of ``model`` on the default calibration photos."""
    folded = fold_for_int8(load_model(str(model)))
    qgraph, _params, report = quantize_model(folded, None, samples=samples, quiet=True, report_samples=1)
    report.pop("calibration_seconds", None)
    return qgraph, report


def make_build(model: Path, out: Path, samples: int = 4, tile: str = "auto") -> Path:
    """plan.json, estimate.json and quant_report.json of ``model`` as compile writes them."""
    out.mkdir(parents=True, exist_ok=True)
    qgraph, report = quantize(model, samples)
    plan, estimate = pipeline.plan_and_estimate(qgraph, load_target("stm32n6"), tile=tile)
    (out / "quant_report.json").write_text(report_json(report))
    write_json(out / "plan.json", plan_to_json(plan))
    write_json(out / "estimate.json", estimate.to_json())
    return out
