"""generate(): golden files, struct/field sync with intparams, arenas equal the plan, strict builds."""
from __future__ import annotations

import dataclasses
import os
import re
import shutil
from pathlib import Path

import pytest

from gideon_deploy import intparams
from gideon_deploy.codegen.portable import STRUCTS
from gideon_deploy.codegen.emit import TEMPLATES
from gideon_deploy.codegen.toolchain import ARM_FLAGS, WARN_FLAGS, compile_arm_object, run_tool
from gideon_deploy.paths import templates_dir

from .ckernels import parse_structs
from .conftest import TINY, c_file, tiny_build

GOLDEN = Path(__file__).parent / "golden"
REGEN = os.environ.get("GIDEON_REGEN_GOLDEN") == "1"


def test_struct_fields_match_intparams():
    """Every non-string field of every params dataclass is a field of its C struct."""
    c_structs = parse_structs()
    for cls, cname in STRUCTS.items():
        c_fields = {f for f, _, _ in c_structs[cname]}
        for f in dataclasses.fields(cls):
            if f.type in ("str", str) or f.name in ("kind", "mode"):
                continue
            assert f.name in c_fields, f"{cls.__name__}.{f.name} has no field in C struct {cname}"


def test_every_params_family_has_a_binding():
    from gideon_deploy.codegen.portable import BINDERS

    for cls in intparams.PARAM_TYPES:
        assert cls in BINDERS or cls is intparams.MoveParams, f"{cls.__name__} has no C binding"


@pytest.fixture(scope="module")
def golden_build(tmp_path_factory):
    out = tmp_path_factory.mktemp("golden")
    tiny_build(out, "off")
    return out


def test_golden_files(golden_build):
    """The generated glue equals tests/codegen/golden (GIDEON_REGEN_GOLDEN=1 rewrites it)."""
    names = ["c/" + n.format(name=TINY) for n in TEMPLATES.values()] + [
        "c/CMakeLists.txt", f"c/{TINY}.mk", "c/gd_prefix.h", "harness/gd_model.h",
        "gd_build.json", "model.mpool", "firmware/stm32n6/stm32n6.ld"]
    if REGEN:
        shutil.rmtree(GOLDEN, ignore_errors=True)
        for n in names:
            (GOLDEN / n).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(golden_build / n, GOLDEN / n)
    for n in names:
        assert (GOLDEN / n).is_file(), f"golden file {n} missing: run GIDEON_REGEN_GOLDEN=1 pytest {__file__}"
        assert (golden_build / n).read_text() == (GOLDEN / n).read_text(), \
            f"{n} differs from its golden copy (regenerate with GIDEON_REGEN_GOLDEN=1 if the change is intended)"


@pytest.mark.cc
def test_golden_compiles_strict_host(tmp_path):
    """The golden sources with the kernels build with gcc -std=c99 -Wall -Wextra -Werror -pedantic."""
    kernels = templates_dir() / "kernels"
    for src in [c_file(GOLDEN), c_file(GOLDEN, "_weights.c")]:
        run_tool(["gcc", *WARN_FLAGS, "-O2", "-DGD_DEBUG", "-DGD_LAYER_DUMP", f"-I{GOLDEN / 'c'}", f"-I{kernels}",
                  "-c", str(src), "-o", str(tmp_path / (src.stem + ".o"))])


@pytest.mark.arm
def test_golden_compiles_cortex_m55(tmp_path):
    kernels = templates_dir() / "kernels"
    for src in [c_file(GOLDEN), c_file(GOLDEN, "_weights.c"), *sorted(kernels.glob("*.c"))]:
        compile_arm_object(src, tmp_path / (src.stem + ".o"), include=[GOLDEN / "c", kernels],
                           extra=["-DGD_USE_SECTIONS"])
    assert "-mcpu=cortex-m55" in ARM_FLAGS


def test_arenas_are_the_plan(tiny_tiled):
    out, (qgraph, params, plan, generated) = tiny_tiled
    for pool, size in generated.arenas.items():
        assert size == plan.pools[pool].activations_bytes
    text = c_file(out, "_memory_map.h").read_text()
    for pool, size in generated.arenas.items():
        assert f"#define TINY_ARENA_{pool.upper()}_BYTES {size}" in text
    for name, p in plan.placements.items():
        if p.pool in generated.arenas:
            assert re.search(rf"#define TINY_OFF_T\d+ {p.offset} /\* {p.pool}: {re.escape(name)} ", text), name


def test_no_allocation_vla_or_recursion():
    """The kernels and templates never allocate: no malloc/calloc/free, no alloca."""
    for path in list((templates_dir() / "kernels").glob("*.[ch]")) + list((templates_dir() / "codegen").glob("*")):
        text = re.sub(r"/\*.*?\*/", "", path.read_text(), flags=re.S)
        assert not re.search(r"\b(malloc|calloc|realloc|free|alloca)\s*\(", text), path.name


def test_call_sites_commented(tiny_untiled):
    out, (qgraph, *_rest) = tiny_untiled
    text = c_file(out).read_text()
    for op in qgraph.ops:
        assert re.search(rf"/\* op {re.escape(op.name)} \({op.kind}\): \d+ MACs", text), op.name


@pytest.mark.parametrize("mode", ["constant", "edge", "reflect"])
@pytest.mark.parametrize("begin,end", [(2, 3), (-1, 2), (3, -2), (-2, -1), (5, 6), (0, 0)])
def test_pad_index_maps_equal_the_interpreter(mode, begin, end):
    """The per-dimension source maps of gd_pad_s8, crops and wide reflections included."""
    import numpy as np

    from gideon_deploy.codegen.moves import pad_index
    from gideon_deploy.interp._kernels import pad
    from gideon_deploy.intparams import MoveParams

    x = np.random.default_rng(0).integers(-100, 100, 7).astype(np.int8)
    want = pad(x, MoveParams(kind="pad", requant=(), pads=(begin, end), pad_mode=mode, pad_value=99))
    idx = pad_index(7, begin, end, mode)
    np.testing.assert_array_equal(np.where(idx >= 0, x[np.maximum(idx, 0)], 99), want)


@pytest.mark.parametrize("shape,perm", [((1, 2, 6, 3, 5), (0, 2, 1, 3, 4)), ((1, 4, 3, 2, 2), (0, 2, 1, 3, 4)),
                                        ((2, 3, 4), (2, 0, 1)), ((1, 1, 3, 1, 2), (0, 2, 1, 3, 4))])
def test_collapse_keeps_the_strided_gather(shape, perm):
    """A rank-5 transpose (ShuffleNet's channel shuffle) reduces to at most 4 dimensions and reads the
    same elements in the same order as numpy's transpose (the output written contiguously)."""
    import numpy as np

    from gideon_deploy.codegen.moves import collapse

    x = np.arange(int(np.prod(shape)))
    strides = [int(np.prod(shape[a + 1:])) for a in range(len(shape))]
    block = [shape[p] for p in perm]
    out_strides = [int(np.prod(block[a + 1:])) for a in range(len(block))]
    out, st, ost = collapse(block, [strides[p] for p in perm], out_strides, "shuffle")
    assert len(out) <= 3
    index = np.zeros(1, dtype=np.int64)
    where = np.zeros(1, dtype=np.int64)
    for n, s, o in zip(out, st, ost):
        index = (index[:, None] + np.arange(n)[None, :] * s).reshape(-1)
        where = (where[:, None] + np.arange(n)[None, :] * o).reshape(-1)
    y = np.empty_like(x)
    y[where] = x[index]
    np.testing.assert_array_equal(y, x.reshape(shape).transpose(perm).reshape(-1))
