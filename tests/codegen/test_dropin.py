"""The drop-in build (BUILD/c): prefixed names, two models in one firmware, weights copied from
flash, the external arena, CMake and make, the stack report, --name as a usage error."""
from __future__ import annotations

import dataclasses
import re
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.codegen import build as B
from gideon_deploy.codegen.dropin import name_from_model
from gideon_deploy.codegen.stack import stack_report
from gideon_deploy.codegen.toolchain import ARM_FLAGS, WARN_FLAGS, find_tool, run_tool
from gideon_deploy.errors import BadInputError
from gideon_deploy.interp.int8 import run_int8
from gideon_deploy.layout import to_storage
from gideon_deploy.target import load_target

from .conftest import tiny_build
from .tiny import gideon_head_onnx, tiny_onnx


def test_default_name_is_the_model_file_as_a_c_identifier():
    assert name_from_model("models/alike-t.onnx") == "alike_t"
    assert name_from_model("/x/3dnet.qdq.onnx") == "m_3dnet"
    assert name_from_model("int.onnx") == "model_int"
    assert name_from_model("gd_net.onnx") == "model_gd_net"


@pytest.mark.parametrize("bad", ["9lives", "my-net", "int", "", "gd_x", "a b"])
def test_a_name_that_is_not_a_c_identifier_is_a_usage_error(bad, tmp_path):
    model = tmp_path / "tiny.onnx"
    onnx.save(tiny_onnx(h=16, w=24), str(model))
    res = CliRunner().invoke(main, ["compile", str(model), "-o", str(tmp_path / "build"), "--name", bad])
    assert res.exit_code == 2, res.output
    assert "--name" in res.output and not (tmp_path / "build").exists()


def inputs_and_outputs(qgraph, params, seed):
    """Seeded int8 inputs and the interpreter's outputs, both in the stored (NHWC) order of the C."""
    rng = np.random.default_rng(seed)
    ins = [rng.integers(-128, 128, qgraph.tensor(n).shape, dtype=np.int8) for n in qgraph.inputs]
    ref = run_int8(qgraph, params, dict(zip(qgraph.inputs, ins)))
    return [to_storage(a) for a in ins], [to_storage(np.asarray(ref[n])) for n in qgraph.outputs]


def c_array(name, values) -> str:
    body = ", ".join(str(int(v)) for v in np.asarray(values, dtype=np.int8).ravel())
    return f"static const int8_t {name}[{max(1, np.size(values))}] = {{ {body} }};\n"


def check_main(models) -> str:
    """A firmware main() running every model once on its input and comparing every output byte; the
    exit code names the first failure (model k: 10k + 1 init, + 2 run, + 3 an output differs,
    + 4 the weights were already at their run address before init)."""
    text = ["#include <stdint.h>", "#include <string.h>"]
    text += [f'#include "{m["name"]}.h"' for m in models]
    body = []
    for k, m in enumerate(models, start=1):
        n, N = m["name"], m["name"].upper()
        for i, a in enumerate(m["inputs"]):
            text.append(c_array(f"{n}_in{i}", a))
        for i, a in enumerate(m["outputs"]):
            text.append(c_array(f"{n}_want{i}", a))
        if m.get("sram"):
            text.append(f"extern uint32_t {n}_weights_start[], {n}_weights_end[], {n}_weights_load[];")
            body += [f"    if (&{n}_weights_start[0] == &{n}_weights_load[0]) {{ return {10 * k + 4}; }}",
                     f"    memset({n}_weights_start, 0xA5, (size_t)({n}_weights_end - {n}_weights_start) * 4u);"]
        if m.get("arena"):
            text.append(f"static int8_t {n}_arena[{N}_ARENA_BYTES] __attribute__((aligned({N}_ARENA_ALIGN)));")
            body.append(f"    if ({n}_init_arena({n}_arena, sizeof {n}_arena) != 0) {{ return {10 * k + 1}; }}")
        body.append(f"    if ({n}_init() != 0) {{ return {10 * k + 1}; }}")
        for i, a in enumerate(m["inputs"]):
            body.append(f"    memcpy({n}_input({i}), {n}_in{i}, {a.size}u);")
        body.append(f"    if ({n}_run() != 0) {{ return {10 * k + 2}; }}")
        for i, a in enumerate(m["outputs"]):
            body.append(f"    if (memcmp({n}_output({i}), {n}_want{i}, {a.size}u) != 0) {{ return {10 * k + 3}; }}")
    return "\n".join(text + ["", "int main(void)", "{", *body, "    return 0;", "}", ""])


def link_qemu(models, work: Path) -> tuple[Path, dict[str, list[str]]]:
    """One Cortex-M55 ELF of several BUILD/c trees, each compiled on its own include path, plus the
    CMSIS-NN objects of the builds that need them (once); returns it and each model's objects."""
    arm = find_tool("arm-none-eabi-gcc")
    fw = models[0]["build"] / "firmware" / "qemu-mps3-an547"
    objects, own = [], {}
    for m in models:
        cdir = m["build"] / "c"
        lib_includes, lib_objects = B.library_objects(m["build"], work / m["name"], arm=True)
        own[m["name"]] = []
        for src in sorted(cdir.glob("*.c")):
            obj = work / f"{m['name']}_{src.stem}.o"
            run_tool([arm, *ARM_FLAGS, "-DGD_USE_SECTIONS", f"-I{cdir}", *lib_includes, "-c", str(src), "-o", str(obj)])
            own[m["name"]].append(str(obj))
        objects += own[m["name"]] + [o for o in lib_objects if Path(o).name not in {Path(x).name for x in objects}]
    (work / "main.c").write_text(check_main(models))
    sram = "".join(f"    INCLUDE {m['name']}_sections.ld\n" for m in models if m.get("sram"))
    (work / "gd_sections.ld").write_text(f"SECTIONS\n{{\n{sram}}}\n" if sram else "")
    incs = [f"-I{m['build'] / 'c'}" for m in models]
    libs = [f"-L{m['build'] / 'c'}" for m in models]
    elf = work / "two.elf"
    run_tool([arm, *ARM_FLAGS, *incs, f"-I{fw}", "-nostdlib", "-nostartfiles", f"-L{work}", *libs,
              "-T", str(fw / "mps3_an547.ld"), *(["-T", str(work / "gd_sections.ld")] if sram else []), "-Wl,--gc-sections", str(fw / "startup.c"), str(fw / "semihost.c"),
              str(work / "main.c"), *objects, "-o", str(elf), "-lc", "-lgcc"], what="two-model link")
    return elf, own


def run_on_qemu(elf: Path) -> int:
    proc = B.run_process([find_tool("qemu-system-arm"), "-machine", "mps3-an547", "-nographic", "-monitor", "none",
                          "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)], timeout=300)
    return proc.returncode


def global_symbols(objects: list[str]) -> set[str]:
    out = run_tool([find_tool("arm-none-eabi-nm"), "--defined-only", "-g", *objects], what="nm")
    return {line.split()[-1] for line in out.splitlines() if len(line.split()) == 3}


def model(tmp_path, key, name, **kw):
    onnx_model = {"tiny": lambda: tiny_onnx(h=16, w=24), "head": gideon_head_onnx}[key]()
    build = tmp_path / name
    qgraph, params, _plan, generated = tiny_build(build, "off", model=onnx_model, name=name, **kw)
    ins, outs = inputs_and_outputs(qgraph, params, seed=len(name))
    return {"build": build, "name": name, "inputs": ins, "outputs": outs, "generated": generated,
            "sram": kw.get("weights_in_sram", False), "arena": kw.get("arena") == "external"}


@pytest.mark.arm
@pytest.mark.qemu
def test_two_models_link_into_one_firmware_and_run_bit_exact(tmp_path, cmsis_nn):
    """Two different models (the tiny net on our kernels, Gideon's heads on CMSIS-NN) in one QEMU
    firmware: no symbol collides (each model's globals carry its prefix), both outputs bit-exact."""
    models = [model(tmp_path, "tiny", "tiny"), model(tmp_path, "head", "heads", kernels="cmsis-nn", cmsis_nn=cmsis_nn)]
    elf, own = link_qemu(models, tmp_path)
    for name, objects in own.items():
        outside = sorted(s for s in global_symbols(objects) if not s.startswith(name + "_"))
        assert not outside, f"{name}: global symbols without the prefix: {outside}"
    assert run_on_qemu(elf) == 0


@pytest.mark.arm
@pytest.mark.qemu
def test_weights_in_sram_boot_from_flash_and_external_arena(tmp_path):
    """--weights-in-sram: the weights' load address is in the QSPI flash (a ROM in QEMU), their run
    address in DDR, scribbled before init; the outputs are bit-exact only if init copied them.
    The same firmware runs a second model on an external arena."""
    models = [model(tmp_path, "tiny", "flashy", weights_in_sram=True),
              model(tmp_path, "head", "ext", arena="external")]
    elf, _ = link_qemu(models, tmp_path)
    headers = run_tool([find_tool("arm-none-eabi-objdump"), "-h", str(elf)], what="objdump")
    m = re.search(r"\.flashy_weights\s+([0-9a-f]+)\s+([0-9a-f]+)\s+([0-9a-f]+)", headers)
    assert m, headers
    size, vma, lma = (int(g, 16) for g in m.groups())
    assert size > 0 and vma != lma and 0x28000000 <= lma < 0x28800000 and vma >= 0x60000000
    assert run_on_qemu(elf) == 0


@pytest.mark.cc
def test_external_arena_checks_size_and_alignment(tmp_path):
    build = tmp_path / "ext"
    tiny_build(build, "off", name="ext", arena="external")
    main_c = tmp_path / "main.c"
    main_c.write_text("""
#include <stdint.h>
#include "ext.h"
static int8_t buffer[EXT_ARENA_BYTES + EXT_ARENA_ALIGN] __attribute__((aligned(16)));
int main(void)
{
    if (ext_init() != EXT_ERROR_ARENA || ext_run() != EXT_ERROR_ARENA || ext_input(0) != 0) { return 1; }
    if (ext_init_arena(0, sizeof buffer) != EXT_ERROR_ARENA_ALIGN) { return 2; }
    if (ext_init_arena(buffer + 1, EXT_ARENA_BYTES) != EXT_ERROR_ARENA_ALIGN) { return 3; }
    if (ext_init_arena(buffer, EXT_ARENA_BYTES - 1) != EXT_ERROR_ARENA_SIZE) { return 4; }
    if (ext_init_arena(buffer, EXT_ARENA_BYTES) != 0 || ext_init() != 0) { return 5; }
    if ((void *)ext_input(0) < (void *)buffer || (void *)ext_input(0) >= (void *)(buffer + EXT_ARENA_BYTES)) { return 6; }
    return ext_run() == 0 ? 0 : 7;
}
""")
    exe = tmp_path / "app"
    run_tool([find_tool("gcc"), *WARN_FLAGS, "-O1", "-DGD_DEBUG", "-fsanitize=address,undefined",
              f"-I{build / 'c'}", str(main_c), *map(str, sorted((build / "c").glob("*.c"))), "-o", str(exe), "-lm"])
    assert B.run_process([str(exe)]).returncode == 0


@pytest.mark.cc
def test_external_arena_one_buffer_per_pool(tmp_path):
    """A plan over two pools (npuRAM shrunk to 4 KiB, the rest spilled to hyperRAM) run from two
    separate caller buffers, one per pool (ext_init_arena_pool): every output byte equals the
    interpreter's, each tensor lies in its own pool's buffer, and the bad calls are refused."""
    t = load_target("stm32n6")
    small = dataclasses.replace(t, pools={n: dataclasses.replace(p, size=4096) if n == "npuRAM" else p
                                          for n, p in t.pools.items()})
    build = tmp_path / "ext"
    qgraph, params, plan, generated = tiny_build(build, "off", name="ext", arena="external", target=small)
    assert sorted(generated.arenas) == ["hyperRAM", "npuRAM"], generated.arenas
    ins, outs = inputs_and_outputs(qgraph, params, seed=3)
    pool_of_input = plan.placements[qgraph.inputs[0]].pool
    main_c = tmp_path / "main.c"
    main_c.write_text("#include <stdint.h>\n#include <string.h>\n#include \"ext.h\"\n" + c_array("in0", ins[0])
                      + "".join(c_array(f"want{i}", a) for i, a in enumerate(outs)) + f"""
static int8_t npu[EXT_ARENA_NPURAM_BUFFER_BYTES] __attribute__((aligned(16)));
static int8_t hyper[EXT_ARENA_HYPERRAM_BUFFER_BYTES + 16] __attribute__((aligned(16)));
int main(void)
{{
    int8_t *own = {"npu" if pool_of_input == "npuRAM" else "hyper"};
    size_t own_bytes = sizeof {"npu" if pool_of_input == "npuRAM" else "hyper"};
    if (EXT_NUM_ARENAS != 2 || EXT_ARENA_INDEX_NPURAM + EXT_ARENA_INDEX_HYPERRAM != 1) {{ return 1; }}
    if (ext_init_arena_pool(2, npu, sizeof npu) != EXT_ERROR_ARENA_INDEX) {{ return 2; }}
    if (ext_init_arena_pool(-1, npu, sizeof npu) != EXT_ERROR_ARENA_INDEX) {{ return 3; }}
    if (ext_init_arena_pool(EXT_ARENA_INDEX_HYPERRAM, hyper + 1, EXT_ARENA_HYPERRAM_BUFFER_BYTES) != EXT_ERROR_ARENA_ALIGN) {{ return 4; }}
    if (ext_init_arena_pool(EXT_ARENA_INDEX_NPURAM, npu, sizeof npu - 1) != EXT_ERROR_ARENA_SIZE) {{ return 5; }}
    if (ext_init_arena_pool(EXT_ARENA_INDEX_NPURAM, npu, sizeof npu) != 0) {{ return 6; }}
    if (ext_init() != EXT_ERROR_ARENA || ext_run() != EXT_ERROR_ARENA || ext_input(0) != 0) {{ return 7; }}
    if (ext_init_arena_pool(EXT_ARENA_INDEX_HYPERRAM, hyper, EXT_ARENA_HYPERRAM_BUFFER_BYTES) != 0 || ext_init() != 0) {{ return 8; }}
    if (ext_input(0) < own || ext_input(0) >= own + own_bytes) {{ return 9; }}
    memcpy(ext_input(0), in0, sizeof in0);
    if (ext_run() != 0) {{ return 10; }}
""" + "".join(f"    if (memcmp(ext_output({i}), want{i}, sizeof want{i}) != 0) {{ return {11 + i}; }}\n"
              for i in range(len(outs))) + "    return 0;\n}\n")
    exe = tmp_path / "app"
    run_tool([find_tool("gcc"), *WARN_FLAGS, "-O1", "-DGD_DEBUG", "-fsanitize=address,undefined",
              f"-I{build / 'c'}", str(main_c), *map(str, sorted((build / "c").glob("*.c"))), "-o", str(exe), "-lm"])
    assert B.run_process([str(exe)]).returncode == 0


@pytest.mark.cc
def test_make_fragment_builds_a_program(tmp_path):
    build = tmp_path / "mk"
    tiny_build(build, "off", name="mk")
    (tmp_path / "app.c").write_text('#include "mk.h"\nint main(void) { return mk_init() == 0 && mk_run() == 0 ? 0 : 1; }\n')
    (tmp_path / "Makefile").write_text(
        f"include {build / 'c' / 'mk.mk'}\n"
        "app: app.c $(mk_SRCS)\n"
        f"\tgcc {' '.join(WARN_FLAGS)} -O1 $(addprefix -I,$(mk_INCS)) $^ -o $@ -lm\n")
    run_tool([find_tool("make"), "-C", str(tmp_path), "app"], what="make with the fragment")
    assert B.run_process([str(tmp_path / "app")]).returncode == 0


@pytest.mark.arm
def test_cmake_builds_the_static_library_for_the_cortex_m55(tmp_path, cmsis_nn):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (optional: the CMakeLists.txt is generated anyway)")
    build, other = tmp_path / "cm", tmp_path / "cm2"
    tiny_build(build, "off", name="cm", kernels="cmsis-nn", cmsis_nn=cmsis_nn)
    tiny_build(other, "off", name="cm2", kernels="cmsis-nn", cmsis_nn=cmsis_nn, model=gideon_head_onnx())
    (tmp_path / "proj").mkdir()
    (tmp_path / "proj" / "CMakeLists.txt").write_text(   # two models: one shared CMSIS-NN target
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\n"
        f'add_subdirectory("{build / "c"}" cm)\nadd_subdirectory("{other / "c"}" cm2)\n')
    flags = " ".join(WARN_FLAGS + ["-mcpu=cortex-m55", "-mthumb", "-mfloat-abi=hard"]).replace("-Werror ", "")
    run_tool(["cmake", "-S", str(tmp_path / "proj"), "-B", str(tmp_path / "out"), "-DCMAKE_SYSTEM_NAME=Generic",
              "-DCMAKE_C_COMPILER=arm-none-eabi-gcc", "-DCMAKE_TRY_COMPILE_TARGET_TYPE=STATIC_LIBRARY",
              f"-DCMAKE_C_FLAGS={flags}", f"-DCMSIS_NN_PATH={cmsis_nn}"], what="cmake configure")
    run_tool(["cmake", "--build", str(tmp_path / "out")], what="cmake build")
    lib = tmp_path / "out" / "cm" / "libcm.a"
    assert lib.is_file()
    symbols = global_symbols([str(lib)])
    assert {"cm_init", "cm_run", "cm_gd_kp_detect"} <= symbols
    assert (tmp_path / "out" / "cm" / "libgd_cmsis_nn.a").is_file()
    assert {"cm2_init", "cm2_run"} <= global_symbols([str(tmp_path / "out" / "cm2" / "libcm2.a")])
    cmsis = global_symbols([str(tmp_path / "out" / "cm" / "libgd_cmsis_nn.a")])
    assert {"arm_convolve_s8", "arm_depthwise_conv_s8"} & cmsis and not [s for s in cmsis if s.startswith("cm")]


def test_stack_report_walks_the_deepest_path(tmp_path):
    """stack.py on a hand-written call graph: frames summed along the deepest path, limits named."""
    (tmp_path / "a.ci").write_text("""graph: { title: "a.c"
node: { title: "run" label: "run\\na.c:1:5\\n100 bytes (static)" }
node: { title: "conv" label: "conv\\na.c:9:5\\n1100 bytes (static)" }
node: { title: "leaf" label: "leaf\\na.c:20:5\\n40 bytes (static)" }
node: { title: "memcpy" label: "memcpy\\n<built-in>" shape : ellipse }
edge: { sourcename: "run" targetname: "conv" label: "a.c:3:5" }
edge: { sourcename: "conv" targetname: "leaf" label: "a.c:10:5" }
edge: { sourcename: "run" targetname: "memcpy" label: "a.c:4:5" }
}
""")
    r = stack_report([tmp_path / "a.ci"], {"a.c"})
    assert r["deepest_path"]["bytes"] == 1240
    assert [p["function"] for p in r["deepest_path"]["path"]] == ["run", "conv", "leaf"]
    assert r["over_function_limit"] == ["conv"] and r["unknown"] == ["memcpy"] and not r["path_over_limit"]


@pytest.mark.arm
def test_size_report_has_the_stack_of_every_function(tiny_untiled):
    from gideon_deploy.codegen.compile import write_size_report

    build, (_q, _p, _plan, generated) = tiny_untiled
    report = write_size_report(build, generated.arenas)
    stack = report["stack"]
    frames = {f["function"]: f["bytes"] for f in stack["functions"]}
    assert "tiny_run" in frames and "tiny_gd_conv_s8" in frames
    assert [f["bytes"] for f in stack["functions"]] == sorted(frames.values(), reverse=True)
    assert stack["deepest_path"]["path"][0]["function"].startswith("tiny_")
    assert stack["deepest_path"]["bytes"] >= max(frames.values())
    assert not stack["over_function_limit"] and not stack["path_over_limit"], stack


def test_bad_arena_mode_is_refused():
    from gideon_deploy.codegen.dropin import check_arena

    with pytest.raises(BadInputError, match="--arena"):
        check_arena("heap")


@pytest.mark.cc
@pytest.mark.arm
@pytest.mark.qemu
def test_cli_weights_in_sram_external_arena_verifies_on_both(tmp_path):
    """compile --name --arena external --weights-in-sram --share-io, then verify on host and QEMU
    (the harness supplies the arena; on QEMU the weights come from the flash load address)."""
    model = tmp_path / "tiny-net.onnx"
    onnx.save(tiny_onnx(h=16, w=24), str(model))
    runner = CliRunner()
    res = runner.invoke(main, ["compile", str(model), "-o", str(tmp_path / "build"), "--samples", "2", "--name", "cam",
                               "--arena", "external", "--weights-in-sram", "--share-io"])
    assert res.exit_code == 0, res.output
    c = tmp_path / "build" / "c"
    assert (c / "cam_sections.ld").is_file() and "cam_init_arena" in (c / "cam.h").read_text()
    res = runner.invoke(main, ["verify", str(tmp_path / "build"), "--on", "both", "-n", "1"])
    assert res.exit_code == 0, res.output
    assert "bit-exact" in res.output


def test_inputs_and_outputs_keep_their_bytes_unless_share_io(tmp_path):
    """Without --share-io no other buffer overlaps an input or output in any step (and the arena grows)."""
    _q, _p, plan, _g = tiny_build(tmp_path / "pinned", "off", name="pinned")
    _q2, _p2, shared, _g2 = tiny_build(tmp_path / "shared", "off", name="shared", share_io=True)
    io = set(_q.inputs) | set(_q.outputs)
    for name in io:
        a = plan.placements[name]
        for other, b in plan.placements.items():
            if other in io or b.pool != a.pool or b.alias_of == name or a.alias_of == other:
                continue
            assert b.offset >= a.offset + a.size or a.offset >= b.offset + b.size, (name, other)
    assert plan.activations_peak_bytes > shared.activations_peak_bytes


def test_only_the_kernel_files_the_model_reaches_are_copied():
    """A .c file is kept when the generated code, or a kept file, uses a gd_ name it defines."""
    from gideon_deploy.codegen.dropin import needed_kernel_files, prefix_header, DropIn

    sources = {"gd_a.c": "void gd_a(void)\n{\n    gd_b();\n}\n", "gd_b.c": "int gd_b(void)\n{\n    return 1;\n}\n",
               "gd_c.c": "void gd_c(void)\n{\n}\nconst int gd_table[2] = {0, 1};\n", "gd_k.h": "void gd_c(void);\n",
               "gd_keypoints.c": "void gd_kp(void)\n{\n}\n"}
    assert needed_kernel_files(sources, "gd_a();") == ["gd_a.c", "gd_b.c", "gd_k.h", "gd_keypoints.c"]
    assert needed_kernel_files(sources, "x = gd_table[1];") == ["gd_c.c", "gd_k.h", "gd_keypoints.c"]
    assert "#define gd_table net_gd_table" in prefix_header(DropIn("net"), ["gd_table"])
