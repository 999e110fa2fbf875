"""The hardware target: memories, pools, clocks and the NPU, read from a TOML file.

``load_target("stm32n6")`` reads ``targets/stm32n6/target.toml``; any other
argument is a path to a target file. Parsing is strict: an unknown key, a
missing field or a value of the wrong type raises BadInputError naming the key
and the file. The file format is described in ``targets/README.md``.

A *region* is a physical memory (base, size). A *pool* is what the planner
places tensors into: a window of one region or of several contiguous regions
(ST's "virtual memory pools"), with what it may hold (activations, weights,
scratch), its alignment, bandwidth, NPU reachability and a priority. Pools with
``spill = true`` (external PSRAM) take activations only when nothing on chip
fits; ``read_only`` pools (flash) take weights only.

Sizes are written as strings and parsed by :func:`parse_size`: ``"624 KiB"``,
``"1MiB"``, ``"700KB"``; KiB/MiB/GiB are powers of 1024 and KB/MB/GB powers of
1000 (IEC/SI), ``B`` or no unit is bytes; fractions are rounded down to a byte.
"""
from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import BadInputError
from .paths import targets_dir

HOLDS = ("activations", "weights", "scratch")
_UNITS = {"": 1, "B": 1, "KB": 1000, "MB": 1000 ** 2, "GB": 1000 ** 3,
          "KIB": 1024, "MIB": 1024 ** 2, "GIB": 1024 ** 3}
_SIZE_RE = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*([A-Za-z]*)\s*$")


def parse_size(text: str | int, what: str = "size") -> int:
    """Bytes in a size like ``"1MiB"``, ``"700KB"``, ``"624 KiB"`` or ``4096``."""
    if isinstance(text, bool):
        raise BadInputError(f"{what}: expected a size like '700KB' or '1MiB', got {text!r}")
    if isinstance(text, int):
        if text < 0:
            raise BadInputError(f"{what}: a size cannot be negative ({text})")
        return text
    match = _SIZE_RE.match(str(text))
    unit = match.group(2).upper() if match else None
    if match is None or unit not in _UNITS:
        raise BadInputError(f"{what}: cannot read {text!r} as a size; write e.g. '700KB', "
                            "'624 KiB', '1MiB' or a number of bytes (KiB/MiB = 1024-based, KB/MB = 1000-based)")
    return int(math.floor(float(match.group(1)) * _UNITS[unit]))


def format_size(nbytes: int) -> str:
    """A short human form: ``1.50 MiB``, ``827.2 KiB``, ``96 B``."""
    if nbytes >= 1024 ** 2:
        return f"{nbytes / 1024 ** 2:.2f} MiB"
    if nbytes >= 1024:
        return f"{nbytes / 1024:.1f} KiB"
    return f"{nbytes} B"


@dataclass(frozen=True)
class Region:
    name: str
    base: int
    size: int
    on_chip: bool
    source: str


@dataclass(frozen=True)
class Pool:
    name: str
    regions: tuple[str, ...]
    base: int
    size: int
    holds: tuple[str, ...]
    on_chip: bool
    npu_reachable: bool
    priority: int
    alignment: int
    bandwidth_mb_s: float
    spill: bool
    read_only: bool
    source: str

    def may_hold(self, what: str) -> bool:
        return what in self.holds


@dataclass(frozen=True)
class Profile:
    name: str
    cpu_mhz: float
    npu_mhz: float
    npu_ram_mhz: float | None
    noc_mhz: float | None
    xspi_mhz: float | None
    source: str


@dataclass(frozen=True)
class NpuLimits:
    max_kernel_height: int
    max_kernel_width_stride1: int
    max_pool_window: int
    max_line_buffer_width_x_channels: int
    source: str


@dataclass(frozen=True)
class Npu:
    name: str
    stream_engines: int
    conv_accelerators: int
    mac_clusters_per_accelerator: int
    activation_units: int
    arithmetic_units: int
    pooling_units: int
    decompression_units: int
    axi_master_ports: int
    peak_gops: float
    macs_per_cycle: int
    epoch_cpu_overhead_us: tuple[float, ...]
    weights_format: str
    activations_format: str
    ops: tuple[str, ...]
    limits: NpuLimits
    source: str


@dataclass(frozen=True)
class Cpu:
    core: str
    role: str
    ops: tuple[str, ...]
    source: str


@dataclass(frozen=True)
class Target:
    name: str
    board: str
    description: str
    default_profile: str
    weights_policy: str
    regions: dict[str, Region]
    pools: dict[str, Pool]
    profiles: dict[str, Profile]
    npu: Npu
    cpu: Cpu
    path: Path
    cost: dict[str, Any] = field(default_factory=dict)

    def profile(self, name: str | None = None) -> Profile:
        name = name or self.default_profile
        if name not in self.profiles:
            raise BadInputError(f"target {self.name!r} has no profile {name!r}; "
                                f"choose one of {sorted(self.profiles)}")
        return self.profiles[name]

    def activation_pools(self) -> list[Pool]:
        """Pools that may hold activations, on-chip first then spill pools, by priority."""
        pools = [p for p in self.pools.values() if p.may_hold("activations") and not p.read_only]
        return sorted(pools, key=lambda p: (p.spill, p.priority, p.name))

    def onchip_activation_bytes(self) -> int:
        return sum(p.size for p in self.activation_pools() if not p.spill)

    def weight_pools(self) -> list[Pool]:
        return sorted((p for p in self.pools.values() if p.may_hold("weights")),
                      key=lambda p: (not p.on_chip, p.priority, p.name))


def load_target(name_or_path: str | Path) -> Target:
    """The target named ``name_or_path`` (a directory under targets/) or read from that TOML file."""
    path = _resolve(name_or_path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise BadInputError(f"cannot read target file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise BadInputError(f"target file {path} is not valid TOML: {exc}") from None
    return _build_target(_Reader(data, path, ""), path)


def _resolve(name_or_path: str | Path) -> Path:
    text = str(name_or_path)
    if "/" not in text and "\\" not in text and not text.endswith(".toml"):
        path = targets_dir() / text / "target.toml"
        if not path.is_file():
            known = sorted(p.name for p in targets_dir().iterdir() if (p / "target.toml").is_file())
            raise BadInputError(f"unknown target {text!r}: known targets are {known}, "
                                "or pass the path of a target .toml file")
        return path
    path = Path(text)
    if path.is_dir():
        path = path / "target.toml"
    if not path.is_file():
        raise BadInputError(f"target file {path} does not exist")
    return path


class _Reader:
    """Strict typed access to one TOML table; ``done()`` rejects keys nobody asked for."""

    def __init__(self, table: Any, path: Path, where: str):
        self.path, self.where = path, where
        if not isinstance(table, dict):
            raise BadInputError(f"{path}: {where or 'the file'} must be a table")
        self.table, self.used = table, set()

    def _key(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def get(self, key: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise BadInputError(f"{self.path}: missing field {self._key(key)!r}")
            return default
        value = self.table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(value, bool) and bool not in kinds:
            ok = False
        else:
            ok = isinstance(value, kinds)
        if not ok:
            names = "/".join(k.__name__ for k in kinds)
            raise BadInputError(f"{self.path}: field {self._key(key)!r} must be {names}, "
                                f"got {type(value).__name__} {value!r}")
        return value

    def size(self, key: str, default: Any = ...) -> int:
        value = self.get(key, (str, int), default)
        return value if value is None else parse_size(value, f"{self.path}: field {self._key(key)!r}")

    def strings(self, key: str, default: Any = ...) -> tuple[str, ...]:
        value = self.get(key, list, default)
        if any(not isinstance(v, str) for v in value):
            raise BadInputError(f"{self.path}: field {self._key(key)!r} must be a list of strings")
        return tuple(value)

    def numbers(self, key: str) -> tuple[float, ...]:
        value = self.get(key, list)
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
            raise BadInputError(f"{self.path}: field {self._key(key)!r} must be a list of numbers")
        return tuple(value)

    def sub(self, key: str, where: str | None = None) -> "_Reader":
        return _Reader(self.get(key, dict), self.path, where or self._key(key))

    def done(self) -> None:
        unknown = sorted(set(self.table) - self.used)
        if unknown:
            raise BadInputError(f"{self.path}: unknown key {self._key(unknown[0])!r} "
                                f"(known keys here: {sorted(self.used)})")


def _build_target(r: _Reader, path: Path) -> Target:
    schema = r.get("schema", int)
    if schema != 1:
        raise BadInputError(f"{path}: schema {schema} is not supported (this gideon-deploy reads schema 1)")
    regions = _named(r, "region", _build_region)
    pools = _named(r, "pool", lambda rr: _build_pool(rr, regions))
    pr = r.sub("profile")
    profiles = {name: _build_profile(pr.sub(name), name) for name in sorted(pr.table)}
    npu = _build_npu(r.sub("npu"))
    cpu = _build_cpu(r.sub("cpu"))
    cost = r.get("cost", dict, {})
    target = Target(
        name=r.get("name", str), board=r.get("board", str), description=r.get("description", str),
        default_profile=r.get("default_profile", str), weights_policy=r.get("weights_policy", str),
        regions=regions, pools=pools, profiles=profiles, npu=npu, cpu=cpu, path=path, cost=cost)
    r.done()
    _check_target(target)
    return target


def _named(r: _Reader, key: str, build) -> dict:
    items = r.get(key, list)
    result = {}
    for i, table in enumerate(items):
        item = build(_Reader(table, r.path, f"{key}[{i}]"))
        if item.name in result:
            raise BadInputError(f"{r.path}: {key} {item.name!r} is defined twice")
        result[item.name] = item
    return result


def _build_region(r: _Reader) -> Region:
    region = Region(name=r.get("name", str), base=r.get("base", int), size=r.size("size"),
                    on_chip=r.get("on_chip", bool), source=r.get("source", str))
    r.done()
    return region


def _build_pool(r: _Reader, regions: dict[str, Region]) -> Pool:
    name = r.get("name", str)
    parts = r.strings("regions")
    for part in parts:
        if part not in regions:
            raise BadInputError(f"{r.path}: pool {name!r} names unknown region {part!r}")
    chain = [regions[p] for p in parts]
    for a, b in zip(chain, chain[1:]):
        if a.base + a.size != b.base:
            raise BadInputError(f"{r.path}: pool {name!r}: regions {a.name} and {b.name} are not contiguous")
    span = sum(p.size for p in chain)
    offset = r.size("offset", 0)
    size = r.size("size", span - offset)
    if offset + size > span:
        raise BadInputError(f"{r.path}: pool {name!r} (offset {offset} + size {size}) is larger "
                            f"than its regions ({span} bytes)")
    holds = r.strings("holds")
    for h in holds:
        if h not in HOLDS:
            raise BadInputError(f"{r.path}: pool {name!r} holds {h!r}; allowed: {list(HOLDS)}")
    alignment = r.get("alignment", int)
    if alignment <= 0 or alignment & (alignment - 1):
        raise BadInputError(f"{r.path}: pool {name!r} alignment {alignment} must be a power of two")
    pool = Pool(name=name, regions=parts, base=chain[0].base + offset, size=size, holds=holds,
                on_chip=all(p.on_chip for p in chain), npu_reachable=r.get("npu_reachable", bool),
                priority=r.get("priority", int), alignment=alignment,
                bandwidth_mb_s=float(r.get("bandwidth_mb_s", (int, float))),
                spill=r.get("spill", bool, False), read_only=r.get("read_only", bool, False),
                source=r.get("source", str))
    r.done()
    return pool


def _build_profile(r: _Reader, name: str) -> Profile:
    num = (int, float)
    profile = Profile(name=name, cpu_mhz=r.get("cpu_mhz", num), npu_mhz=r.get("npu_mhz", num),
                      npu_ram_mhz=r.get("npu_ram_mhz", num, None), noc_mhz=r.get("noc_mhz", num, None),
                      xspi_mhz=r.get("xspi_mhz", num, None), source=r.get("source", str))
    r.done()
    return profile


def _build_npu(r: _Reader) -> Npu:
    lr = r.sub("limits")
    limits = NpuLimits(max_kernel_height=lr.get("max_kernel_height", int),
                       max_kernel_width_stride1=lr.get("max_kernel_width_stride1", int),
                       max_pool_window=lr.get("max_pool_window", int),
                       max_line_buffer_width_x_channels=lr.get("max_line_buffer_width_x_channels", int),
                       source=lr.get("source", str))
    lr.done()
    npu = Npu(name=r.get("name", str), stream_engines=r.get("stream_engines", int),
              conv_accelerators=r.get("conv_accelerators", int),
              mac_clusters_per_accelerator=r.get("mac_clusters_per_accelerator", int),
              activation_units=r.get("activation_units", int), arithmetic_units=r.get("arithmetic_units", int),
              pooling_units=r.get("pooling_units", int), decompression_units=r.get("decompression_units", int),
              axi_master_ports=r.get("axi_master_ports", int), peak_gops=r.get("peak_gops", (int, float)),
              macs_per_cycle=r.get("macs_per_cycle", int), epoch_cpu_overhead_us=r.numbers("epoch_cpu_overhead_us"),
              weights_format=r.get("weights_format", str), activations_format=r.get("activations_format", str),
              ops=r.strings("ops"), limits=limits, source=r.get("source", str))
    r.done()
    return npu


def _build_cpu(r: _Reader) -> Cpu:
    cpu = Cpu(core=r.get("core", str), role=r.get("role", str), ops=r.strings("ops"), source=r.get("source", str))
    r.done()
    return cpu


def _check_target(t: Target) -> None:
    if t.default_profile not in t.profiles:
        raise BadInputError(f"{t.path}: default_profile {t.default_profile!r} is not one of {sorted(t.profiles)}")
    if t.weights_policy not in ("sram-if-room", "flash"):
        raise BadInputError(f"{t.path}: weights_policy {t.weights_policy!r} must be 'sram-if-room' or 'flash'")
    if not any(not p.spill for p in t.activation_pools()):
        raise BadInputError(f"{t.path}: no on-chip pool holds activations")
    if not t.weight_pools():
        raise BadInputError(f"{t.path}: no pool holds weights")
    for p in t.pools.values():
        if p.read_only and p.may_hold("activations"):
            raise BadInputError(f"{t.path}: read-only pool {p.name!r} cannot hold activations")
