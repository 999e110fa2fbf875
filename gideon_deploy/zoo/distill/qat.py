"""Quantization-aware fine-tuning of a student (issue 17): fake int8 on the grids our PTQ uses.

``prepare_qat(model)`` changes a torch student (zoo Gideon or a searched
architecture, Affine norms only) in place so that its forward pass in training
rounds like the int8 pipeline (quant/quantize.py) will:

- weights: every Conv2d followed by an Affine (y = (w * x) gamma + beta) uses
  the folded weight w' = w gamma[c] rounded symmetric per output channel,
  q = clamp(round(w' / s_c), -127, 127), s_c = max|w'_c| / 127, and the float
  bias beta (int32 on s_in s_c in the PTQ: exact to far below one step).
  det_out/desc_out (plain convs with bias): the same on their own weights.
- the image: rounded on the graph input's grid (calibrated too: a set whose
  brightest pixel is 254 gets the step 254/255/255, not 1/255).
- activations: the output of every conv-norm-act, residual/bottleneck block,
  Inception concat and of det_out/desc_out (the tensors the PTQ gives a grid,
  after fusing the activation into its producer) is rounded asymmetric per
  tensor on quant.quantize.activation_qparams's grid, s = (hi - lo) / 255,
  zp = round(-128 - lo / s): x -> (clamp(round(x / s) + zp, -128, 127) - zp) s.
  [lo, hi] is either fixed, ``grids`` from ``deployment_grids`` (the grids
  `compile` gives the start: min-max on calibration photos, the Softmax input
  cut, Concat unions), or without ``grids`` the running extremes seen in
  training (widened only; lo <= 0 <= hi, as the PTQ's grids include 0).
- gradients: straight-through (d round(x) / dx = 1 inside the range, 0 where
  the clamp cuts).

The softmax, the heatmap and the L2 normalisation are left float (their int8
grids are calibrated on the final map and cost little, docs/quantization.md).
BatchNorm students are refused: their train-mode statistics do not fold.

``snap_weights(model)`` (after training) writes the rounded folded weights
back, w := q s_c, gamma := 1, so the float32 model carries exactly the weights
int8 will: its per-channel max is 127 s_c, so the PTQ finds the same scale and
codes and the float32 and int8 models differ only in their activations.
``release_qat(model)`` removes the hooks and the fake rounding.
"""
from __future__ import annotations

import types

from ...errors import BadInputError

QAT_TARGETS = ("teacher", "self")
QAT_GRIDS = ("deployment", "running")
INPUT = "input"             # the observer of the image (the graph input has a calibrated grid too)
QMIN, QMAX = -128, 127
WMAX = 127


def fake_weight(w):
    """Symmetric per-output-channel int8 rounding of a conv weight, straight-through."""
    import torch

    amax = w.detach().abs().flatten(1).amax(1).clamp_min(1e-12).view(-1, 1, 1, 1)
    scale = amax / WMAX
    return w + (torch.round(w / scale) * scale - w).detach()


def fold_affine(conv, affine):
    """(w * gamma[c], beta): a bias-free conv and its Affine as one conv."""
    return conv.weight * affine.gamma.view(-1, 1, 1, 1), affine.beta


class ActObserver:
    """[lo, hi] of one tensor (running extremes, or a fixed grid) and its asymmetric int8 rounding."""

    def __init__(self, grid: tuple[float, float] | None = None):
        self.lo, self.hi = (0.0, 0.0) if grid is None else (float(grid[0]), float(grid[1]))
        self.fixed = grid is not None

    def __call__(self, module, inputs, output):
        import torch

        if module.training and not self.fixed:
            x = output.detach()
            self.lo = min(self.lo, float(x.min()))
            self.hi = max(self.hi, float(x.max()))
        if self.hi <= self.lo:
            return output
        from ...quant.quantize import activation_qparams

        scale, zp = activation_qparams(self.lo, self.hi)
        scale, zp = float(scale), int(zp)
        clipped = output.clamp((QMIN - zp) * scale, (QMAX - zp) * scale)
        return clipped + (torch.round(clipped / scale) * scale - clipped).detach()


def _conv_norm_act_forward(self, x):
    import torch.nn.functional as F

    conv, norm = self[0], self[1]
    w, b = fold_affine(conv, norm)
    y = F.conv2d(x, fake_weight(w), b, conv.stride, conv.padding)
    return self[2](y) if len(self) > 2 else y


def _plain_conv_forward(self, x):
    import torch.nn.functional as F

    return F.conv2d(x, fake_weight(self.weight), self.bias, self.stride, self.padding)


def _grid_modules(model):
    """(name, module, rounds its output): the rounded convs and the tensors with a grid.

    The last conv of an Inception path writes into the Concat, whose inputs and
    output share one grid (quant/quantize.py): only the concat is rounded."""
    from ..layers import ConvNormAct, InceptionBlock, _SkipBlock

    path_ends = set()
    for name, m in model.named_modules():
        if isinstance(m, InceptionBlock):
            path_ends |= {f"{name}.path1", f"{name}.path3.1", f"{name}.path5.1", f"{name}.pool.1"}
    for name, m in model.named_modules():
        if isinstance(m, (ConvNormAct, _SkipBlock, InceptionBlock)) or name in ("det_out", "desc_out"):
            yield name, m, name not in path_ends


def onnx_scope(name: str) -> str:
    """The torch.onnx scope of a module path: body.1.branch.1 -> /body/body.1/branch/branch.1/."""
    tokens: list[str] = []
    for part in name.split("."):
        tokens.append(f"{tokens[-1]}.{part}" if part.isdigit() and tokens else part)
    return "/" + "/".join(tokens) + "/"


def deployment_grids(model, onnx_path, calib) -> dict[str, tuple[float, float]]:
    """Module name -> [lo, hi] of the int8 grid `compile` gives its output tensor.

    ``onnx_path``: the model's own export. It is folded and quantized as
    `compile` does (min-max on ``calib``, the Softmax input cut, Concat unions);
    a module's tensor is the last quantized activation inside its ONNX scope
    (det_out: its Conv output), and its grid is read back from (scale, zp) by
    quant.report.grid_range: [(-128 - zp) s, (127 - zp) s]."""
    from ...frontend import load_model
    from ...quant import quantize_model
    from ...quant.prefold import fold_for_int8
    from ...quant.report import grid_range

    qgraph, _, _ = quantize_model(fold_for_int8(load_model(str(onnx_path))), calib, quiet=True, with_qdq=False)
    order = [o for op in qgraph.ops for o in op.outputs
             if not qgraph.tensors[o].is_const and qgraph.tensors[o].quant is not None]
    grids = {INPUT: grid_range(qgraph.tensors[qgraph.inputs[0]].quant)}
    for name, _, rounded in _grid_modules(model):
        if not rounded:
            continue
        scope = onnx_scope(name)
        inside = [o for o in order if o.startswith(scope)]
        if not inside:
            raise BadInputError(f"--qat: no quantized tensor of {name} (scope {scope}) in the folded graph")
        grids[name] = grid_range(qgraph.tensors[inside[-1]].quant)
    return grids


def prepare_qat(model, grids: dict[str, tuple[float, float]] | None = None) -> dict[str, ActObserver]:
    """Fake int8 in ``model`` (in place); returns the activation observers by module name.

    ``grids`` (deployment_grids): fixed activation grids; without them each
    tensor's grid follows its running extremes."""
    from torch import nn

    from ..layers import Affine, ConvNormAct

    if any(isinstance(m, nn.BatchNorm2d) for m in model.modules()):
        raise BadInputError("--qat: the student has BatchNorm layers, whose training statistics do not fold "
                            "into the convolutions; use --norm affine")
    observers: dict[str, ActObserver] = {}
    for name, m, rounded in _grid_modules(model):
        if isinstance(m, ConvNormAct):
            if not isinstance(m[1], Affine):
                raise BadInputError(f"--qat: {name} has no Affine after its convolution")
            m.forward = types.MethodType(_conv_norm_act_forward, m)
        elif isinstance(m, nn.Conv2d):
            m.forward = types.MethodType(_plain_conv_forward, m)
        if not rounded:
            continue
        obs = ActObserver(None if grids is None else grids[name])
        obs.handle = m.register_forward_hook(obs)
        observers[name] = obs
    obs = ActObserver(None if grids is None else grids[INPUT])
    obs.handle = model.stem.register_forward_pre_hook(lambda m, args: (obs(m, (), args[0]),))
    observers[INPUT] = obs
    model._qat_observers = observers
    return observers


def release_qat(model) -> None:
    """Removes the fake rounding: the model computes in float32 again."""
    for name, m, _ in _grid_modules(model):
        m.__dict__.pop("forward", None)
    for obs in model._qat_observers.values():
        obs.handle.remove()
    del model._qat_observers


def snap_weights(model) -> int:
    """Writes the int8-rounded folded weights back (gamma := 1); returns the number of convs snapped."""
    import torch

    from ..layers import Affine, ConvNormAct

    n = 0
    with torch.no_grad():
        for name, m, _ in _grid_modules(model):
            if isinstance(m, ConvNormAct) and isinstance(m[1], Affine):
                w, _ = fold_affine(m[0], m[1])
                m[0].weight.copy_(fake_weight(w))
                m[1].gamma.fill_(1.0)
                n += 1
            elif name in ("det_out", "desc_out"):
                m.weight.copy_(fake_weight(m.weight))
                n += 1
    return n


def observer_state(model) -> dict[str, list[float]]:
    return {k: [o.lo, o.hi] for k, o in sorted(model._qat_observers.items())}


def load_observer_state(model, state: dict[str, list[float]]) -> None:
    for k, (lo, hi) in state.items():
        model._qat_observers[k].lo, model._qat_observers[k].hi = lo, hi
