"""What a BUILD holds beside the C: the spec that ``verify`` runs, and the size report.

The stages themselves (load -> fold -> quantize -> plan -> estimate -> generate) run in
gideon_deploy/pipeline.py; its codegen stage writes, through this package,

- the generated C (emit.generate) and the firmware trees (firmware.write_firmware),
- ``model.qdq.onnx``, ``model.mpool``, ``model.neural_art.json`` (handoff.write_handoff),
- ``gd_spec.json`` + ``gd_spec.npz`` (spec.py): the quantized graph as data only, which
  ``verify`` validates and runs the int8 interpreter on.

:func:`write_size_report` builds the STM32N6 stub and records its section sizes.
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Mapping

from ..errors import InternalError
from ..ir import Graph
from .spec import load_spec, write_spec

__all__ = ["load_spec", "write_build", "write_size_report"]


def write_build(out: Path, qgraph: Graph, params: Mapping[str, Any], plan: Any, target: Any,
                cost: Mapping[str, float] | None = None, threshold: float | str | None = None,
                backend: Any = None, dropin: Any = None, share_io: bool = False):
    """Everything generated for a BUILD: the C (BUILD/c), the firmware trees, the NPU hand-off, the spec."""
    from .backend import PORTABLE
    from .emit import DEFAULT_THRESHOLD, generate
    from .firmware import write_firmware
    from .handoff import write_handoff

    generated = generate(qgraph, params, plan, target, out, cost,
                         threshold=DEFAULT_THRESHOLD if threshold is None else threshold,
                         backend=backend or PORTABLE, dropin=dropin, share_io=share_io)
    write_firmware(out, qgraph, plan, target, generated)
    write_handoff(out, qgraph, plan, target)
    write_spec(out, qgraph)
    return generated


def write_size_report(out: Path, arenas: Mapping[str, int], static_arenas: bool = True) -> dict[str, Any]:
    """Build the STM32N6 stub, write BUILD/size_report.json (text/rodata/data/bss, arena check,
    stack use per function and along the deepest call path: stack.py).

    The ELF is linked in a scratch folder and not kept: its map file and debug
    sections name the folder, and BUILD must be byte-identical from run to run.
    {} when arm-none-eabi-gcc is not installed (generating C does not need it).
    ``static_arenas`` False (--arena external): no arena symbols to check.
    """
    import tempfile

    from . import build as B
    from .dropin import C_DIR
    from .stack import stack_report

    if shutil.which("arm-none-eabi-gcc") is None:
        return {}
    with tempfile.TemporaryDirectory(prefix="gideon-size-") as scratch:
        elf = B.build_stm32n6(out, Path(scratch) / "model.elf", extra=["-fstack-usage", "-fcallgraph-info=su"])
        own = {p.name for p in (out / C_DIR).glob("*.c")} | {p.name for p in (out / C_DIR).glob("*.h")}
        report = {"sizes": B.size_report(elf),
                  "arena_problems": B.check_arenas(elf, arenas, 0) if static_arenas else [],
                  "arenas": dict(arenas),
                  "stack": stack_report(sorted(Path(scratch).glob("*.ci")), own)}
    (out / "size_report.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    if report["arena_problems"]:
        raise InternalError("; ".join(report["arena_problems"]))
    return report
