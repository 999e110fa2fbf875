"""Calibration: one run per sample, every float activation observed, progress only on a terminal."""
from __future__ import annotations

import io

import numpy as np
import pytest

from gideon_deploy.errors import BadInputError, UnsupportedModelError
from gideon_deploy.frontend import load_proto, run_float
from gideon_deploy.ir import Graph, Tensor
from gideon_deploy.quant.calibrate import Progress, calibrate, float_activations
from gideon_deploy.quant.prefold import fold_for_int8

from .helpers import small_model, write_arrays


def test_calibrate_observes_every_activation_exactly(tmp_path):
    write_arrays(tmp_path, (1, 1, 12, 16), n=3, seed=7)
    g = fold_for_int8(load_proto(small_model()))
    calls = []

    def runner(graph, feed, names):
        calls.append(tuple(names))
        return run_float(graph, feed, names)

    cal = calibrate(g, tmp_path, runner=runner, quiet=True, keep_inputs=1)
    assert len(calls) == 3 and cal.samples == 3 and len(cal.inputs) == 1
    assert set(calls[0]) == set(float_activations(g)) == set(cal.ranges)
    xs = [np.load(tmp_path / f"sample{i}.npy") for i in range(3)]
    outs = [run_float(g, {"image": x}, ["cat"])["cat"] for x in xs]
    lo, hi = min(float(o.min()) for o in outs), max(float(o.max()) for o in outs)
    assert cal.observed["cat"] == (min(lo, 0.0), max(hi, 0.0)) == cal.ranges["cat"]
    assert cal.ranges["image"][0] == 0.0 and cal.preprocess == "arrays used as given"


def test_calibrate_rejects_bad_sample_counts_and_many_inputs(tmp_path):
    write_arrays(tmp_path, (1, 1, 12, 16), n=1)
    g = fold_for_int8(load_proto(small_model()))
    with pytest.raises(BadInputError, match="--samples"):
        calibrate(g, tmp_path, samples=0)
    two = Graph({"a": Tensor("a", (1, 1)), "b": Tensor("b", (1, 1))}, (), ("a", "b"), ("a",))
    with pytest.raises(UnsupportedModelError, match="one model input"):
        calibrate(two, tmp_path)


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_only_on_a_terminal(monkeypatch):
    term = _Terminal()
    monkeypatch.setattr("sys.stderr", term)
    p = Progress(4, "calibrating")
    for _ in range(4):
        p.step()
    p.close()
    assert "4/4" in term.getvalue() and "#" * 30 in term.getvalue()
    quiet = _Terminal()
    monkeypatch.setattr("sys.stderr", quiet)
    p = Progress(4, "calibrating", quiet=True)
    p.step()
    p.close()
    assert quiet.getvalue() == ""
    pipe = io.StringIO()  # not a terminal
    monkeypatch.setattr("sys.stderr", pipe)
    p = Progress(4, "calibrating")
    p.step()
    p.close()
    assert pipe.getvalue() == ""
