"""Export a zoo module to ONNX, byte for byte reproducible (torch).

torch.onnx.export with the legacy TorchScript exporter (``dynamo=False``; torch
2.13 defaults to the dynamo one), opset 17, fixed shapes, input ``image``
(1x1xHxW), outputs ``heatmap`` (1x1xHxW) and ``descriptors`` (1xDxH/8xW/8).
``training=PRESERVE`` on a module in eval mode: the graph computes the eval
forward, but the exporter's eval-mode peephole, which would fuse BatchNorm into
the preceding Conv, stays off, so the batchnorm variants keep their
BatchNormalization nodes for fold_batchnorm to fold. Constant folding stays on
(the affine layers' gamma/beta views become (1, C, 1, 1) initialisers).

The producer is set to gideon-deploy and its version; the exporter writes
nothing else that varies, so the same module gives the same bytes. Metadata
(``metadata_props``, sorted by key): ``model``, ``options`` (JSON, sorted keys),
``weights`` ("seeded" or the weights file's name), and ``adaptive_threshold``
when known (a trained model's detection threshold).
"""
from __future__ import annotations

import io
import warnings

import onnx
import torch

from .. import __version__

OPSET = 17
INPUT_NAME = "image"
OUTPUT_NAMES = ("heatmap", "descriptors")


def set_metadata(proto: onnx.ModelProto, metadata: dict[str, str]) -> None:
    """Replace ``proto``'s metadata_props by ``metadata``, sorted by key (so the bytes do not depend on its order)."""
    del proto.metadata_props[:]
    for key in sorted(metadata):
        proto.metadata_props.add(key=key, value=str(metadata[key]))


def onnx_bytes(module: torch.nn.Module, height: int, width: int, metadata: dict[str, str]) -> bytes:
    """The serialised ONNX of ``module`` at 1x1xHxW with ``metadata`` as metadata_props."""
    was_training = module.training
    module.eval()
    buf = io.BytesIO()
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            torch.onnx.export(module, (torch.zeros(1, 1, height, width),), buf, dynamo=False,
                              opset_version=OPSET, input_names=[INPUT_NAME],
                              output_names=list(OUTPUT_NAMES),
                              training=torch.onnx.TrainingMode.PRESERVE, do_constant_folding=True)
    finally:
        module.train(was_training)
    proto = onnx.load_from_string(buf.getvalue())
    proto.producer_name = "gideon-deploy"
    proto.producer_version = __version__
    set_metadata(proto, metadata)
    onnx.checker.check_model(proto, full_check=True)
    return proto.SerializeToString(deterministic=True)
