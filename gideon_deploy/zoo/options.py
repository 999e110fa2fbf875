"""The zoo's models, their options and defaults, validated without torch.

Each model has a frozen options dataclass; ``parse_options(name, **options)``
checks names, types and ranges and returns it, raising BadInputError with the
option's command-line spelling and the allowed values. ``zoo list`` and the CLI
read MODEL_INFO, so both work on a machine without torch.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any

from ..errors import BadInputError

BLOCK_KINDS = ("conv", "residual", "bottleneck", "inception")
NORMS = ("affine", "batchnorm")
ACTS = ("relu", "pwl")
DEFAULT_BLOCKS = ("inception", "residual", "inception", "residual")
DESC_DIM_RANGE = (8, 512)
SIZE_RANGE = (8, 4096)
CHANNELS_RANGE = (16, 512)


@dataclass(frozen=True)
class GideonOptions:
    """Options of the Gideon reference network (defaults = the paper's deployed model)."""

    norm: str = "affine"
    act: str = "relu"
    desc_dim: int = 64
    height: int = 192
    width: int = 256
    blocks: tuple[str, ...] = DEFAULT_BLOCKS
    channels: int = 96
    seed: int = 0
    weights: str | None = None


@dataclass(frozen=True)
class SuperPointOptions:
    """Options of SuperPoint in the MagicLeap layout."""

    height: int = 192
    width: int = 256
    seed: int = 0
    weights: str | None = None


MODEL_INFO = {
    "gideon": ("Gideon reference network (paper): fast stem to 1/8, searchable body, "
               "65-ch detector + L2-normalised descriptor heads", GideonOptions),
    "superpoint": ("SuperPoint, MagicLeap layout (conv1a..conv4b, convPa/Pb, convDa/Db), "
                   "256-d descriptors; --weights loads superpoint_v1.pth", SuperPointOptions),
}


def model_names() -> list[str]:
    return sorted(MODEL_INFO)


def flag(field_name: str) -> str:
    """The command-line spelling of an option: desc_dim -> --desc-dim."""
    return "--" + field_name.replace("_", "-")


def _check_name(name: str) -> type:
    if name not in MODEL_INFO:
        raise BadInputError(f"unknown zoo model {name!r}; choose one of: {', '.join(model_names())}")
    return MODEL_INFO[name][1]


def _int_in(value: Any, name: str, lo: int, hi: int, multiple: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        try:
            value = int(str(value), 10)
        except ValueError:
            raise BadInputError(f"{flag(name)} {value!r}: expected an integer") from None
    if not lo <= value <= hi or value % multiple:
        extra = f" and a multiple of {multiple}" if multiple > 1 else ""
        raise BadInputError(f"{flag(name)} {value}: must be in {lo}..{hi}{extra}")
    return value


def _choice(value: Any, name: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise BadInputError(f"{flag(name)} {value!r}: choose one of {', '.join(allowed)}")
    return value


def parse_blocks(value: Any) -> tuple[str, ...]:
    """A block list from 'inception,residual,...' or a sequence of names."""
    items = value.split(",") if isinstance(value, str) else list(value)
    blocks = tuple(str(b).strip().lower() for b in items if str(b).strip())
    if not blocks:
        raise BadInputError(f"--blocks {value!r}: give at least one block, e.g. "
                            f"--blocks {','.join(DEFAULT_BLOCKS)}")
    for b in blocks:
        if b not in BLOCK_KINDS:
            raise BadInputError(f"--blocks: unknown block {b!r}; choose among {', '.join(BLOCK_KINDS)}")
    if len(blocks) > 16:
        raise BadInputError(f"--blocks: {len(blocks)} blocks given, at most 16 are supported")
    return blocks


def _validate(cls: type, values: dict[str, Any]) -> dict[str, Any]:
    out = dict(values)
    if "norm" in out:
        out["norm"] = _choice(out["norm"], "norm", NORMS)
    if "act" in out:
        out["act"] = _choice(out["act"], "act", ACTS)
    if "desc_dim" in out:
        out["desc_dim"] = _int_in(out["desc_dim"], "desc_dim", *DESC_DIM_RANGE)
    for key in ("height", "width"):
        if key in out:
            out[key] = _int_in(out[key], key, *SIZE_RANGE, multiple=8)
    if "channels" in out:
        out["channels"] = _int_in(out["channels"], "channels", *CHANNELS_RANGE, multiple=8)
    if "seed" in out:
        out["seed"] = _int_in(out["seed"], "seed", 0, 2**63 - 1)
    if "blocks" in out:
        out["blocks"] = parse_blocks(out["blocks"])
    if out.get("weights") is not None:
        out["weights"] = str(out["weights"])
    return out


def parse_options(name: str, **options: Any):
    """Validated options of model ``name``; None values mean 'use the default'."""
    cls = _check_name(name)
    known = {f.name for f in dataclasses.fields(cls)}
    given = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(set(given) - known)
    if unknown:
        raise BadInputError(f"zoo model {name!r} has no option {', '.join(flag(k) for k in unknown)}; "
                            f"its options are {', '.join(flag(k) for k in sorted(known))}")
    return cls(**_validate(cls, given))


def options_json(opts) -> str:
    """Stable JSON of the options (sorted keys, tuples as lists), for metadata."""
    return json.dumps(dataclasses.asdict(opts), sort_keys=True, separators=(",", ":"))


def describe_defaults(name: str) -> str:
    cls = _check_name(name)
    parts = []
    for f in dataclasses.fields(cls):
        value = f.default
        if isinstance(value, tuple):
            value = ",".join(value)
        parts.append(f"{flag(f.name)} {'none' if value is None else value}")
    return " ".join(parts)
