"""The command as a process: a closed stdout, SIGTERM and Ctrl-C end it cleanly.

Issue 13 items 5 and 8: ``plan ... | head -4`` exited 1 with "internal error:
BrokenPipeError"; SIGTERM during ``compile`` left ``gideon-build-*`` / ``gideon-size-*``
in the temp folder; Ctrl-C during code generation left gcc's ``cc*.o`` / ``cc*.s``; Ctrl-C
while the modules load printed a traceback. Each case runs ``python -m gideon_deploy``
with its own TMPDIR, so that whatever it leaves behind is seen.
"""
from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from onnx import helper

from .models import conv_net, make_model, save, vi

pytestmark = pytest.mark.slow
TIMEOUT_S = 600


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    return save(tmp_path_factory.mktemp("process"), "net.onnx", conv_net())


def _start(tmp: Path, *args, group: bool = False) -> subprocess.Popen:
    """``python -m gideon_deploy ARGS`` with its own TMPDIR (and its own process group with ``group``).

    SIGINT starts at its default disposition in the child, as in a terminal: a test run started in
    the background of a non-interactive shell inherits SIGINT ignored, and Python then keeps
    ignoring it (no KeyboardInterrupt), which is not what these tests are about."""
    scratch = tmp / "tmp"
    scratch.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(scratch))
    return subprocess.Popen([sys.executable, "-m", "gideon_deploy", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, start_new_session=group,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _litter(tmp: Path) -> list[str]:
    """What a run left in its temp folder (onnxruntime's own .ses file aside)."""
    return sorted(p.name for p in (tmp / "tmp").iterdir() if p.name != ".ses")


def _wait_for(tmp: Path, prefix: str, proc: subprocess.Popen) -> bool:
    """Wait until a temp entry starting with ``prefix`` exists (False if the process ended first)."""
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        if any(p.name.startswith(prefix) for p in (tmp / "tmp").iterdir()):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.02)
    raise AssertionError(f"no {prefix}* appeared")


def test_a_closed_stdout_is_a_quiet_exit(model, tmp_path):
    """The reader goes away before the first line (`| head -0`): exit 141 (SIGPIPE's code), nothing on stderr."""
    proc = _start(tmp_path, "plan", model)
    proc.stdout.close()
    _, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == 141, err
    assert err == "", err


def conv_chain(n: int) -> "onnx.ModelProto":
    """n 1x1 convolutions in a row: a plan listing long enough to fill a pipe."""
    rng = np.random.default_rng(0)
    inits, nodes, prev = {}, [], "x"
    for i in range(n):
        inits[f"w{i}"] = (np.eye(4) + 0.1 * rng.standard_normal((4, 4))).astype(np.float32).reshape(4, 4, 1, 1)
        nodes.append(helper.make_node("Conv", [prev, f"w{i}"], [f"t{i}"], name=f"conv{i}"))
        prev = f"t{i}"
    return make_model(nodes, [vi("x", [1, 4, 8, 8])], [vi(prev, None)], inits)


def test_plan_into_head(tmp_path):
    """`plan MODEL --json F | head -4`: head takes 4 lines and leaves while the 12 KB plan is being written
    (a 4 KiB pipe, read byte by byte); the line after it ("wrote F") meets the closed pipe."""
    model = save(tmp_path, "chain.onnx", conv_chain(120))
    np.save(tmp_path / "calib.npy", np.random.default_rng(1).uniform(0, 1, (1, 4, 8, 8)).astype(np.float32))
    proc = _start(tmp_path, "plan", model, "--calib", tmp_path / "calib.npy", "--json", tmp_path / "plan.json")
    fd = proc.stdout.fileno()
    fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, 4096)   # the smallest pipe: 4 KiB
    head = b""
    while head.count(b"\n") < 4:               # what head -4 reads: byte by byte, no read-ahead
        head += os.read(fd, 1)
    proc.stdout.close()
    _, err = proc.communicate(timeout=TIMEOUT_S)
    assert head.startswith(b"model "), head
    assert proc.returncode == 141, err
    assert err == "", err


@pytest.mark.cc
@pytest.mark.parametrize("sig, code, word, group", [(signal.SIGTERM, 143, "terminated", False),
                                                     (signal.SIGINT, 130, "interrupted", False),
                                                     (signal.SIGINT, 130, "interrupted", True)],
                         ids=["sigterm", "sigint", "ctrl-c-to-the-group"])
@pytest.mark.parametrize("moment", ["gideon-build-", "gideon-tmp-"])
def test_a_signal_during_compile_leaves_nothing_behind(model, tmp_path, sig, code, word, group, moment):
    """Stopped once its build folder exists, or while a compiler runs (to the process alone, or to its whole
    group as a terminal's Ctrl-C does): no build, no temp folder, no gcc files."""
    out = tmp_path / "BUILD"
    proc = _start(tmp_path, "compile", model, "-o", out, "--samples", "2", group=group)
    if not _wait_for(tmp_path, moment, proc):
        pytest.fail(f"compile ended before {moment}* appeared: {proc.communicate()}")
    if group:
        os.killpg(proc.pid, sig)
    else:
        proc.send_signal(sig)
    stdout, err = proc.communicate(timeout=TIMEOUT_S)
    assert proc.returncode == code, err
    assert err.strip().splitlines()[-1] == word and "Traceback" not in err, err
    assert not out.exists()
    assert _litter(tmp_path) == [], "left in the temp folder"


def test_ctrl_c_while_the_modules_load(model, tmp_path):
    """No traceback: a one-word message and exit 130 (the import of the command modules takes a while)."""
    proc = _start(tmp_path, "plan", model)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    stdout, err = proc.communicate(timeout=TIMEOUT_S)
    assert "Traceback" not in err, err
    assert proc.returncode in (130, -signal.SIGINT), err   # -SIGINT: it came before Python's own handler
    if proc.returncode == 130:
        assert err.strip() == "interrupted", err
