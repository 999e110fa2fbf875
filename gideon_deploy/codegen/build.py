"""Build and run a generated model: host (gcc, ASan/UBSan, debug guards) and QEMU (Cortex-M55).

Both builds link the generated sources with the verification harness
(templates/harness/gd_harness.c), which reads inputs from files and writes outputs
(and, with ``layers``, every whole intermediate tensor) to files in a work directory.
The QEMU build uses firmware/qemu-mps3-an547 (startup, linker script, semihosting),
copied into BUILD/firmware by ``generate``. A build with the cmsis-nn back end also compiles
the CMSIS-NN sources of the functions gd_build.json names (``kernels.functions``, their
files found again in the user's CMSIS-NN folder ``kernels.cmsis_nn``, or CMSIS_NN_PATH when
that folder moved), each apart with
toolchain.LIBRARY_*_FLAGS, and links them in.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from ..errors import BadInputError, InternalError
from .cmsis_lib import ENV_CORE, ENV_NN, locate, open_cmsis_nn
from .dropin import C_DIR
from .toolchain import (ARM_FLAGS, HOST_FLAGS, LIBRARY_ARM_FLAGS, LIBRARY_HOST_FLAGS, SANITIZE_FLAGS,
                        SANITIZER_ENV, find_tool, run_process, run_tool)

QEMU_TIMEOUT_S = 1800


def c_sources(build: Path) -> list[Path]:
    """The firmware C of a build: every .c file of BUILD/c (it holds nothing else)."""
    sources = sorted((build / C_DIR).glob("*.c"))
    if not sources:
        raise BadInputError(f"{build / C_DIR} holds no C sources: {build} is not a complete gideon-deploy build "
                            "(run `gideon-deploy compile` again)")
    return sources


def model_sources(build: Path) -> list[Path]:
    """BUILD/c's sources and the verification harness."""
    harness = build / "harness" / "gd_harness.c"
    for s in (harness, build / "harness" / "gd_model.h"):
        if not s.is_file():
            raise BadInputError(f"{s} is missing: {build} is not a complete gideon-deploy build "
                                "(run `gideon-deploy compile` again)")
    return c_sources(build) + [harness]


def include_flags(build: Path) -> list[str]:
    """BUILD/c and BUILD/harness (the harness's gd_model.h names for the prefixed API)."""
    return [f"-I{build / C_DIR}", f"-I{build / 'harness'}"]


def kernel_library(build: Path):
    """(CmsisNN or None, its source files) of a build, from gd_build.json's "kernels".

    The sources are found again from the functions the manifest names (cmsis_lib's closure
    over the CMSIS-NN folder), never taken as paths from the manifest: only CMSIS-NN's own
    Source/ files are compiled. A malformed "kernels" is a BadInputError naming the field."""
    manifest = build / "gd_build.json"
    try:
        kernels = json.loads(manifest.read_text()).get("kernels", {}) if manifest.is_file() else {}
    except (OSError, ValueError, AttributeError):
        raise BadInputError(f"{manifest}: not a readable JSON object; compile the model again") from None
    if not isinstance(kernels, dict) or kernels.get("backend", "portable") not in ("portable", "cmsis-nn"):
        raise BadInputError(f"{manifest}: kernels: expected {{'backend': 'portable' or 'cmsis-nn', ...}} "
                            "(compile the model again)")
    if kernels.get("backend") != "cmsis-nn":
        return None, []
    functions, folder = kernels.get("functions"), kernels.get("cmsis_nn")
    if not (isinstance(folder, str) and isinstance(functions, list)
            and all(isinstance(f, str) and f.isidentifier() and f.startswith("arm_") for f in functions)):
        raise BadInputError(f"{manifest}: kernels: expected cmsis_nn (a folder) and functions (arm_* names) "
                            "(compile the model again)")
    root = Path(folder)
    if not root.is_dir():
        root = locate(None, os.environ, ENV_NN) or root
    core = kernels.get("cmsis_core")
    core_path = Path(core) if isinstance(core, str) and core else locate(None, os.environ, ENV_CORE)
    lib = open_cmsis_nn(root, core_path if core_path and core_path.is_dir() else None,
                        f"the CMSIS-NN of {build.name} (gd_build.json kernels.cmsis_nn; or set {ENV_NN})")
    return lib, [lib.root / src for src in lib.sources(functions)]


def library_objects(build: Path, out: Path, arm: bool, flags: list[str] | None = None) -> tuple[list[str], list[str]]:
    """(include flags, object files) of the build's third-party kernel library, compiled into out's folder."""
    lib, sources = kernel_library(build)
    if lib is None:
        return [], []
    includes = [f"-I{d}" for d in lib.include_dirs(arm)]
    cc = find_tool("arm-none-eabi-gcc" if arm else "gcc")
    base = flags if flags is not None else (LIBRARY_ARM_FLAGS if arm else LIBRARY_HOST_FLAGS)
    objects = []
    for src in sources:
        obj = out.parent / f"{out.name}_lib_{src.stem}.o"
        run_tool([cc, *base, *includes, "-c", str(src), "-o", str(obj)], what=f"build of CMSIS-NN's {src.name}")
        objects.append(str(obj))
    return includes, objects


def build_host(build: Path, out: Path, layers: bool = False) -> Path:
    """The sanitized debug host runner (guard words on, optionally dumping every layer).

    Each source is compiled separately: the kernels at the sanitizer flags' -O2, the call
    sequence (BUILD/c/NAME.c, thousands of lines for a finely tiled model) at -O1 -g0, where ASan
    instrumentation is cheap to compile; then one link.
    """
    defines = ["-DGD_DEBUG"] + (["-DGD_LAYER_DUMP"] if layers else [])
    gcc = find_tool("gcc")
    includes, objects = library_objects(build, out, arm=False)
    for src in model_sources(build):
        obj = out.parent / f"{out.name}_{src.parent.name}_{src.stem}.o"
        flags = list(HOST_FLAGS)
        if src.parent.name == C_DIR and not src.name.startswith("gd_") and not src.name.endswith("_weights.c"):
            flags = [f for f in flags if f not in ("-O2", "-g1")] + ["-O1", "-g0"]
        run_tool([gcc, *flags, *defines, *include_flags(build), *includes, "-c", str(src),
                  "-o", str(obj)], what=f"host build of {src.name}")
        objects.append(str(obj))
    run_tool([gcc, *SANITIZE_FLAGS, *objects, "-o", str(out), "-lm"], what="host link")
    return out


def qemu_dir(build: Path) -> Path:
    return build / "firmware" / "qemu-mps3-an547"


def qemu_extra_scripts(fw: Path) -> list[str]:
    """-T gd_sections.ld when the build has its weights in SRAM (firmware.write_firmware wrote it)."""
    extra = fw / "gd_sections.ld"
    return ["-T", str(extra)] if extra.is_file() else []


def build_qemu(build: Path, out: Path, layers: bool = False) -> Path:
    """The Cortex-M55 ELF for QEMU's mps3-an547 (semihosting I/O, guard words on)."""
    fw = qemu_dir(build)
    defines = ["-DGD_DEBUG", "-DGD_SEMIHOSTING", "-DGD_USE_SECTIONS"] + (["-DGD_LAYER_DUMP"] if layers else [])
    includes, objects = library_objects(build, out, arm=True)
    cmd = [find_tool("arm-none-eabi-gcc"), *ARM_FLAGS, *defines, *include_flags(build),
           f"-I{fw}", *includes, "-nostdlib", "-nostartfiles", f"-L{build / C_DIR}",
           "-T", str(fw / "mps3_an547.ld"), *qemu_extra_scripts(fw),
           f"-Wl,-Map={out.with_suffix('.map')}", "-Wl,--gc-sections",
           str(fw / "startup.c"), str(fw / "semihost.c"), *map(str, model_sources(build)), *objects,
           "-o", str(out), "-lm", "-lc", "-lgcc"]
    run_tool(cmd, what="arm build")
    return out


def build_stm32n6(build: Path, out: Path, extra: Sequence[str] = ()) -> Path:
    """The STM32N6570-DK stub ELF (release build: no guards), linked with the generated stm32n6.ld.

    ``extra``: more compiler flags (the size report's -fstack-usage)."""
    fw = build / "firmware" / "stm32n6"
    sources = [fw / "startup_stm32n6.c", fw / "board.c", fw / "main.c", *c_sources(build)]
    includes, objects = library_objects(build, out, arm=True, flags=[*LIBRARY_ARM_FLAGS, *extra] if extra else None)
    cmd = [find_tool("arm-none-eabi-gcc"), *ARM_FLAGS, *extra, "-DGD_USE_SECTIONS", *include_flags(build),
           *includes, "-nostdlib", "-nostartfiles", f"-L{build / C_DIR}", "-T", str(fw / "stm32n6.ld"),
           "-Wl,--gc-sections",
           f"-Wl,-Map={out.with_suffix('.map')}", *map(str, sources), *objects, "-o", str(out), "-lm", "-lc", "-lgcc"]
    run_tool(cmd, what="STM32N6 build")
    return out


def write_inputs(work: Path, samples: Sequence[Sequence[np.ndarray]], layers: bool) -> None:
    work.mkdir(parents=True, exist_ok=True)
    for old in work.glob("*.bin"):
        old.unlink()
    np.array([len(samples), 1 if layers else 0], dtype="<i4").tofile(work / "gd_run.cfg")
    for s, arrays in enumerate(samples):
        for i, a in enumerate(arrays):
            np.ascontiguousarray(a, dtype=np.int8).tofile(work / f"in{s}_{i}.bin")


def read_outputs(work: Path, samples: int, sizes: Sequence[int]) -> list[list[np.ndarray]]:
    result = []
    for s in range(samples):
        row = []
        for i, n in enumerate(sizes):
            path = work / f"out{s}_{i}.bin"
            if not path.is_file():
                raise InternalError(f"the C runner wrote no {path.name}")
            data = np.fromfile(path, dtype=np.int8)
            if data.size != n:
                raise InternalError(f"{path.name} holds {data.size} values, expected {n}")
            row.append(data)
        result.append(row)
    return result


def read_layer(work: Path, layer: int) -> np.ndarray | None:
    path = work / f"layer{layer}.bin"
    return np.fromfile(path, dtype=np.int8) if path.is_file() else None


def run_host(exe: Path, work: Path) -> str:
    env = dict(os.environ, **SANITIZER_ENV)
    proc = run_process([str(exe)], cwd=work, env=env)
    if proc.returncode != 0:
        raise InternalError(f"the host C runner failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr[-4000:]}")
    return proc.stdout


def run_qemu(elf: Path, work: Path, timeout: float = QEMU_TIMEOUT_S) -> str:
    cmd = [find_tool("qemu-system-arm"), "-machine", "mps3-an547", "-nographic", "-monitor", "none",
           "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    try:
        proc = run_process(cmd, cwd=work, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise InternalError(f"QEMU did not finish within {timeout:.0f} s") from None
    if proc.returncode != 0:
        raise InternalError(f"the QEMU run failed (exit {proc.returncode}):\n{proc.stdout}{proc.stderr[-4000:]}")
    return proc.stdout


def size_report(elf: Path) -> dict[str, int]:
    """text / rodata / data / bss bytes of an ARM ELF (arm-none-eabi-size -A, by section name)."""
    out = run_tool([find_tool("arm-none-eabi-size"), "-A", str(elf)], what="size")
    sizes = {"text": 0, "rodata": 0, "data": 0, "bss": 0}
    for line in out.splitlines():
        m = re.match(r"^(\.\S+)\s+(\d+)\s+\d+", line)
        if not m:
            continue
        name, size = m.group(1), int(m.group(2))
        if name.startswith(".text") or name == ".vectors":
            sizes["text"] += size
        elif name.startswith(".rodata") or name.startswith(".gd_weights") or name.endswith("_weights"):
            sizes["rodata"] += size
        elif name.startswith(".data"):
            sizes["data"] += size
        elif name.startswith(".bss") or name.startswith(".gd_arena"):
            sizes["bss"] += size
    return sizes


def symbol_sizes(elf: Path, prefix: str = "gd_arena_") -> dict[str, int]:
    """Sizes of the symbols starting with ``prefix`` (arena arrays) from arm-none-eabi-nm."""
    out = run_tool([find_tool("arm-none-eabi-nm"), "-S", str(elf)], what="nm")
    result = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[3].startswith(prefix):
            result[parts[3]] = int(parts[1], 16)
    return result


def check_arenas(elf: Path, arenas: Mapping[str, int], guard_bytes: int) -> list[str]:
    """Problems when an arena symbol's size is not the plan's size (+ the guard words)."""
    found = symbol_sizes(elf)
    problems = []
    for pool, size in arenas.items():
        sym = "gd_arena_" + re.sub(r"[^A-Za-z0-9_]", "_", pool).lower()
        if sym not in found:
            problems.append(f"arena {sym} for pool {pool!r} is not in {elf.name}")
        elif found[sym] != size + 2 * guard_bytes:
            problems.append(f"arena {sym} is {found[sym]} B, the plan says {size} B (+{2 * guard_bytes} guard)")
    return problems
