"""Load the latency model's coefficients: fixed ones (cost.toml) and fitted ones (cost_fit.toml)."""
from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import BadInputError
from ..target import Target
from .model import Coefficients

CONV_CLASSES = ("conv3x3", "conv1x1", "depthwise", "strided")
STREAM_CLASSES = ("pool", "eltwise")


def _read(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise BadInputError(f"latency coefficients file {path} is missing; "
                            "run `gideon-deploy fit-latency` to create cost_fit.toml") from None
    except tomllib.TOMLDecodeError as exc:
        raise BadInputError(f"{path}: not valid TOML: {exc}") from None


def _get(table: dict, key: str, path: Path, kind=float):
    node = table
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise BadInputError(f"{path}: missing key {key!r}")
        node = node[part]
    if kind is float and isinstance(node, (int, float)) and not isinstance(node, bool):
        return float(node)
    if kind is dict and isinstance(node, dict):
        return node
    raise BadInputError(f"{path}: key {key!r} must be a {'number' if kind is float else 'table'}")


def coefficients_from(fixed: dict, fitted: dict, fixed_path: Path, fitted_path: Path,
                      peak_macs_per_cycle: float) -> Coefficients:
    eff = _get(fitted, "fitted.mac_efficiency", fitted_path, dict)
    rates = _get(fitted, "fitted.out_elems_per_cycle", fitted_path, dict)
    versions = _get(fitted, "fitted.tool_version_factor", fitted_path, dict)
    return Coefficients(
        peak_macs_per_cycle=float(peak_macs_per_cycle),
        mac_efficiency={k: float(eff[k]) for k in CONV_CLASSES},
        out_elems_per_cycle={**{k: float(rates["conv"]) for k in CONV_CLASSES},
                             **{k: float(rates["stream"]) for k in STREAM_CLASSES}},
        in_elems_per_cycle=_get(fitted, "fitted.in_elems_per_cycle", fitted_path),
        pool_in_elems_per_cycle=_get(fitted, "fitted.pool_in_elems_per_cycle", fitted_path),
        epoch_overhead_us=_get(fitted, "fitted.epoch_overhead_us", fitted_path),
        reference_npu_mhz=_get(fixed, "npu.reference_npu_mhz", fixed_path),
        flash_us_per_kib=_get(fixed, "memory.flash_us_per_kib", fixed_path),
        psram_us_per_kib=_get(fixed, "memory.psram_us_per_kib", fixed_path),
        cpu_cycles_per_element={k: float(v) for k, v in
                                _get(fixed, "cpu.cycles_per_element", fixed_path, dict).items()},
        cpu_epoch_overhead_us=_get(fixed, "cpu.epoch_overhead_us", fixed_path),
        tool_version_factor={str(k): float(v) for k, v in versions.items()},
        power_current_ma=_get(fixed, "power.current_ma", fixed_path),
        power_voltage_v=_get(fixed, "power.voltage_v", fixed_path),
        sources={"fixed": str(fixed_path), "fitted": str(fitted_path)},
    )


def load_coefficients(target: Target) -> Coefficients:
    """Coefficients of ``target``: cost.toml and cost_fit.toml beside its target.toml."""
    folder = Path(target.path).parent
    fixed_path, fitted_path = folder / "cost.toml", folder / "cost_fit.toml"
    return coefficients_from(_read(fixed_path), _read(fitted_path), fixed_path, fitted_path,
                             target.npu.macs_per_cycle)


def load_fixed(target: Target) -> tuple[dict, Path]:
    path = Path(target.path).parent / "cost.toml"
    return _read(path), path
