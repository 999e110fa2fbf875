"""Options shared by several commands, and the value types every command parses its options with.

A malformed option value is a usage error (exit 2, click's own code, the README's
table): each type below reports it through click (``self.fail``), naming the
option and the value, before any work starts. One parser per kind of value:
sizes (``SIZE``, through target.parse_size), positive limits, counts, seeds,
finite numbers, detection thresholds and ``--input-shape``.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import click

from ..errors import BadInputError
from ..target import parse_size


class SizeType(click.ParamType):
    """A memory size above 0: ``1MiB``, ``700KB``, ``624 KiB`` or a number of bytes."""

    name = "SIZE"

    def convert(self, value: Any, param, ctx) -> int:
        if isinstance(value, int) and not isinstance(value, bool):
            size = value
        else:
            try:
                size = parse_size(str(value), "size")
            except BadInputError as exc:
                self.fail(exc.message.removeprefix("size: "), param, ctx)
        if size <= 0:
            self.fail(f"{value!r}: a limit must be above 0 bytes, e.g. 1MiB", param, ctx)
        return size


class FiniteFloat(click.ParamType):
    """A finite number (no nan/inf), optionally within [lo, hi] or above 0."""

    name = "NUMBER"

    def __init__(self, lo: float | None = None, hi: float | None = None, positive: bool = False):
        self.lo, self.hi, self.positive = lo, hi, positive

    def convert(self, value: Any, param, ctx) -> float:
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r}: give a finite number", param, ctx)
        if self.positive and number <= 0:
            self.fail(f"{value!r}: a limit must be a number above 0, e.g. 12", param, ctx)
        if (self.lo is not None and number < self.lo) or (self.hi is not None and number > self.hi):
            self.fail(f"{value!r} is not in [{self.lo:g}, {self.hi:g}]", param, ctx)
        return number


class ThresholdType(click.ParamType):
    """A detection threshold: a number in [0, 1] or ``adaptive``."""

    name = "THRESHOLD"

    def convert(self, value: Any, param, ctx) -> str:
        if str(value) == "adaptive":
            return "adaptive"
        FiniteFloat(0.0, 1.0).convert(value, param, ctx)
        return str(value)


class KeypointThresholdType(ThresholdType):
    """compile's keypoint threshold: ``model`` (the model's own), ``adaptive`` or a number in [0, 1]."""

    name = "KP_THRESHOLD"

    def convert(self, value: Any, param, ctx) -> str:
        return "model" if str(value) == "model" else super().convert(value, param, ctx)


SIZE = SizeType()
LIMIT_MS = FiniteFloat(positive=True)
FINITE = FiniteFloat()
UNIT_INTERVAL = FiniteFloat(0.0, 1.0)
THRESHOLD = ThresholdType()
KP_THRESHOLD = KeypointThresholdType()
COUNT = click.IntRange(min=1)          # -n, --samples, --limit, --steps ...
NON_NEGATIVE = click.IntRange(min=0)   # seeds, --report-samples, --crop


def parse_shape_value(value: str) -> tuple[str, tuple[int, ...]]:
    """``NAME=D0,D1,...`` as (name, dims); ValueError with the reason when it is not."""
    name, sep, dims = value.rpartition("=")
    if not sep or not name:
        raise ValueError(f"{value!r}: expected NAME=D0,D1,... e.g. image=1,1,192,256")
    try:
        shape = tuple(int(d) for d in dims.split(","))
    except ValueError:
        raise ValueError(f"{value!r}: dimensions must be integers") from None
    if any(d <= 0 for d in shape):
        raise ValueError(f"{value!r}: dimensions must be positive")
    return name, shape


def parse_input_shapes(values: tuple[str, ...] | Mapping[str, tuple[int, ...]]) -> dict[str, tuple[int, ...]]:
    """``NAME=1,1,192,256`` values (or the dict the option already made) as {name: shape}."""
    if isinstance(values, Mapping):
        return dict(values)
    shapes: dict[str, tuple[int, ...]] = {}
    for value in values:
        try:
            name, shape = parse_shape_value(value)
        except ValueError as exc:
            raise BadInputError(f"--input-shape {exc}") from None
        if name in shapes:
            raise BadInputError(f"--input-shape {value!r}: input {name!r} is given twice")
        shapes[name] = shape
    return shapes


def _input_shapes(ctx, param, values: tuple[str, ...]) -> dict[str, tuple[int, ...]]:
    try:
        return parse_input_shapes(values)
    except BadInputError as exc:
        raise click.BadParameter(exc.message.removeprefix("--input-shape "), ctx, param) from None


input_shape_option = click.option(
    "--input-shape", "input_shapes", multiple=True, metavar="NAME=D0,D1,...", callback=_input_shapes,
    help="Fix the shape of a model input (repeatable, once per input), e.g. --input-shape image=1,1,192,256.")


MAX_ACTIVATIONS_HELP = ("Activation peak to plan within, e.g. 1MiB or 700KB: with --tile auto the fastest plan "
                        "(latency model) at or below it; no plan fits: exit 5 with the smallest peak found.")


def as_usage_error(validate, *args, **kwargs):
    """Run a library validator of option values: its BadInputError is a usage error (exit 2)."""
    try:
        return validate(*args, **kwargs)
    except BadInputError as exc:
        raise click.UsageError(exc.message) from None


def kernel_options(f):
    """--kernels, --cmsis-nn, --cmsis-core: the C kernel library (codegen/backend.py)."""
    f = click.option("--cmsis-core", "cmsis_core", type=click.Path(file_okay=False), default=None,
                     help="CMSIS Core headers (cmsis_compiler.h) for the ARM builds; default $CMSIS_CORE_PATH.")(f)
    f = click.option("--cmsis-nn", "cmsis_nn", type=click.Path(file_okay=False), default=None,
                     help="CMSIS-NN folder (holds Include/ and Source/); default $CMSIS_NN_PATH.")(f)
    return click.option("--kernels", type=click.Choice(["portable", "cmsis-nn"]), default=None,
                        help="C kernel library [default: cmsis-nn when CMSIS-NN is given and the target "
                             "CPU is a Cortex-M, else portable].")(f)
