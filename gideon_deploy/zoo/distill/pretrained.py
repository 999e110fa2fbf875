"""The bundled, distilled default Gideon (zoo/weights/gideon_default.onnx).

``export_pretrained(output, **options)`` copies it (atomically) to ``output``. It
exists for the default option set only (affine, relu, 64-d, the default blocks
and width, 192 x 256); other options, or a checkout where it has not been
trained yet, are bad input - never a silent fall-back to seeded weights.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ...errors import BadInputError

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
DEFAULT_FILE = "gideon_default.onnx"


def pretrained_path() -> Path:
    return WEIGHTS_DIR / DEFAULT_FILE


def export_pretrained(output: str | Path, name: str = "gideon", **options: Any) -> dict:
    import onnx

    from ...fileio import check_output_path, write_atomically
    from ..options import parse_options

    if name != "gideon":
        raise BadInputError(f"--pretrained: only gideon has a bundled trained model, not {name!r}")
    given = {k: v for k, v in options.items() if v is not None}
    if "adaptive_threshold" in given:
        raise BadInputError("--pretrained carries its trained adaptive threshold; leave out --adaptive-threshold")
    if "weights" in given:
        raise BadInputError("--pretrained and --weights exclude each other: choose one")
    if parse_options("gideon", **given) != parse_options("gideon"):
        raise BadInputError(f"--pretrained: the bundled model has the default options only; drop "
                            f"{', '.join('--' + k.replace('_', '-') for k in sorted(given))} or distil your own "
                            "with gideon-deploy zoo distill")
    src = pretrained_path()
    if not src.is_file():
        raise BadInputError(f"--pretrained: {src} is missing (not trained yet in this checkout); "
                            "distil one with gideon-deploy zoo distill")
    check_output_path(output)
    data = src.read_bytes()
    meta = {p.key: p.value for p in onnx.load_from_string(data).metadata_props}
    return {"path": str(write_atomically(output, data)), "bytes": len(data), "metadata": meta}
