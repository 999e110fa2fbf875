"""``compile``: ONNX model -> BUILD directory of C sources, the NPU hand-off and the spec.

The stage calls live in :func:`run_stages` (load -> fold -> quantize -> derive params ->
plan -> cost) so that the pipeline module can take them over; :func:`compile_model` adds
code generation and the hand-off files:

- the generated C (emit.generate) and the firmware trees (firmware.py),
- ``model.qdq.onnx`` (quant.export_qdq) and ``model.mpool`` (ST Edge AI memory pools),
- ``gd_spec.pkl``: the quantized graph and its integer params, which ``verify`` runs the
  int8 interpreter on (a pickle of plain dataclasses and numpy arrays; only ever read
  back by ``verify`` on the build it wrote),
- ``plan.json``.
"""
from __future__ import annotations

import json
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..errors import BadInputError
from ..ir import Graph

SPEC_FILE = "gd_spec.pkl"


@dataclass
class Stages:
    qgraph: Graph
    params: dict[str, Any]
    plan: Any
    target: Any
    cost: dict[str, float]
    seconds: dict[str, float]


def quantize_stage(folded: Graph, calibration: str | Path | None, samples: int | None) -> tuple[Graph, dict]:
    """quant.quantize_model with the default calibration (../shared/images/calib unless given)."""
    from ..quant import quantize_model

    qgraph, params, _report = quantize_model(folded, calibration, samples=samples, quiet=True)
    return qgraph, params


def op_cost(qgraph: Graph, plan: Any, target: Any) -> dict[str, float]:
    """Estimated seconds per op (the NPU latency model, cost.estimate) for the call-site comments.

    {} when the latency model cannot run (e.g. its fitted coefficients are missing): the
    estimate only annotates the generated code.
    """
    from ..cost import estimate
    from ..errors import GideonError

    try:
        return {layer.name: layer.time_us * 1e-6 for layer in estimate(qgraph, plan, target).layers}
    except GideonError:
        return {}


def run_stages(model: str | Path, target_name: str = "stm32n6",
               input_shapes: Mapping[str, tuple[int, ...]] | None = None,
               calibration: str | Path | None = None, samples: int | None = 8,
               tile: str = "auto") -> Stages:
    """load -> fold -> quantize -> derive_params -> plan -> cost."""
    from ..frontend import load_model
    from ..passes import fold_model
    from ..plan.planner import plan_graph
    from ..target import load_target

    t = {}
    t0 = time.perf_counter()
    graph = load_model(str(model), input_shapes=input_shapes or None)
    folded = fold_model(graph)
    t["load+fold"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    qgraph, params = quantize_stage(folded, calibration, samples)
    t["quantize"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    target = load_target(target_name)
    plan = plan_graph(qgraph, target, tile=tile)
    t["plan"] = time.perf_counter() - t0
    return Stages(qgraph, params, plan, target, op_cost(qgraph, plan, target), t)


def compile_model(model: str | Path, out_dir: str | Path, target_name: str = "stm32n6",
                  input_shapes: Mapping[str, tuple[int, ...]] | None = None,
                  calibration: str | Path | None = None, samples: int | None = 8,
                  tile: str = "auto", size_report: bool = True) -> dict[str, Any]:
    """Everything ``gideon-deploy compile`` writes; returns a summary for printing."""
    from ..plan.types import plan_to_json
    from .emit import generate
    from .firmware import write_firmware
    from .handoff import write_handoff

    out = Path(out_dir)
    stages = run_stages(model, target_name, input_shapes, calibration, samples, tile)
    t0 = time.perf_counter()
    generated = generate(stages.qgraph, stages.params, stages.plan, stages.target, out, stages.cost)
    write_firmware(out, stages.qgraph, stages.plan, stages.target, generated)
    handoff = write_handoff(out, stages.qgraph, stages.plan, stages.target)
    with open(out / SPEC_FILE, "wb") as f:
        pickle.dump({"qgraph": stages.qgraph, "params": stages.params}, f, protocol=4)
    (out / "plan.json").write_text(json.dumps(plan_to_json(stages.plan), indent=2, sort_keys=True) + "\n")
    stages.seconds["generate"] = time.perf_counter() - t0
    sizes = write_size_report(out, generated.arenas) if size_report else {}
    return {"sizes": sizes, "build": str(out), "model": stages.qgraph.name, "ops": len(stages.qgraph.ops),
            "calls": generated.calls, "arenas": generated.arenas, "weights_bytes": generated.weights_bytes,
            "tiled": bool(stages.plan.segments), "handoff": handoff, "seconds": stages.seconds}


def write_size_report(out: Path, arenas: Mapping[str, int]) -> dict[str, Any]:
    """Build the STM32N6 stub, write BUILD/size_report.json (text/rodata/data/bss, arena check).

    {} when arm-none-eabi-gcc is not installed (the build itself does not need it).
    """
    import shutil as _shutil

    from . import build as B

    if _shutil.which("arm-none-eabi-gcc") is None:
        return {}
    elf = B.build_stm32n6(out, out / "firmware" / "stm32n6" / "model.elf")
    report = {"elf": str(elf.relative_to(out)), "sizes": B.size_report(elf),
              "arena_problems": B.check_arenas(elf, arenas, 0), "arenas": dict(arenas)}
    (out / "size_report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    if report["arena_problems"]:
        from ..errors import InternalError
        raise InternalError("; ".join(report["arena_problems"]))
    return report


def load_spec(build: Path) -> tuple[Graph, dict[str, Any]]:
    path = build / SPEC_FILE
    if not path.is_file():
        raise BadInputError(f"{path} is missing: {build} was not written by `gideon-deploy compile`")
    with open(path, "rb") as f:
        spec = pickle.load(f)
    return spec["qgraph"], spec["params"]
