"""compile end to end: byte-identical builds, failures leave no half-written BUILD, budgets."""
from __future__ import annotations

import filecmp
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from gideon_deploy import pipeline
from gideon_deploy.cli import main
from gideon_deploy.errors import EXIT_BUDGET, InternalError

pytestmark = pytest.mark.torch


@pytest.fixture(scope="module")
def small_gideon(tmp_path_factory) -> Path:
    """The zoo Gideon at 64x96: every real layer kind, small enough to compile in seconds."""
    from gideon_deploy import zoo

    path = tmp_path_factory.mktemp("model") / "gideon_64x96.onnx"
    zoo.export("gideon", path, height=64, width=96)
    return path


def _compile(model: Path, out: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONHASHSEED=str(hash(str(out)) % 1000))
    return subprocess.run([sys.executable, "-m", "gideon_deploy", "compile", str(model), "-o", str(out),
                           "--samples", "4", *args], capture_output=True, text=True, env=env, timeout=600)


def _same_tree(a: Path, b: Path) -> list[str]:
    cmp = filecmp.dircmp(a, b)
    problems = [f"{a}/{n}" for n in cmp.left_only + cmp.right_only + cmp.funny_files]
    problems += [f"{a}/{n}" for n in filecmp.cmpfiles(a, b, cmp.common_files, shallow=False)[1]]
    for sub in cmp.common_dirs:
        problems += _same_tree(a / sub, b / sub)
    return problems


@pytest.mark.slow
def test_two_runs_give_byte_identical_builds(small_gideon, tmp_path):
    first, second = tmp_path / "a" / "build", tmp_path / "b" / "build"
    for out in (first, second):   # different folders and hash seeds, fresh processes
        done = _compile(small_gideon, out)
        assert done.returncode == 0, done.stderr
    assert _same_tree(first, second) == []
    names = {p.name for p in first.iterdir()}
    for expected in ("model.folded.onnx", "model.qdq.onnx", "plan.json", "estimate.json", "quant_report.json",
                     "summary.json", "memory.svg", "c", "harness", "model.mpool", "firmware", "size_report.json"):
        assert expected in names
    c_files = {p.name for p in (first / "c").iterdir()}
    assert {"CMakeLists.txt", "gd_conv_s8.c", "gd_prefix.h"} <= c_files and len([n for n in c_files if n.endswith(".mk")]) == 1
    assert not [n for n in c_files if n.endswith((".json", ".onnx", ".npz", ".pkl"))]
    assert "built-in real photos" in done.stderr


@pytest.mark.slow
@pytest.mark.parametrize("stage", [name for name, _ in pipeline.STAGES])
def test_a_failure_at_any_stage_keeps_the_previous_build(small_gideon, tmp_path, monkeypatch, stage):
    out = tmp_path / f"build_injected_{stage}"
    out.mkdir()
    (out / pipeline.BUILD_MARKER).write_text(pipeline.MARKER_TEXT)   # a previous build: compile may replace it
    (out / "previous.txt").write_text("a previous good build")

    def boom(b):
        raise InternalError(f"injected failure in {stage}")

    stages = [(name, boom if name == stage else fn) for name, fn in pipeline.STAGES]
    monkeypatch.setattr(pipeline, "STAGES", stages)
    with pytest.raises(InternalError, match="injected"):
        pipeline.compile_model(small_gideon, out, samples=2, verify_on="host", log=lambda s: None)
    assert sorted(p.name for p in out.iterdir()) == [pipeline.BUILD_MARKER, "previous.txt"]
    assert [p.name for p in tmp_path.iterdir()] == [out.name], "something was written beside BUILD"
    leftovers = list(Path(tempfile.gettempdir()).glob(f"gideon-build-{out.name}-*"))
    assert not leftovers, "the temporary folder was left behind"


def test_an_interrupt_leaves_no_build(small_gideon, tmp_path, monkeypatch):
    def interrupted(b):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "STAGES", [("load", pipeline.stage_load), ("fold", interrupted)])
    with pytest.raises(KeyboardInterrupt):
        pipeline.compile_model(small_gideon, tmp_path / "build", log=lambda s: None)
    assert list(tmp_path.iterdir()) == []


def test_budget_exceeded_exits_5_and_writes_nothing(small_gideon, tmp_path):
    out = tmp_path / "build"
    result = CliRunner().invoke(main, ["compile", str(small_gideon), "-o", str(out), "--samples", "2",
                                       "--budget-activations", "1KiB", "--budget-weights", "10MiB"])
    assert result.exit_code == EXIT_BUDGET, result.output
    assert "over budget: activations" in result.output and "limit 1,024 B" in result.output
    assert not out.exists()


def test_stop_after_quantize_writes_the_early_artefacts_only(small_gideon, tmp_path):
    out = tmp_path / "build"
    summary = pipeline.compile_model(small_gideon, out, samples=2, stop_after="quantize", log=lambda s: None)
    names = sorted(p.name for p in out.iterdir())
    assert names == [pipeline.BUILD_MARKER, "model.folded.onnx", "model.qdq.onnx", "quant_report.json",
                     "summary.json"]
    assert summary["verification"]["identical"] is None and "worst_sqnr_db" in summary


def test_dump_ir_writes_one_text_per_pass(small_gideon, tmp_path):
    dump = tmp_path / "ir"
    pipeline.compile_model(small_gideon, tmp_path / "build", samples=2, stop_after="quantize", dump_ir=dump,
                           log=lambda s: None)
    texts = sorted(p.name for p in dump.iterdir())
    assert any("fold_batchnorm" in t for t in texts) and "zz_int8.txt" in texts
    assert "q(int8" in (dump / "zz_int8.txt").read_text()


def test_compile_opens_no_network_connection_and_writes_nothing_in_cwd(small_gideon, tmp_path, monkeypatch):
    import socket

    def refuse(*args, **kwargs):
        raise AssertionError(f"compile tried to open a network connection: {args}")

    monkeypatch.setattr(socket.socket, "connect", refuse)
    monkeypatch.setattr(socket, "create_connection", refuse)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    pipeline.compile_model(small_gideon, tmp_path / "build", samples=2, log=lambda s: None)
    assert list(cwd.iterdir()) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build", "cwd"]


def test_an_early_error_leaves_no_temporary_folder(small_gideon, tmp_path):
    from gideon_deploy.errors import BadInputError

    out = tmp_path / "build_unknown_target"
    with pytest.raises(BadInputError, match="unknown target"):
        pipeline.compile_model(small_gideon, out, target="stm32h7", log=lambda s: None)
    assert not list(Path(tempfile.gettempdir()).glob(f"gideon-build-{out.name}-*"))


def test_compile_calibrates_with_the_observer_the_model_names(small_gideon, tmp_path):
    """--observer model (the default): the metadata quant_observer (the bundled Gideon: percentile)."""
    import onnx

    m = onnx.load(small_gideon)
    p = m.metadata_props.add()
    p.key, p.value = "quant_observer", "percentile"
    tagged = tmp_path / "tagged.onnx"
    onnx.save(m, tagged)
    said: list[str] = []
    s = pipeline.compile_model(tagged, tmp_path / "a", samples=2, stop_after="quantize", log=said.append)
    assert s["observer"] == "percentile" and any("observer percentile (the model's metadata" in x for x in said)
    s = pipeline.compile_model(tagged, tmp_path / "b", samples=2, stop_after="quantize", observer="minmax",
                               log=said.append)
    assert s["observer"] == "minmax"
    s = pipeline.compile_model(small_gideon, tmp_path / "c", samples=2, stop_after="quantize", log=lambda x: None)
    assert s["observer"] == "minmax"
