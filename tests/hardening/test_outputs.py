"""Where commands write: compile replaces only its own builds; every output path is checked first.

Issue 13 item 6 (``compile -o DIR`` deleted whatever DIR held, the input model too; a
symlink left ``gideon-old-*`` behind) and item 8's output paths (a missing or unwritable
folder for every command that writes, ``compile -o .``, ``--dump-ir`` into an unwritable
folder): exit 3 naming the option and the folder, before the work, nothing written.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

from gideon_deploy.errors import EXIT_BAD_INPUT, EXIT_OK
from gideon_deploy.pipeline import BUILD_MARKER

from .models import assert_clean, conv_net, run_cli, save, tree, unwritable_folder


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return save(tmp_path_factory.mktemp("outputs"), "net.onnx", conv_net())


def compile_to(model: Path, out, *extra):
    return run_cli("compile", model, "-o", out, "--samples", "2", *extra)


def _old_litter() -> list[str]:
    return [p.name for p in Path(tempfile.gettempdir()).glob("gideon-old-*")]


def test_a_folder_compile_did_not_write_is_refused(model, tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"precious")
    (folder / "notes.txt").write_text("also precious")
    code, out, result = compile_to(model, folder)
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["-o", "photos", "did not write", "2 entries", "holiday.jpg",
                                                     "--force"])
    assert tree(folder) == {"holiday.jpg": b"precious", "notes.txt": b"also precious"}


def test_force_replaces_it(model, tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"old")
    code, out, result = compile_to(model, folder, "--force")
    assert_clean(code, out, result, EXIT_OK)
    assert (folder / BUILD_MARKER).is_file() and not (folder / "holiday.jpg").exists()


def test_a_previous_build_and_an_empty_folder_are_replaced(model, tmp_path):
    build = tmp_path / "BUILD"
    build.mkdir()
    code, out, result = compile_to(model, build)                       # empty: nothing to lose
    assert_clean(code, out, result, EXIT_OK)
    (build / "stale.txt").write_text("left from an older build")
    code, out, result = compile_to(model, build)                       # holds the marker: a build
    assert_clean(code, out, result, EXIT_OK)
    assert (build / BUILD_MARKER).is_file() and not (build / "stale.txt").exists()
    assert list((build / "c").glob("*_weights.c")) and (build / "gd_spec.json").is_file()


@pytest.mark.parametrize("force", [False, True])
def test_the_model_inside_the_output_folder_is_never_deleted(tmp_path, force):
    folder = tmp_path / "work"
    folder.mkdir()
    inner = save(folder, "net.onnx", conv_net())
    (folder / BUILD_MARKER).write_text("even a build folder")
    code, out, result = compile_to(inner, folder, *(["--force"] if force else []))
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["-o", "work", "holds the model", "net.onnx"])
    assert inner.is_file() and (folder / BUILD_MARKER).is_file()


def test_calibration_data_inside_the_output_folder_is_refused(model, tmp_path):
    folder = tmp_path / "BUILD"
    (folder / "calib").mkdir(parents=True)
    (folder / BUILD_MARKER).write_text("")
    code, out, result = compile_to(model, folder, "--calib", folder / "calib", "--force")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["holds the calibration data"])


@pytest.mark.parametrize("where", [".", "..", "{cwd}"])
def test_compile_into_the_current_folder_is_refused(model, tmp_path, monkeypatch, where):
    cwd = tmp_path / "here"
    cwd.mkdir()
    (cwd / BUILD_MARKER).write_text("")
    monkeypatch.chdir(cwd)
    code, out, result = compile_to(model, where.format(cwd=cwd), "--force")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["current folder"])
    assert sorted(p.name for p in cwd.iterdir()) == [BUILD_MARKER]


def test_a_symlink_to_a_build_is_followed_and_kept(model, tmp_path):
    real = tmp_path / "build-v2"
    link = tmp_path / "latest"
    code, out, result = compile_to(model, real)
    assert_clean(code, out, result, EXIT_OK)
    link.symlink_to(real, target_is_directory=True)
    before = set(_old_litter())
    code, out, result = compile_to(model, link)
    assert_clean(code, out, result, EXIT_OK)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert (real / BUILD_MARKER).is_file()
    assert set(_old_litter()) == before, "a gideon-old-* folder was left in the temp folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["build-v2", "latest"]


def test_a_dangling_symlink_is_refused(model, tmp_path):
    link = tmp_path / "latest"
    link.symlink_to(tmp_path / "gone")
    code, out, result = compile_to(model, link)
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["symbolic link", "gone", "does not exist"])


def test_a_symlink_to_a_foreign_folder_is_refused(model, tmp_path):
    folder = tmp_path / "docs"
    folder.mkdir()
    (folder / "thesis.tex").write_text("x")
    (tmp_path / "latest").symlink_to(folder)
    code, out, result = compile_to(model, tmp_path / "latest")
    assert_clean(code, out, result, EXIT_BAD_INPUT, ["did not write", "thesis.tex"])


# ----------------------------------------------------------------------------- unwritable folders

@pytest.fixture(scope="module")
def qdq(model, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("qdq") / "net.qdq.onnx"
    code, text, result = run_cli("quantize", model, "-o", out, "--quiet", "--samples", "2")
    assert_clean(code, text, result, EXIT_OK)
    return out


@pytest.fixture(scope="module")
def build(model, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("built") / "BUILD"
    code, text, result = compile_to(model, out)
    assert_clean(code, text, result, EXIT_OK)
    return out


# (command line with {model}, {qdq}, {build}, {out}: the output path under test; the option it names)
WRITERS = [
    (["inspect", "{model}", "--json", "{out}/t.json"], "--json"),
    (["fold", "{model}", "-o", "{out}/f.onnx"], "-o"),
    (["fold", "{model}", "-o", "{tmp}/f.onnx", "--dump-ir", "{out}/ir"], "--dump-ir"),
    (["quantize", "{model}", "-o", "{out}/q.qdq.onnx", "--quiet"], "-o"),
    (["quantize", "{model}", "-o", "{tmp}/q.qdq.onnx", "--report", "{out}/r.json", "--quiet"], "--report"),
    (["plan", "{model}", "--json", "{out}/p.json"], "--json"),
    (["plan", "{model}", "--svg", "{out}/p.svg"], "--svg"),
    (["check", "{model}", "--max-weights", "1MiB", "--json", "{out}/c.json"], "--json"),
    (["estimate", "{model}", "--json", "{out}/e.json"], "--json"),
    (["run", "{qdq}", "--input", "{npy}", "-o", "{out}/r.npz"], "-o"),
    (["compile", "{model}", "-o", "{out}/BUILD", "--samples", "2"], "-o"),
    (["compile", "{model}", "-o", "{tmp}/B", "--dump-ir", "{out}/ir", "--samples", "2"], "--dump-ir"),
    (["verify", "{build}", "--json", "{out}/v.json"], "--json"),
    (["eval", "{model}", "--synthetic", "{tmp}", "--json", "{out}/e.json"], "--json"),
    (["report", "{build}", "-o", "{out}/r.html"], "-o"),
    (["zoo", "export", "gideon", "-o", "{out}/z.onnx"], "-o"),
]


def _line(args, model, qdq, build, tmp, out):
    import numpy as np

    npy = tmp / "x.npy"
    np.save(npy, np.zeros((1, 1, 32, 32), np.float32))
    return [a.format(model=model, qdq=qdq, build=build, tmp=tmp, out=out, npy=npy) for a in args]


@pytest.mark.parametrize("kind", ["missing", "unwritable"])
@pytest.mark.parametrize("args, option", WRITERS, ids=[" ".join(a[:1] + [o]) for a, o in WRITERS])
def test_an_output_folder_that_cannot_be_written(model, qdq, build, tmp_path, args, option, kind):
    """Exit 3 naming the option and the folder, before any work; the build given as input is untouched."""
    out = tmp_path / "no_such_folder" if kind == "missing" else unwritable_folder(tmp_path)
    if kind == "missing" and (args[0] == "compile" or "--dump-ir" in args):   # these create missing folders
        (tmp_path / "no_such_folder").write_text("a file where the folder should be")
    before = tree(build)
    code, text, result = run_cli(*_line(args, model, qdq, build, tmp_path, out))
    assert_clean(code, text, result, EXIT_BAD_INPUT, [option, str(out)])
    assert tree(build) == before
