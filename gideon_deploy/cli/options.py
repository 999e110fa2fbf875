"""Options shared by several commands (every command that loads a model takes --input-shape)."""
from __future__ import annotations

import math
import os
from pathlib import Path

import click

from ..errors import BadInputError


def parse_input_shapes(values: tuple[str, ...]) -> dict[str, tuple[int, ...]]:
    """Parse repeated ``NAME=1,1,192,256`` values into a dict."""
    shapes: dict[str, tuple[int, ...]] = {}
    for value in values:
        name, sep, dims = value.rpartition("=")
        if not sep or not name:
            raise BadInputError(f"--input-shape {value!r}: expected NAME=D0,D1,... e.g. image=1,1,192,256")
        try:
            shape = tuple(int(d) for d in dims.split(","))
        except ValueError:
            raise BadInputError(f"--input-shape {value!r}: dimensions must be integers") from None
        if any(d <= 0 for d in shape):
            raise BadInputError(f"--input-shape {value!r}: dimensions must be positive")
        shapes[name] = shape
    return shapes


input_shape_option = click.option(
    "--input-shape", "input_shapes", multiple=True, metavar="NAME=D0,D1,...",
    help="Fix the shape of a model input (repeatable), e.g. --input-shape image=1,1,192,256.")


def write_output(path: str | Path, data: str | bytes, option: str = "output") -> Path:
    """Write a command's output file atomically; a missing or unwritable folder is bad input."""
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        raise BadInputError(f"{option} {path}: the folder {folder} does not exist (create it first)")
    if path.is_dir():
        raise BadInputError(f"{option} {path} is a folder; give a file name")
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        if isinstance(data, bytes):
            tmp.write_bytes(data)
        else:
            tmp.write_text(data)
        os.replace(tmp, path)
    except OSError as exc:
        raise BadInputError(f"{option} {path}: cannot write it ({exc.strerror})") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def positive_limit(value: float | None, option: str) -> float | None:
    """A latency or size limit must be a finite positive number."""
    if value is None:
        return None
    if not math.isfinite(value) or value <= 0:
        raise BadInputError(f"{option} {value}: a limit must be a finite number above 0, e.g. {option} 12")
    return value
