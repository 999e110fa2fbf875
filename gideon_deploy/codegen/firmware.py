"""The firmware trees of a BUILD: the STM32N6570-DK stub and the QEMU mps3-an547 runner.

``write_firmware`` copies firmware/stm32n6 (startup, board hooks, run loop, Makefile) into
BUILD/firmware/stm32n6 and generates its linker script from the target's pools and the
plan's arenas (templates/firmware/stm32n6.ld.j2); the QEMU tree is copied by ``generate``.
"""
from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from ..ir import Graph
from .ctext import c_string
from .files import copy_tree, environment, firmware_dir

APP_POOL = "cpuRAM1"  # ST leaves AXISRAM1 to the application: code, data and stack go there


def linker_regions(plan: Any, target: Any, generated: Any) -> list[dict]:
    weight_pools = {p.pool for p in plan.weights.values()} | set(generated.manifest.get("weight_pools", []))
    c = generated.manifest.get("c", {})
    arenas = dict(generated.arenas)
    if c.get("arena") == "external":   # the stub's one buffer (harness/gd_model.h) sits in the first pool
        first = next(iter(arenas), None)
        arenas = {first: c["arena_bytes"]} if first else {}
    regions = []
    for name, pool in sorted(target.pools.items(), key=lambda kv: kv[1].base):
        regions.append({"name": name, "base": f"0x{pool.base:08X}", "size": str(pool.size),
                        "attr": "rx" if pool.read_only else "rwx", "arena": arenas.get(name, 0),
                        "weights": name in weight_pools})
    return regions


def sram_weights(target: Any, generated: Any, app: str) -> dict | None:
    """--weights-in-sram on the STM32N6: run region = the writable pool with the most room left
    after its arena, load region = the read-only (flash) pool."""
    c = generated.manifest.get("c", {})
    if not c.get("weights_in_sram"):
        return None
    flash = [n for n, p in sorted(target.pools.items()) if p.read_only]
    room = {n: p.size - generated.arenas.get(n, 0) for n, p in target.pools.items() if not p.read_only}
    run = max(sorted(room), key=lambda n: room[n]) if room else app
    return {"run": run, "load": flash[0] if flash else run, "script": f"{c['name']}_sections.ld"}


def write_firmware(out: Path, qgraph: Graph, plan: Any, target: Any, generated: Any) -> list[str]:
    dst = out / "firmware" / "stm32n6"
    files = copy_tree(firmware_dir() / "stm32n6", dst, "firmware/stm32n6")
    for extra in ("Makefile", "README.md"):
        src = firmware_dir() / "stm32n6" / extra
        if src.is_file():
            shutil.copyfile(src, dst / extra)
            files.append(f"firmware/stm32n6/{extra}")
    app = APP_POOL if APP_POOL in target.pools else sorted(target.pools)[0]
    text = environment("firmware").get_template("stm32n6.ld.j2").render(
        model_name=c_string(qgraph.name), target_name=target.name, app=app,
        regions=linker_regions(plan, target, generated), sram_weights=sram_weights(target, generated, app))
    (dst / "stm32n6.ld").write_text(text)
    files.append("firmware/stm32n6/stm32n6.ld")
    c = generated.manifest.get("c", {})
    if c.get("weights_in_sram"):   # the QEMU runner links this second script after mps3_an547.ld
        (out / "firmware" / "qemu-mps3-an547" / "gd_sections.ld").write_text(
            f"/* gd_sections.ld - linked after mps3_an547.ld (-T): model {c['name']} has its weights in SRAM. */\n"
            f"SECTIONS\n{{\n    INCLUDE {c['name']}_sections.ld\n}}\n")
    return files
