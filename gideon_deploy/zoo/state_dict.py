"""Reading a user's state-dict file for a zoo model, with errors that name what is wrong (torch).

Accepted: a file written by ``torch.save(state_dict)`` (MagicLeap's
superpoint_v1.pth is one), or a checkpoint dict holding it under
``state_dict``, ``model_state_dict`` or ``model``; a ``module.`` prefix (from
DataParallel) is stripped. Loaded with ``weights_only=True``: no code runs.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import torch

from ..errors import BadInputError

_WRAPPER_KEYS = ("state_dict", "model_state_dict", "model")
_OPTIONAL_SUFFIX = "num_batches_tracked"


def _read(path: Path) -> object:
    if not path.is_file():
        raise BadInputError(f"--weights {path}: no such file")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is the file's fault
        raise BadInputError(f"--weights {path}: torch.load(weights_only=True) cannot read it "
                            f"({type(exc).__name__}); give a state dict saved with "
                            "torch.save(model.state_dict(), FILE)") from None


def _unwrap(obj: object, path: Path) -> dict:
    if isinstance(obj, Mapping):
        for key in _WRAPPER_KEYS:
            if isinstance(obj.get(key), Mapping):
                obj = obj[key]
                break
    if not isinstance(obj, Mapping) or not all(isinstance(v, torch.Tensor) for v in obj.values()):
        raise BadInputError(f"--weights {path}: expected a dict of tensor names to tensors "
                            "(a state dict), found something else")
    sd = {str(k): v for k, v in obj.items()}
    if sd and all(k.startswith("module.") for k in sd):
        sd = {k[len("module."):]: v for k, v in sd.items()}
    return sd


def _problems(sd: dict, expected: Mapping[str, torch.Tensor]) -> list[str]:
    missing = sorted(k for k in expected if k not in sd and not k.endswith(_OPTIONAL_SUFFIX))
    unexpected = sorted(k for k in sd if k not in expected)
    wrong = sorted(f"{k} {tuple(sd[k].shape)} (expected {tuple(expected[k].shape)})"
                   for k in sd if k in expected and tuple(sd[k].shape) != tuple(expected[k].shape))
    problems = []
    for label, items in (("missing", missing), ("unexpected", unexpected), ("wrong shape", wrong)):
        if items:
            shown = ", ".join(items[:8]) + (f", ... ({len(items)} in all)" if len(items) > 8 else "")
            problems.append(f"{label}: {shown}")
    return problems


def load_state_dict_file(path: str | Path, expected: Mapping[str, torch.Tensor], model: str) -> dict:
    """The state dict in ``path``, checked against ``expected`` key by key and shape by shape."""
    path = Path(path)
    sd = _unwrap(_read(path), path)
    problems = _problems(sd, expected)
    if problems:
        raise BadInputError(f"--weights {path} does not fit zoo model {model!r} with these options: "
                            + "; ".join(problems))
    bad = sorted(k for k, v in sd.items() if v.is_floating_point() and not bool(torch.isfinite(v).all()))
    if bad:
        raise BadInputError(f"--weights {path}: values are not finite (NaN or inf) in {', '.join(bad[:8])}; "
                            "the file holds a diverged or corrupt model")
    out = {}
    for key, ref in expected.items():
        value = sd.get(key, ref)
        out[key] = value.to(ref.dtype) if value.is_floating_point() else value
    return out
