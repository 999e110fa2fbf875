"""Fixtures of the codegen tests: the tiny model generated once per session."""
from __future__ import annotations

import pytest

from gideon_deploy.frontend.onnx_import import load_proto
from gideon_deploy.passes import fold_model
from gideon_deploy.plan.planner import plan_graph
from gideon_deploy.target import load_target

from .tiny import gideon_head_onnx, quantize_for_test, tiny_onnx


TINY = "tiny"   # the C name (--name) of the tiny builds


def tiny_build(out, tile: str = "off", threshold="0.005", h: int = 16, w: int = 24, model=None,
               kernels: str = "portable", cmsis_nn=None, name: str = TINY, arena: str = "static",
               weights_in_sram: bool = False, share_io: bool = False, target=None):
    """Generate the tiny model (deterministic: fixed seeds; or ``model``, an ONNX proto) into ``out`` as
    `compile` would (Softmax inputs cut as quant.quantize_model does; ``kernels="cmsis-nn"`` with the
    CMSIS-NN folder ``cmsis_nn``; ``name``, ``arena``, ``weights_in_sram``, ``share_io`` as compile's options;
    ``target``: a Target object instead of stm32n6's)."""
    from gideon_deploy.codegen.backend import select_backend
    from gideon_deploy.codegen.compile import write_build
    from gideon_deploy.codegen.dropin import DropIn

    graph = fold_model(load_proto(tiny_onnx(h=h, w=w) if model is None else model))
    qgraph, params = quantize_for_test(graph, softmax_cut=True)
    target = target or load_target("stm32n6")
    backend = select_backend(kernels, target, cmsis_nn and str(cmsis_nn), env={})
    plan = plan_graph(qgraph, target, tile=tile, scratch=backend.scratch_map(qgraph, params), share_io=share_io)
    generated = write_build(out, qgraph, params, plan, target,
                            threshold=threshold if threshold == "adaptive" else float(threshold), backend=backend,
                            dropin=DropIn(name, arena, weights_in_sram), share_io=share_io)
    return qgraph, params, plan, generated


def c_file(build, suffix: str = ".c", name: str = TINY):
    """BUILD/c/<name><suffix>: the model's generated C (tiny.c, tiny.h, tiny_weights.c, ...)."""
    return build / "c" / f"{name}{suffix}"


@pytest.fixture(scope="session")
def tiny_untiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_untiled")
    return out, tiny_build(out, "off", h=32, w=48)


@pytest.fixture(scope="session")
def tiny_tiled(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_tiled")
    return out, tiny_build(out, "on", "adaptive", h=32, w=48)


@pytest.fixture(scope="session")
def tiny_cmsis_tiled(tmp_path_factory, cmsis_nn):
    out = tmp_path_factory.mktemp("tiny_cmsis_tiled")
    return out, tiny_build(out, "on", "adaptive", h=32, w=48, kernels="cmsis-nn", cmsis_nn=cmsis_nn)


@pytest.fixture(scope="session", params=["adaptive", "0.005"])
def gideon_head(request, tmp_path_factory):
    """Gideon's detector (65 logits -> Softmax -> Slice -> DepthToSpace) and coarse descriptor heads,
    at the adaptive threshold (the EMA over frames) and at 0.005 (low levels: NMS ties, top-K order)."""
    out = tmp_path_factory.mktemp("gideon_head")
    return out, tiny_build(out, "off", request.param, model=gideon_head_onnx())
