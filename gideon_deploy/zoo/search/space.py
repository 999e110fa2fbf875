"""The search space of the architecture search and the architecture JSON (no torch).

A network of the space is Gideon's skeleton (zoo/gideon.py): the fixed stem
(three 3x3 stride-2 conv-norm-act, 1 -> 16 -> 32 -> 64 channels, to H/8), a body
of ``slots`` searchable blocks at H/8, and the two heads (3x3 conv-norm-act to
128, then 1x1 to 65 logits / to D descriptors). Every slot chooses one
*candidate* (op, width):

| op | block (zoo/layers.py) |
|---|---|
| conv3, conv5 | k x k conv-norm-act |
| residual3, residual5 | two k x k conv-norm, identity or 1x1 skip |
| bottleneck3, bottleneck5 | 1x1 to width/2, k x k, 1x1 back, identity or 1x1 skip |
| inception | the four parallel paths (1x1; 1x1-3x3; 1x1-5x5; max-pool-1x1), concatenated |
| skip | no block: the slot passes its input through (its width is the input's) |

with a width among ``widths`` (default 64, 96, 128) for every op but skip. The
width entering slot s is the width of the last non-skip slot before it (64, the
stem's, if none). Norm (affine or batchnorm) and activation (relu or pwl) are
one choice for the whole network, as in the paper's ablations; both fold into
the convolutions, so neither changes the cost model's figures.

Architecture JSON (``zoo search -o arch.json``; ``zoo export --arch``, ``zoo
distill --arch`` read it)::

    {"format": "gideon-arch", "version": 1, "norm": "affine", "act": "relu",
     "desc_dim": 64, "height": 192, "width": 256,
     "blocks": [{"op": "inception", "width": 96}, {"op": "skip"}, ...],
     "search": {...}}                  # optional: what the search expected

``load_arch`` validates it and raises BadInputError naming the file and the field.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...errors import BadInputError
from ..options import ACTS, DESC_DIM_RANGE, NORMS, SIZE_RANGE

FORMAT = "gideon-arch"
VERSION = 1
STEM_WIDTH = 64
# op -> (block kind of layers.BLOCKS or None for skip, kernel size or None)
OPS: dict[str, tuple[str | None, int | None]] = {
    "conv3": ("conv", 3), "conv5": ("conv", 5),
    "residual3": ("residual", 3), "residual5": ("residual", 5),
    "bottleneck3": ("bottleneck", 3), "bottleneck5": ("bottleneck", 5),
    "inception": ("inception", None),
    "skip": (None, None),
}
DEFAULT_WIDTHS = (64, 96, 128)
DEFAULT_SLOTS = 4
MAX_SLOTS = 8
WIDTH_RANGE = (16, 512)

Candidate = tuple[str, int | None]          # (op, width); width None for skip


@dataclass(frozen=True)
class Arch:
    blocks: tuple[Candidate, ...]
    norm: str = "affine"
    act: str = "relu"
    desc_dim: int = 64
    height: int = 192
    width: int = 256

    def widths_in(self) -> list[int]:
        """The width entering each slot, then the width entering the heads."""
        out, c = [], STEM_WIDTH
        for op, w in self.blocks:
            out.append(c)
            c = c if op == "skip" else int(w)
        return out + [c]

    def to_json(self, search: dict | None = None) -> dict:
        d: dict[str, Any] = {"format": FORMAT, "version": VERSION, "norm": self.norm, "act": self.act,
                             "desc_dim": self.desc_dim, "height": self.height, "width": self.width,
                             "blocks": [{"op": op} if op == "skip" else {"op": op, "width": w}
                                        for op, w in self.blocks]}
        if search is not None:
            d["search"] = search
        return d


@dataclass(frozen=True)
class Space:
    """Slots, the ops and widths each slot chooses from, and the network-wide options."""

    slots: int = DEFAULT_SLOTS
    ops: tuple[str, ...] = tuple(OPS)
    widths: tuple[int, ...] = DEFAULT_WIDTHS
    norm: str = "affine"
    act: str = "relu"
    desc_dim: int = 64
    height: int = 192
    width: int = 256

    def __post_init__(self):
        check_space(self)

    def candidates(self) -> list[Candidate]:
        """The choices of every slot, in a fixed order (skip last)."""
        out: list[Candidate] = [(op, w) for op in self.ops if op != "skip" for w in self.widths]
        return out + ([("skip", None)] if "skip" in self.ops else [])

    def input_widths(self) -> tuple[int, ...]:
        """Every width that can enter a slot or the heads (the stem's and the candidates')."""
        return tuple(sorted({STEM_WIDTH, *self.widths}))

    def arch(self, choice: list[int] | tuple[int, ...]) -> Arch:
        cands = self.candidates()
        return Arch(tuple(cands[i] for i in choice), self.norm, self.act, self.desc_dim, self.height, self.width)


def _fail(source: str, msg: str) -> BadInputError:
    return BadInputError(f"{source}: {msg}")


def check_space(s: Space) -> None:
    if not 1 <= s.slots <= MAX_SLOTS:
        raise BadInputError(f"--slots {s.slots}: must be in 1..{MAX_SLOTS}")
    unknown = [o for o in s.ops if o not in OPS]
    if unknown or not [o for o in s.ops if o != "skip"]:
        raise BadInputError(f"--ops {','.join(s.ops)}: choose at least one block among {', '.join(OPS)}")
    for w in s.widths:
        if not WIDTH_RANGE[0] <= w <= WIDTH_RANGE[1] or w % 8:
            lo, hi = WIDTH_RANGE
            raise BadInputError(f"--widths {w}: each width must be a multiple of 8 in {lo}..{hi}")
    if not s.widths or len(set(s.widths)) != len(s.widths):
        raise BadInputError(f"--widths {s.widths}: give distinct widths")
    if s.norm not in NORMS or s.act not in ACTS:
        raise BadInputError(f"--norm {s.norm} / --act {s.act}: choose among {NORMS} / {ACTS}")


def _int(d: dict, key: str, lo: int, hi: int, source: str, multiple: int = 1) -> int:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi or v % multiple:
        raise _fail(source, f"'{key}' must be an integer in {lo}..{hi}"
                    + (f", a multiple of {multiple}" if multiple > 1 else "") + f" (got {v!r})")
    return v


def arch_from_json(d: Any, source: str = "arch") -> Arch:
    """Validate a parsed architecture JSON object."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise _fail(source, f"not a Gideon architecture (expected \"format\": \"{FORMAT}\")")
    if d.get("version") != VERSION:
        raise _fail(source, f"architecture version {d.get('version')!r} is not supported (expected {VERSION})")
    for key, allowed in (("norm", NORMS), ("act", ACTS)):
        if d.get(key) not in allowed:
            raise _fail(source, f"'{key}' must be one of {', '.join(allowed)} (got {d.get(key)!r})")
    desc = _int(d, "desc_dim", *DESC_DIM_RANGE, source)
    h = _int(d, "height", *SIZE_RANGE, source, 8)
    w = _int(d, "width", *SIZE_RANGE, source, 8)
    blocks = d.get("blocks")
    if not isinstance(blocks, list) or not 1 <= len(blocks) <= MAX_SLOTS:
        raise _fail(source, f"'blocks' must be a list of 1..{MAX_SLOTS} blocks")
    out: list[Candidate] = []
    for i, b in enumerate(blocks):
        where = f"{source}: blocks[{i}]"
        if not isinstance(b, dict) or b.get("op") not in OPS:
            raise BadInputError(f"{where}: 'op' must be one of {', '.join(OPS)} (got {b!r})")
        if b["op"] == "skip":
            if "width" in b:
                raise BadInputError(f"{where}: a skip has no 'width' (it keeps its input's)")
            out.append(("skip", None))
            continue
        out.append((b["op"], _int(b, "width", *WIDTH_RANGE, where, 8)))
    return Arch(tuple(out), d["norm"], d["act"], desc, h, w)


def load_arch(path: str | Path) -> Arch:
    p = Path(path)
    if not p.is_file():
        raise BadInputError(f"--arch {p}: no such file")
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BadInputError(f"--arch {p}: not readable JSON ({e})") from None
    return arch_from_json(data, f"--arch {p}")


def arch_json_text(arch: Arch, search: dict | None = None) -> str:
    return json.dumps(arch.to_json(search), indent=2, sort_keys=True) + "\n"
