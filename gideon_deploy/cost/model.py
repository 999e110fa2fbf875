"""The latency and energy model: a pure function of (graph, memory view, coefficients, clocks).

For each NPU epoch e (see epochs.py) with MACs M_e, streamed elements O_e,
weight bytes W_e and bytes A_e moved to or from external RAM:

    compute_e = max(M_e / (P * eff[class_e]),  O_e / rate[class_e],  I_e / in_rate)   NPU cycles
    memory_e  = W_e * flash_us_per_byte (weights in external flash)
              + A_e * psram_us_per_byte (activations spilled to PSRAM)     us
    t_e       = max(compute_e / f_npu, memory_e) + splits_e * overhead * f_ref / f_npu

P is the peak MAC/cycle of the four convolution accelerators, eff the fitted
efficiency of the op class, rate the fitted output-element throughput and
in_rate the fitted input-element throughput (I_e: elements the epoch reads).
A pool epoch (a pool that reads its input from memory, not fused behind a
convolution) has its own in_rate, the pooling unit's: single_layer.csv's 1x1
layer runs its global pool as a second epoch, 131072 inputs in 0.138 ms.
O_e is the largest output of the epoch's ops: a convolution fused with a pool
streams the convolution's whole output through the pooling unit, so the
convolution's output rate bounds the epoch, not the pool's smaller output
(ST's single-layer runs: conv 3x3 + pool takes the time of the conv alone).
A tiled segment of B row bands runs each of its epochs B times: splits_e
counts them, and its recomputed halo rows add to M_e. The ops of a streamed
stem (plan: Segment.streamed) are chained in one hardware epoch, the way
the NPU chains a convolution and its pool: the first pays the epoch
overhead, the others (``MemoryView.chained``) pay none; their compute terms
still add (no credit is taken for the stages overlapping).
Streaming from flash overlaps compute (the DMA engines run beside the
accelerators), hence the max. A software epoch on the Cortex-M55 costs

    t_e = elements_e * cpu_cycles_per_element[kind] / f_cpu + cpu_epoch_overhead

Energy = average power * latency, with the paper's measured inference current
and supply voltage as the default (coefficients file, `power`).
The bound of an epoch names the largest of its compute, memory and overhead terms.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..ir import Graph, Op
from ..macs import op_macs
from .epochs import CONV_KINDS, group_epochs


@dataclass(frozen=True)
class Coefficients:
    peak_macs_per_cycle: float
    mac_efficiency: dict[str, float]
    out_elems_per_cycle: dict[str, float]
    in_elems_per_cycle: float
    epoch_overhead_us: float
    reference_npu_mhz: float
    flash_us_per_kib: float
    psram_us_per_kib: float
    cpu_cycles_per_element: dict[str, float]
    cpu_epoch_overhead_us: float
    tool_version_factor: dict[str, float]
    power_current_ma: float
    power_voltage_v: float
    pool_in_elems_per_cycle: float | None = None   # input rate of pool epochs; None: in_elems_per_cycle
    sources: dict[str, str] = field(default_factory=dict)

    def in_rate(self, op_class: str) -> float:
        """Input elements per NPU cycle of an epoch of ``op_class`` (the module docstring)."""
        if op_class == "pool" and self.pool_in_elems_per_cycle is not None:
            return self.pool_in_elems_per_cycle
        return self.in_elems_per_cycle

    @property
    def power_mw(self) -> float:
        return self.power_current_ma * self.power_voltage_v


@dataclass(frozen=True)
class Clocks:
    cpu_mhz: float
    npu_mhz: float


@dataclass(frozen=True)
class MemoryView:
    """What the model needs from a plan: where tensors live and what tiling recomputes."""

    psram_tensors: frozenset[str] = frozenset()      # activations spilled to external RAM
    flash_weights: frozenset[str] | None = None      # None: every weight streams from flash
    extra_macs: dict[str, int] = field(default_factory=dict)   # per op, recomputed halo rows
    extra_psram_bytes: dict[str, int] = field(default_factory=dict)
    bands: dict[str, int] = field(default_factory=dict)        # per op, row bands of its tiled segment
    chained: frozenset[str] = frozenset()   # ops whose epoch continues the previous one (streamed stem)

    def weight_in_flash(self, name: str) -> bool:
        return self.flash_weights is None or name in self.flash_weights


@dataclass(frozen=True)
class LayerCost:
    name: str
    kind: str
    op_class: str
    engine: str
    macs: int
    out_elements: int
    weight_bytes: int
    bytes_by_pool: dict[str, int]
    cycles: int            # in the clock of the engine that runs it
    time_us: float
    bound: str             # "compute", "memory", "overhead", "cpu" or "free"


@dataclass(frozen=True)
class Estimate:
    latency_ms: float
    fps: float
    energy_mj: float
    epochs: int
    layers: list[LayerCost]
    profile: str
    clocks: Clocks
    power_mw: float

    def to_json(self) -> dict:
        return {
            "latency_ms": round(self.latency_ms, 6),
            "fps": round(self.fps, 3),
            "energy_mj": round(self.energy_mj, 6),
            "hardware_epochs": self.epochs,
            "profile": self.profile,
            "clocks_mhz": {"cpu": self.clocks.cpu_mhz, "npu": self.clocks.npu_mhz},
            "power_mw": round(self.power_mw, 3),
            "layers": [{
                "name": l.name, "kind": l.kind, "class": l.op_class, "engine": l.engine,
                "macs": l.macs, "out_elements": l.out_elements, "weight_bytes": l.weight_bytes,
                "bytes_by_pool": dict(sorted(l.bytes_by_pool.items())),
                "cycles": l.cycles, "time_us": round(l.time_us, 4), "bound": l.bound,
            } for l in self.layers],
        }


def weight_bytes(graph: Graph, op: Op) -> int:
    """Bytes of an op's constants at int8 (weights) and int32 (biases) -- as deployed."""
    total = 0
    for i, name in enumerate(op.inputs):
        t = graph.tensors.get(name) if name else None
        if t is None or not t.is_const:
            continue
        if op.kind in CONV_KINDS and i == 2:
            total += 4 * t.size
        elif op.kind in CONV_KINDS or op.kind in ("Mul", "Add", "Affine", "PRelu"):
            total += t.size
    return total


def _out_elements(graph: Graph, op: Op) -> int:
    return sum(graph.tensors[o].size for o in op.outputs)


def _streamed_elements(graph: Graph, ops: list[Op]) -> int:
    """The largest output among an epoch's ops: what its widest link streams."""
    return max(_out_elements(graph, op) for op in ops)


@dataclass(frozen=True)
class EpochFeatures:
    """What the cost of one epoch depends on, independent of the coefficients."""

    name: str
    kind: str
    op_class: str
    engine: str
    splits: int
    macs: int
    out_elements: int
    in_elements: int
    weight_bytes: int
    flash_bytes: int
    psram_bytes: int
    sram_bytes: int


def epoch_features(graph: Graph, view: MemoryView | None = None,
                   order: list[str] | None = None) -> list[EpochFeatures]:
    """Group the graph into epochs and measure each (MACs, elements, bytes per pool)."""
    view = view or MemoryView()
    features = []
    for epoch in group_epochs(graph, order):
        anchor, last = epoch.ops[0], epoch.ops[-1]
        flash = sum(weight_bytes(graph, op) for op in epoch.ops
                    if any(view.weight_in_flash(n) for n in op.inputs[1:] if n))
        psram = sum(graph.tensors[n].size for op in epoch.ops
                    for n in list(op.inputs) + list(op.outputs) if n in view.psram_tensors)
        psram += sum(view.extra_psram_bytes.get(op.name, 0) for op in epoch.ops)
        first_in = anchor.inputs[0] if anchor.inputs else ""
        in_elems = sum(graph.tensors[n].size for n in anchor.inputs if n and not graph.tensors[n].is_const)
        sram = sum(graph.tensors[n].size for n in [first_in] + list(last.outputs)
                   if n and n not in view.psram_tensors)
        features.append(EpochFeatures(
            name=anchor.name, kind=anchor.kind, op_class=epoch.anchor_class, engine=epoch.engine,
            splits=0 if anchor.name in view.chained else epoch.splits * view.bands.get(anchor.name, 1),
            macs=sum(op_macs(graph, op) + view.extra_macs.get(op.name, 0) for op in epoch.ops),
            out_elements=_streamed_elements(graph, epoch.ops), in_elements=in_elems,
            weight_bytes=sum(weight_bytes(graph, op) for op in epoch.ops),
            flash_bytes=flash, psram_bytes=psram, sram_bytes=sram))
    return features


def epoch_cost(f: EpochFeatures, c: Coefficients, clocks: Clocks, version_factor: float = 1.0) -> LayerCost:
    """The time of one epoch (the formulas of the module docstring)."""
    pools = {"flash": f.flash_bytes, "psram": f.psram_bytes, "sram": f.sram_bytes}
    if f.engine == "free":
        return LayerCost(f.name, f.kind, "free", "free", 0, f.out_elements, 0, pools, 0, 0.0, "free")
    if f.engine == "cpu":
        per = c.cpu_cycles_per_element.get(f.kind, c.cpu_cycles_per_element["default"])
        cycles = int(round(per * max(f.out_elements, f.in_elements)))
        time_us = (cycles / clocks.cpu_mhz + c.cpu_epoch_overhead_us
                   + f.psram_bytes * c.psram_us_per_kib / 1024)
        return LayerCost(f.name, f.kind, "cpu", "cpu", f.macs, f.out_elements, f.weight_bytes, pools,
                         cycles, time_us * version_factor, "cpu")
    cls = f.op_class
    mac_cycles = f.macs / (c.peak_macs_per_cycle * c.mac_efficiency.get(cls, 1.0)) if f.macs else 0.0
    compute_cycles = max(mac_cycles, f.out_elements / c.out_elems_per_cycle[cls],
                         f.in_elements / c.in_rate(cls))
    compute_us = compute_cycles / clocks.npu_mhz
    memory_us = f.flash_bytes * c.flash_us_per_kib / 1024 + f.psram_bytes * c.psram_us_per_kib / 1024
    overhead_us = f.splits * c.epoch_overhead_us * c.reference_npu_mhz / clocks.npu_mhz
    terms = {"compute": compute_us, "memory": memory_us, "overhead": overhead_us}
    bound = max(sorted(terms), key=lambda k: terms[k])
    time_us = (max(compute_us, memory_us) + overhead_us) * version_factor
    return LayerCost(f.name, f.kind, cls, "npu", f.macs, f.out_elements, f.weight_bytes, pools,
                     int(round(compute_cycles)), time_us, bound)


def estimate_features(features: list[EpochFeatures], coefficients: Coefficients, clocks: Clocks,
                      profile: str, tool_version: str = "4") -> Estimate:
    factor = coefficients.tool_version_factor.get(tool_version.split(".")[0], 1.0)
    layers = [epoch_cost(f, coefficients, clocks, factor) for f in features]
    latency_ms = float(np.sum([l.time_us for l in layers])) / 1000.0
    hw_epochs = sum(f.splits for f in features if f.engine == "npu")
    return Estimate(latency_ms=latency_ms, fps=(1000.0 / latency_ms) if latency_ms > 0 else float("inf"),
                    energy_mj=coefficients.power_mw * latency_ms / 1000.0, epochs=hw_epochs,
                    layers=layers, profile=profile, clocks=clocks, power_mw=coefficients.power_mw)


def estimate_graph(graph: Graph, coefficients: Coefficients, clocks: Clocks, profile: str,
                   view: MemoryView | None = None, order: list[str] | None = None,
                   tool_version: str = "4") -> Estimate:
    """Latency, fps and energy of one inference (see the module docstring)."""
    return estimate_features(epoch_features(graph, view, order), coefficients, clocks, profile, tool_version)
