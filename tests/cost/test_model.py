"""The latency model on one-op graphs, by hand: each op class, monotonicity, clock scaling."""
from __future__ import annotations

import math

import numpy as np
import pytest

from gideon_deploy.cost.epochs import group_epochs, op_class
from gideon_deploy.cost.model import Clocks, Coefficients, MemoryView, estimate_graph
from gideon_deploy.ir import Graph, Op, Tensor

COEFFS = Coefficients(
    peak_macs_per_cycle=288.0,
    mac_efficiency={"conv3x3": 0.5, "conv1x1": 0.25, "depthwise": 0.05, "strided": 0.25},
    out_elems_per_cycle={"conv3x3": 1.0, "conv1x1": 1.0, "depthwise": 1.0, "strided": 1.0,
                         "pool": 2.0, "eltwise": 2.0},
    in_elems_per_cycle=64.0,
    epoch_overhead_us=20.0, reference_npu_mhz=1000.0, flash_us_per_kib=2.65, psram_us_per_kib=5.0,
    cpu_cycles_per_element={"default": 8.0, "Softmax": 40.0}, cpu_epoch_overhead_us=5.0,
    tool_version_factor={"2": 1.1, "4": 1.0}, power_current_ma=274.6, power_voltage_v=1.8)
OVERDRIVE = Clocks(cpu_mhz=800.0, npu_mhz=1000.0)


def conv_graph(cin=32, cout=64, hw=32, k=3, stride=1, group=1, act=True) -> Graph:
    out_hw = (hw + 2 * (k // 2) - k) // stride + 1
    w = np.zeros((cout, cin // group, k, k), np.float32)
    b = np.zeros((cout,), np.float32)
    attrs = {"kernel_shape": (k, k), "strides": (stride, stride), "pads": (k // 2,) * 4,
             "dilations": (1, 1), "group": group}
    if act:
        attrs["clamp"] = (0.0, math.inf)
    tensors = {"x": Tensor("x", (1, cin, hw, hw)), "w": Tensor("w", w.shape, data=w),
               "b": Tensor("b", b.shape, data=b), "y": Tensor("y", (1, cout, out_hw, out_hw))}
    return Graph(tensors, (Op("Conv", "conv", ("x", "w", "b"), ("y",), attrs),), ("x",), ("y",))


def test_dense_3x3_is_compute_bound_by_hand():
    g = conv_graph()
    est = estimate_graph(g, COEFFS, OVERDRIVE, "dk-overdrive", view=MemoryView(flash_weights=frozenset()))
    macs = 64 * 32 * 32 * 32 * 9
    compute_us = macs / (288 * 0.5) / 1000.0          # 131.07 us
    assert est.layers[0].macs == macs and est.layers[0].bound == "compute"
    assert est.latency_ms == pytest.approx((compute_us + 20.0) / 1000.0)
    assert est.energy_mj == pytest.approx(274.6 * 1.8 * est.latency_ms / 1000.0)


def test_few_channels_are_output_rate_bound():
    g = conv_graph(cin=3, cout=16, hw=64)
    est = estimate_graph(g, COEFFS, OVERDRIVE, "x", view=MemoryView(flash_weights=frozenset()))
    # 16*64*64 outputs at 1 per cycle = 65.536 us; MACs would take only 27/144 of that.
    assert est.layers[0].cycles == 16 * 64 * 64
    assert est.latency_ms == pytest.approx((65.536 + 20.0) / 1000.0)


def test_weights_streaming_from_flash_can_bound_an_epoch():
    g = conv_graph(cin=256, cout=256, hw=2, k=3)
    in_flash = estimate_graph(g, COEFFS, OVERDRIVE, "x")
    in_sram = estimate_graph(g, COEFFS, OVERDRIVE, "x", view=MemoryView(flash_weights=frozenset()))
    wbytes = 256 * 256 * 9 + 4 * 256
    assert in_flash.layers[0].bound == "memory"
    assert in_flash.latency_ms == pytest.approx((wbytes * 2.65 / 1024 + 20.0) / 1000.0)
    assert in_sram.latency_ms < in_flash.latency_ms


@pytest.mark.parametrize("kwargs, cls", [
    ({}, "conv3x3"), ({"k": 1}, "conv1x1"), ({"group": 32, "cout": 32}, "depthwise"),
    ({"stride": 2}, "strided")])
def test_op_classes(kwargs, cls):
    g = conv_graph(**kwargs)
    assert op_class(g.ops[0], g) == cls


def test_tall_kernels_split_into_epochs():
    g = conv_graph(k=7)
    (epoch,) = group_epochs(g)
    assert epoch.splits == 3


def test_more_macs_never_faster_and_spilling_never_faster():
    view = MemoryView(flash_weights=frozenset())
    times = [estimate_graph(conv_graph(cin=c), COEFFS, OVERDRIVE, "x", view=view).latency_ms
             for c in (8, 16, 32, 64, 128)]
    assert times == sorted(times)
    g = conv_graph()
    spilled = estimate_graph(g, COEFFS, OVERDRIVE, "x", view=MemoryView(psram_tensors=frozenset({"x", "y"})))
    assert spilled.latency_ms > estimate_graph(g, COEFFS, OVERDRIVE, "x").latency_ms


def test_profile_clock_scaling():
    g = conv_graph()
    view = MemoryView(flash_weights=frozenset())
    fast = estimate_graph(g, COEFFS, OVERDRIVE, "dk-overdrive", view=view)
    slow = estimate_graph(g, COEFFS, Clocks(cpu_mhz=600.0, npu_mhz=800.0), "nominal", view=view)
    # Everything on the NPU scales with its clock: 1000/800.
    assert slow.latency_ms == pytest.approx(fast.latency_ms * 1000.0 / 800.0)


def test_cpu_ops_cost_cortex_m55_cycles():
    tensors = {"x": Tensor("x", (1, 65, 24, 32)), "y": Tensor("y", (1, 65, 24, 32))}
    g = Graph(tensors, (Op("Softmax", "sm", ("x",), ("y",), {"axis": 1}),), ("x",), ("y",))
    est = estimate_graph(g, COEFFS, OVERDRIVE, "x")
    elems = 65 * 24 * 32
    assert est.layers[0].engine == "cpu" and est.layers[0].cycles == 40 * elems
    assert est.latency_ms == pytest.approx((40 * elems / 800.0 + 5.0) / 1000.0)


def test_conv_relu_pool_fuse_into_one_epoch_but_not_after_1x1():
    def with_pool(k):
        g = conv_graph(k=k, act=False)
        tensors = dict(g.tensors)
        tensors["r"] = Tensor("r", (1, 64, 32, 32))
        tensors["p"] = Tensor("p", (1, 64, 16, 16))
        ops = g.ops + (Op("Relu", "relu", ("y",), ("r",)),
                       Op("MaxPool", "pool", ("r",), ("p",), {"kernel_shape": (2, 2), "strides": (2, 2)}))
        return g.replace(tensors=tensors, ops=ops, outputs=("p",))
    assert [len(e.ops) for e in group_epochs(with_pool(3))] == [3]
    assert [len(e.ops) for e in group_epochs(with_pool(1))] == [2, 1]


def test_tool_version_factor():
    g = conv_graph()
    v4 = estimate_graph(g, COEFFS, OVERDRIVE, "x", tool_version="4.0.0")
    v2 = estimate_graph(g, COEFFS, OVERDRIVE, "x", tool_version="2.0.0")
    assert v2.latency_ms == pytest.approx(1.1 * v4.latency_ms)


def test_pool_and_eltwise_epochs_by_hand():
    tensors = {"a": Tensor("a", (1, 32, 64, 64)), "b": Tensor("b", (1, 32, 64, 64)),
               "s": Tensor("s", (1, 32, 64, 64)), "p": Tensor("p", (1, 32, 32, 32))}
    ops = (Op("Add", "add", ("a", "b"), ("s",)),
           Op("MaxPool", "pool", ("s",), ("p",), {"kernel_shape": (2, 2), "strides": (2, 2)}))
    g = Graph(tensors, ops, ("a", "b"), ("p",))
    est = estimate_graph(g, COEFFS, OVERDRIVE, "x")
    add, pool = est.layers
    # Add: 131072 outputs at 2/cycle, but it reads 2 x 131072 inputs at 64/cycle -> 65536 cycles.
    assert (add.op_class, add.cycles) == ("eltwise", 65536)
    # The pool after an element-wise op starts its own epoch: 32768 outputs at 2/cycle.
    assert (pool.op_class, pool.cycles) == ("pool", 16384)
    assert est.latency_ms == pytest.approx((65.536 + 20.0 + 16.384 + 20.0) / 1000.0)


def test_depthwise_uses_its_own_efficiency():
    g = conv_graph(cin=64, cout=64, group=64, hw=32)
    est = estimate_graph(g, COEFFS, OVERDRIVE, "x", view=MemoryView(flash_weights=frozenset()))
    macs = 64 * 32 * 32 * 9
    assert est.layers[0].macs == macs
    assert est.layers[0].cycles == round(max(macs / (288 * 0.05), 64 * 32 * 32 / 1.0))


def test_pool_epochs_read_at_the_pooling_units_input_rate():
    """A pool that reads its input from memory is bound by pool_in_elems_per_cycle, other epochs
    by in_elems_per_cycle; a pool fused behind a 3x3 convolution streams from it and pays neither."""
    from dataclasses import replace

    tensors = {"a": Tensor("a", (1, 32, 64, 64)), "b": Tensor("b", (1, 32, 64, 64)),
               "s": Tensor("s", (1, 32, 64, 64)), "p": Tensor("p", (1, 32, 1, 1))}
    ops = (Op("Add", "add", ("a", "b"), ("s",)), Op("GlobalAveragePool", "gap", ("s",), ("p",)))
    g = Graph(tensors, ops, ("a", "b"), ("p",))
    slow_pool = replace(COEFFS, pool_in_elems_per_cycle=0.5)
    add, gap = estimate_graph(g, slow_pool, OVERDRIVE, "x").layers
    assert (add.cycles, gap.cycles) == (65536, 2 * 131072)   # Add: 131072 outputs at 2/cycle; pool: 131072 inputs at 0.5
    same = estimate_graph(g, COEFFS, OVERDRIVE, "x").layers   # None: the pool reads at the shared 64/cycle
    assert (same[0].cycles, same[1].cycles) == (65536, 2048)
    conv = conv_graph(cin=3, cout=16, hw=64)
    fused = conv.replace(tensors={**conv.tensors, "p": Tensor("p", (1, 16, 1, 1))},
                         ops=conv.ops + (Op("GlobalAveragePool", "gap", ("y",), ("p",)),), outputs=("p",))
    (epoch,) = estimate_graph(fused, slow_pool, OVERDRIVE, "x", view=MemoryView(flash_weights=frozenset())).layers
    assert epoch.cycles == 16 * 64 * 64   # the conv's output rate, not 65536 pool inputs at 0.5/cycle
