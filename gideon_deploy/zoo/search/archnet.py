"""The Gideon network of an architecture (space.Arch), as a torch module and as ONNX (torch).

The module has Gideon's layout and names (zoo/gideon.py: ``stem``, ``body.<s>``,
``det_hidden``, ``det_out``, ``desc_hidden``, ``desc_out``); slot s is the
layers.BLOCKS block of its op with the kernel of the op, from the width entering
the slot to the slot's width, and a skip slot is an nn.Identity (no ONNX node).
Because the names are Gideon's, the cost model's per-layer figures of the ONNX
are attributed to the stem, to each slot and to the heads by the node names'
prefixes (``/stem/``, ``/body/body.<s>/``, the rest): costtable.py relies on it.
"""
from __future__ import annotations

import torch
from torch import nn

from ..gideon import StemBodyHeads
from ..layers import BLOCKS
from .space import OPS, Arch, arch_json_text

MODEL = "gideon-arch"


def make_block(op: str, cin: int, cout: int | None, norm: str, act: str) -> nn.Module:
    kind, k = OPS[op]
    if kind is None:
        return nn.Identity()
    if k is None:
        return BLOCKS[kind](cin, cout, norm, act)
    return BLOCKS[kind](cin, cout, norm, act, k)


class ArchGideon(StemBodyHeads):
    def __init__(self, arch: Arch):
        super().__init__()
        self.arch = arch
        widths = arch.widths_in()
        body = nn.Sequential(*[make_block(op, widths[s], w, arch.norm, arch.act)
                               for s, (op, w) in enumerate(arch.blocks)])
        self.build(arch.norm, arch.act, body, widths[-1], arch.desc_dim)


def build_arch(arch: Arch, seed: int = 0) -> ArchGideon:
    """A seeded network of ``arch`` (zoo/init.py's initialisation), in eval mode; the global RNG untouched."""
    from ..init import calibrate_norms, init_convs

    with torch.random.fork_rng(devices=[]):
        model = ArchGideon(arch)
    init_convs(model, seed, linear_outputs=("det_out", "desc_out"))
    calibrate_norms(model, seed)
    return model.eval()


def arch_metadata(arch: Arch, weights: str = "seeded") -> dict[str, str]:
    return {"model": MODEL, "arch": arch_json_text(arch).strip(), "weights": weights}


def arch_onnx(arch: Arch, module: nn.Module | None = None, metadata: dict[str, str] | None = None,
              seed: int = 0) -> bytes:
    """The ONNX bytes of ``module`` (default: the seeded network of ``arch``) at the arch's size."""
    from ..onnx_export import onnx_bytes

    model = build_arch(arch, seed) if module is None else module
    return onnx_bytes(model, arch.height, arch.width, metadata or arch_metadata(arch))


def export_arch(arch: Arch, path, module: nn.Module | None = None, seed: int = 0,
                adaptive_threshold: float | None = None) -> dict:
    """Write the ONNX of ``arch`` atomically; its figures (zoo/stats.py) with path and bytes."""
    import onnx

    from ...fileio import check_output_path, write_atomically
    from ..stats import activation_figures, conv_figures

    check_output_path(path)
    model = build_arch(arch, seed) if module is None else module
    meta = arch_metadata(arch, "seeded" if module is None else "trained")
    if adaptive_threshold is not None:
        meta["adaptive_threshold"] = repr(float(adaptive_threshold))
    data = arch_onnx(arch, model, meta)
    fig = {"model": MODEL, "height": arch.height, "width": arch.width}
    fig.update(conv_figures(model, arch.height, arch.width))
    fig.update(activation_figures(onnx.load_from_string(data)))
    fig["path"] = str(write_atomically(path, data))
    fig["bytes"] = len(data)
    return fig
