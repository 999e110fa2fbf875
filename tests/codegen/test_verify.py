"""End to end on the tiny model: generated C on the host (ASan/UBSan) and on QEMU's Cortex-M55,
bit-exact with the interpreter, layer dumps, keypoints, mismatch detection, the CLI."""
from __future__ import annotations

import json
import re
import shutil

import onnx
import pytest
from click.testing import CliRunner

from gideon_deploy.cli import main
from gideon_deploy.codegen.build import build_stm32n6, size_report
from gideon_deploy.codegen.verify import verify_build
from gideon_deploy.errors import EXIT_MISMATCH, VerificationMismatchError

from .conftest import c_file
from .tiny import tiny_onnx


@pytest.mark.cc
@pytest.mark.slow
def test_host_bit_exact_with_layers(tiny_untiled):
    out, _ = tiny_untiled
    report = verify_build(out, on="host", count=3, layers=True)
    assert report.identical and report.layers_checked == 9
    assert report.keypoints["host"] > 0  # the C post-processing found and matched keypoints


@pytest.mark.cc
@pytest.mark.slow
def test_host_tiled_adaptive(tiny_tiled):
    out, (_, _, plan, _) = tiny_tiled
    assert plan.segments, "tile='on' should give a tiled plan"
    report = verify_build(out, on="host", count=4)
    assert report.identical and report.keypoints["host"] > 0


@pytest.mark.arm
@pytest.mark.qemu
@pytest.mark.slow
def test_qemu_bit_exact(tiny_tiled):
    out, _ = tiny_tiled
    report = verify_build(out, on="qemu", count=2)
    assert report.sizes["text"] > 0 and not report.arena_problems
    assert report.keypoints["qemu"] > 0  # the C post-processing ran on the M55 and matched


def _gideon_head_checks(build, qgraph):
    """The build deploys Gideon's head as `compile` does: the logits' grid cut for the integer
    softmax, the C post-processing on the heatmap and on the 1/8 descriptors."""
    import json

    from gideon_deploy.intparams import scale_of, zp_of

    cfg = json.loads((build / "gd_build.json").read_text())["keypoints"]
    assert cfg["enabled"] and cfg["desc_cell"] == 8 and cfg["desc_d"] == 8
    assert cfg["adaptive"] or cfg["threshold_level"] == 2   # 0.005 on the heatmap's 1/255 grid
    q = qgraph.tensor("logits").quant
    assert scale_of(q) * (-128 - zp_of(q)) > -10.0  # calibrated down to -51: the Softmax cut applied


@pytest.mark.cc
@pytest.mark.slow
@pytest.mark.parametrize("platform", ["host", pytest.param("qemu", marks=[pytest.mark.arm, pytest.mark.qemu])])
def test_gideon_head_post_processing_bit_exact(gideon_head, platform):
    """Heatmap, keypoints (x, y, level), Q15 descriptors (and the adaptive EMA) over 3 frames,
    on the host (ASan/UBSan) and on QEMU's M55."""
    out, (qgraph, _, _, _) = gideon_head
    _gideon_head_checks(out, qgraph)
    report = verify_build(out, on=platform, count=3)
    assert report.identical and report.keypoints[platform] > 0 and not report.arena_problems


@pytest.mark.arm
@pytest.mark.slow
def test_stm32n6_stub_links(tiny_untiled, tmp_path):
    out, (_, _, _, generated) = tiny_untiled
    elf = build_stm32n6(out, tmp_path / "n6.elf")
    sizes = size_report(elf)
    assert sizes["bss"] >= sum(generated.arenas.values())
    assert sizes["rodata"] >= generated.weights_bytes


@pytest.mark.cc
@pytest.mark.slow
def test_mismatch_is_reported(tiny_untiled, tmp_path):
    """A corrupted kernel must fail verification with the tensor, index and both values."""
    src, _ = tiny_untiled
    build = tmp_path / "broken"
    shutil.copytree(src, build, ignore=shutil.ignore_patterns("verify"))
    lut = build / "c" / "gd_move_s8.c"
    text = lut.read_text()
    assert "p->table[c * 256 + (int32_t)input[i] + p->table_offset]" in text
    lut.write_text(text.replace("p->table[c * 256 + (int32_t)input[i] + p->table_offset]",
                                "(int8_t)(p->table[c * 256 + (int32_t)input[i] + p->table_offset] ^ 1)"))
    with pytest.raises(VerificationMismatchError, match=r"tensor 'score' differs at flat index \d+ .*interpreter -?\d+, C -?\d+"):
        verify_build(build, on="host", count=1)
    with pytest.raises(VerificationMismatchError, match="first differing layer"):
        verify_build(build, on="host", count=1, layers=True)


@pytest.mark.cc
@pytest.mark.slow
def test_cli_compile_and_verify(tmp_path):
    model = tmp_path / "tiny.onnx"
    onnx.save(tiny_onnx(h=16, w=24), str(model))
    runner = CliRunner()
    res = runner.invoke(main, ["compile", str(model), "-o", str(tmp_path / "build"), "--samples", "2"])
    assert res.exit_code == 0, res.output
    for name in ("c/tiny.c", "c/tiny.h", "c/tiny_memory_map.h", "c/tiny_weights.c", "c/CMakeLists.txt", "c/tiny.mk",
                 "model.qdq.onnx", "model.mpool", "firmware/stm32n6/stm32n6.ld", "firmware/qemu-mps3-an547/startup.c",
                 "c/gd_conv_s8.c", "harness/gd_harness.c"):
        assert (tmp_path / "build" / name).is_file(), name
    assert not [p.name for p in (tmp_path / "build" / "c").iterdir()
                if p.suffix not in (".c", ".h", ".mk", ".ld") and p.name != "CMakeLists.txt"]
    res = runner.invoke(main, ["verify", str(tmp_path / "build"), "-n", "2"])
    assert res.exit_code == 0, res.output
    assert "bit-exact" in res.output
    conv = tmp_path / "build" / "c" / "gd_conv_s8.c"
    text = conv.read_text()
    finish = "const int32_t y = gd_requantize(acc, p->output_multiplier[oc]"   # every conv output channel
    assert text.count(finish) == 1
    conv.write_text(text.replace(finish, "const int32_t y = gd_requantize(acc + 999, p->output_multiplier[oc]"))
    res = runner.invoke(main, ["verify", str(tmp_path / "build"), "-n", "1"])
    assert res.exit_code == EXIT_MISMATCH, res.output
    assert "differs at flat index" in res.output


def test_verify_rejects_a_non_build(tmp_path):
    res = CliRunner().invoke(main, ["verify", str(tmp_path)])
    assert res.exit_code == 3 and "not a gideon-deploy build" in res.output


@pytest.mark.cc
@pytest.mark.arm
@pytest.mark.qemu
@pytest.mark.slow
def test_cmsis_nn_tiled_bit_exact_on_host_and_qemu(tiny_cmsis_tiled):
    """The cmsis-nn back end in a tiled plan: CMSIS-NN on band sub-tensors, scratch in the arena."""
    out, (_, _, plan, generated) = tiny_cmsis_tiled
    assert plan.segments and any(k.endswith("@scratch") for k in plan.placements)
    text = c_file(out).read_text()
    assert "arm_depthwise_conv_s8_opt(" in text and "arm_convolve_s8(" in text and "memmove(" in text
    assert "kernel scratch" in c_file(out, "_memory_map.h").read_text()
    assert generated.manifest["kernels"]["backend"] == "cmsis-nn"
    report = verify_build(out, on="both", count=2)
    assert report.keypoints["host"] > 0 and report.keypoints["qemu"] > 0 and not report.arena_problems


def compile_tiny(tmp_path, *options, env=None):
    model = tmp_path / "tiny.onnx"
    onnx.save(tiny_onnx(h=16, w=24), str(model))
    return CliRunner().invoke(main, ["compile", str(model), "-o", str(tmp_path / "build"), "--samples", "2", *options],
                              env=env or {})


def test_kernels_default_and_note(tmp_path, monkeypatch, cmsis_nn):
    """stm32n6: cmsis-nn when CMSIS_NN_PATH is set, else portable with a note on how to get it."""
    monkeypatch.delenv("CMSIS_NN_PATH", raising=False)
    res = compile_tiny(tmp_path, "--stop-after", "codegen")
    assert res.exit_code == 0, res.output
    assert "kernels: portable C (for CMSIS-NN's faster Cortex-M kernels" in res.output
    assert json.loads((tmp_path / "build" / "summary.json").read_text())["kernels"] == "portable"
    res = compile_tiny(tmp_path, "--stop-after", "codegen", env={"CMSIS_NN_PATH": str(cmsis_nn)})
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "build" / "summary.json").read_text())["kernels"] == "cmsis-nn"
    assert re.search(r"^kernels +cmsis-nn$", res.output, re.M), res.output   # the compile summary says so


def test_cmsis_nn_folder_errors(tmp_path, monkeypatch, cmsis_nn):
    """No CMSIS-NN in the folder, or a CMSIS-NN without a needed function: exit 3 naming what is missing."""
    monkeypatch.delenv("CMSIS_NN_PATH", raising=False)
    res = compile_tiny(tmp_path, "--kernels", "cmsis-nn", "--cmsis-nn", str(tmp_path))
    assert res.exit_code == 3 and "Include/arm_nnfunctions.h" in res.output and not (tmp_path / "build").exists()
    res = compile_tiny(tmp_path, "--kernels", "cmsis-nn")
    assert res.exit_code == 3 and "CMSIS_NN_PATH" in res.output
    res = compile_tiny(tmp_path, "--kernels", "cmsis-nn", "--cmsis-nn", str(cmsis_nn), "--cmsis-core", str(tmp_path))
    assert res.exit_code == 3 and "cmsis_compiler.h is missing" in res.output and not (tmp_path / "build").exists()
    old = tmp_path / "old-cmsis-nn"
    shutil.copytree(cmsis_nn / "Include", old / "Include")
    shutil.copytree(cmsis_nn / "Source", old / "Source",
                    ignore=shutil.ignore_patterns("arm_depthwise_conv_s8_opt.c"))
    res = compile_tiny(tmp_path, "--kernels", "cmsis-nn", "--cmsis-nn", str(old))
    assert res.exit_code == 3 and "arm_depthwise_conv_s8_opt" in res.output, res.output
    assert not (tmp_path / "build").exists()


def test_the_cmsis_sources_come_from_function_names_only(tmp_path, cmsis_nn):
    """verify compiles CMSIS-NN files found again from gd_build.json's function names; anything else is exit 3."""
    from gideon_deploy.codegen.build import kernel_library
    from gideon_deploy.errors import BadInputError

    manifest = tmp_path / "gd_build.json"

    def kernels(entry):
        manifest.write_text(json.dumps({"kernels": entry}))
        return kernel_library(tmp_path)

    assert kernels({"backend": "portable"}) == (None, [])
    lib, sources = kernels({"backend": "cmsis-nn", "cmsis_nn": str(cmsis_nn), "functions": ["arm_convolve_s8"],
                            "sources": ["../../elsewhere.c"]})   # ignored: found again from the functions
    assert sources and all(s.is_file() and s.is_relative_to(lib.root / "Source") for s in sources)
    assert any(s.name == "arm_convolve_s8.c" for s in sources)
    for bad, message in ((["cmsis-nn"], "kernels: expected"), ({"backend": "fast"}, "kernels: expected"),
                         ({"backend": "cmsis-nn", "cmsis_nn": str(cmsis_nn), "functions": ["../x.c"]}, "arm_"),
                         ({"backend": "cmsis-nn", "cmsis_nn": str(cmsis_nn), "functions": ["arm_nope_s8"]},
                          "has no arm_nope_s8")):
        with pytest.raises(BadInputError, match=message):
            kernels(bad)
