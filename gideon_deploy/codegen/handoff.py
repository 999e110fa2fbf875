"""The NPU hand-off: the QDQ ONNX of the quantized graph and an ST Edge AI ``.mpool`` file.

A user with ST's tools runs ``stedgeai generate --target stm32n6 -m model.qdq.onnx
--st-neural-art default@model.neural_art.json`` on these to get the NPU code path. The
``.mpool`` follows the format of ST's DK getting-started project (see
../shared/design/STM32N6.md): one entry per memory pool with address, size, rights,
throughput class and cacheable flag. Pools match our plan: an on-chip pool the plan
uses for activations gets its full size (the NPU compiler may use it), a pool the plan
leaves empty gets size 0 (left to the application), flash holds the constants.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..ir import Graph

# Per-pool electrical figures of ST's DK .mpool (relative units, STM32N6.md).
_POWER = {"npuRAM": (18.5, 16.2), "cpuRAM1": (17.3, 15.3), "hyperRAM": (380.0, 340.0),
          "octoFlash": (110.0, 400.0)}


def pool_entry(name: str, pool: Any, used: bool) -> dict:
    on_chip = bool(pool.on_chip)
    prop = {"rights": "ACC_READ" if pool.read_only else "ACC_WRITE",
            "throughput": "HIGH" if on_chip and pool.npu_reachable else "MID",
            "latency": "LOW" if on_chip else "HIGH",
            "byteWidth": int(pool.alignment) if on_chip else (1 if pool.read_only else 2),
            "freqRatio": 1.25 if on_chip else (6 if pool.read_only else 5),
            "read_power": _POWER.get(name, (0.0, 0.0))[0], "write_power": _POWER.get(name, (0.0, 0.0))[1]}
    if not on_chip:
        prop["cacheable"] = "CACHEABLE_ON"
        prop["constants_preferred"] = "true"
    size_kib = pool.size // 1024 if used else 0
    return {"fname": f"AXI_{name}", "name": name, "fformat": "FORMAT_RAW", "prop": prop,
            "offset": {"value": f"0x{pool.base:08X}", "magnitude": "BYTES"},
            "size": {"value": str(size_kib), "magnitude": "KBYTES"}}


def mpool(plan: Any, target: Any) -> dict:
    used = {p.pool for p in plan.placements.values()} | {p.pool for p in plan.weights.values()}
    onchip = sum(p.size for n, p in target.pools.items() if p.on_chip and n in used)
    return {
        "params": {"param": [{"paramname": "max_onchip_sram_size", "value": str(onchip // 1024),
                              "magnitude": "KBYTES"}]},
        "memory": {
            "cacheinfo": [{"nlines": 512, "linesize": 64, "associativity": 8, "bypass_enable": 1,
                           "prop": {"rights": "ACC_WRITE", "throughput": "MID", "latency": "MID",
                                    "byteWidth": 8, "freqRatio": 2.5, "read_power": 13.6,
                                    "write_power": 12.6}}],
            "mem_file_prefix": "atonbuf",
            "mempools": [pool_entry(n, p, n in used) for n, p in sorted(target.pools.items(),
                                                                        key=lambda kv: kv[1].base)],
        },
    }


def write_handoff(out: Path, qgraph: Graph, plan: Any, target: Any) -> list[str]:
    """Write model.qdq.onnx, model.mpool and model.neural_art.json (the profile) into ``out``."""
    import onnx

    from ..quant.qdq import export_qdq

    onnx.save(export_qdq(qgraph), str(out / "model.qdq.onnx"))
    (out / "model.mpool").write_text(json.dumps(mpool(plan, target), indent=2, sort_keys=True) + "\n")
    profile = {"Globals": {}, "Profiles": {"default": {
        "memory_pool": "./model.mpool",
        "options": "-O3 --all-buffers-info --mvei --cache-maintenance --Oalt-sched --native-float "
                   "--enable-virtual-mem-pools --Omax-ca-pipe 4 --Ocache-opt --Os --enable-epoch-controller"}}}
    (out / "model.neural_art.json").write_text(json.dumps(profile, indent=2, sort_keys=True) + "\n")
    return ["model.qdq.onnx", "model.mpool", "model.neural_art.json"]
