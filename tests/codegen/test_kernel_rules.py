"""Issue 14's rules for the kernel library on the Cortex-M55: no 64-bit division and no double
precision on the inference path, and the Helium paths really compiled in."""
from __future__ import annotations

import subprocess

import pytest

from gideon_deploy.codegen.toolchain import compile_arm_object, find_tool
from gideon_deploy.paths import templates_dir

KERNELS = templates_dir() / "kernels"
HELIUM = {"gd_norm_s8.c": ("vqrdmulh", "vldrw", "vmlav"), "gd_move_s8.c": ("vqrdmulh", "vstrb")}


@pytest.mark.arm
@pytest.mark.parametrize("source", sorted(p.name for p in KERNELS.glob("*.c")))
def test_kernel_has_no_64_bit_division_nor_double(source, tmp_path):
    obj = compile_arm_object(KERNELS / source, tmp_path / "k.o", include=[KERNELS])
    undefined = subprocess.run([find_tool("arm-none-eabi-nm"), "-u", str(obj)], capture_output=True, text=True,
                               check=True).stdout.split()
    bad = [s for s in undefined if "ldivmod" in s or "divdi" in s or s.startswith("__aeabi_d") or "sqrt" in s]
    assert not bad, (source, bad)
    disasm = subprocess.run([find_tool("arm-none-eabi-objdump"), "-d", "-m", "armv8.1-m.main", str(obj)],
                            capture_output=True, text=True, check=True).stdout  # -m: decode MVE
    assert ".f64" not in disasm, source
    for mnemonic in HELIUM.get(source, ()):
        assert mnemonic in disasm, (source, mnemonic)
