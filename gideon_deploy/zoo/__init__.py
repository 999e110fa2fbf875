"""The model zoo: the Gideon reference network and SuperPoint, as torch modules and ONNX.

Torch is imported only when a model is built, so importing this package (and
``gideon-deploy zoo list``) works without it.

API:
- ``list_models() -> [(name, description, defaults)]``
- ``build(name, **options) -> torch.nn.Module`` (in eval mode; seeded weights,
  or ``weights=FILE``). In training mode ``forward`` returns
  GideonOutput(logits, descriptors_raw, descriptors); in eval mode
  (heatmap, descriptors), which is what the ONNX computes. ``forward_train``
  returns GideonOutput in either mode.
- ``export(name, path, *, module=None, adaptive_threshold=None, **options) -> dict``
  writes the ONNX atomically and returns its figures (see stats.py); pass a
  trained ``module`` (built with the same options) to export it instead.
- ``figures(name, **options) -> dict``: the same figures without writing a file.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import BadInputError
from .options import MODEL_INFO, describe_defaults, model_names, options_json, parse_options

__all__ = ["build", "export", "figures", "list_models", "parse_options", "onnx_model"]


def _torch():
    try:
        import torch  # noqa: F401
    except ImportError:
        raise BadInputError("the model zoo needs torch: pip install torch==2.13.0 "
                            "(the CPU build), then pip install -e '.[zoo]'") from None


def list_models() -> list[tuple[str, str, str]]:
    return [(n, MODEL_INFO[n][0], describe_defaults(n)) for n in model_names()]


def _build_from(name: str, opts):
    _torch()
    import torch

    from .gideon import build_gideon
    from .superpoint import build_superpoint

    # nn.Conv2d's constructor draws its default init from the global RNG; fork_rng
    # restores the caller's state, so building a model never disturbs it.
    with torch.random.fork_rng(devices=[]):
        return build_gideon(opts) if name == "gideon" else build_superpoint(opts)


def build(name: str, **options: Any):
    """A torch module of zoo model ``name`` with the given options, in eval mode."""
    return _build_from(name, parse_options(name, **options))


def _metadata(name: str, opts, adaptive_threshold: float | None) -> dict[str, str]:
    meta = {"model": name, "options": options_json(opts),
            "weights": "seeded" if opts.weights is None else Path(opts.weights).name}
    if adaptive_threshold is not None:
        if not 0.0 < float(adaptive_threshold) <= 1.0:
            raise BadInputError(f"--adaptive-threshold {adaptive_threshold}: must be a probability in (0, 1]")
        meta["adaptive_threshold"] = repr(float(adaptive_threshold))
    return meta


def onnx_model(name: str, *, module=None, adaptive_threshold: float | None = None,
               **options: Any) -> tuple[bytes, dict]:
    """(ONNX bytes, figures) of zoo model ``name``; nothing written."""
    import onnx

    from .onnx_export import onnx_bytes
    from .stats import activation_figures, conv_figures

    opts = parse_options(name, **options)
    meta = _metadata(name, opts, adaptive_threshold)
    model = _build_from(name, opts) if module is None else module
    data = onnx_bytes(model, opts.height, opts.width, meta)
    fig = {"model": name, "height": opts.height, "width": opts.width}
    fig.update(conv_figures(model, opts.height, opts.width))
    fig.update(activation_figures(onnx.load_from_string(data)))
    return data, fig


def figures(name: str, **options: Any) -> dict:
    return onnx_model(name, **options)[1]


def export(name: str, path: str | Path, *, module=None, adaptive_threshold: float | None = None,
           **options: Any) -> dict:
    """Write zoo model ``name`` as ONNX to ``path`` (atomically); returns its figures."""
    from ..fileio import check_output_path, write_atomically

    check_output_path(path)
    data, fig = onnx_model(name, module=module, adaptive_threshold=adaptive_threshold, **options)
    fig["path"] = str(write_atomically(path, data))
    fig["bytes"] = len(data)
    return fig
