"""Group a graph's ops into NPU epochs and classify each for the latency model.

The Neural-ART NPU streams a chain of ops through its units in one hardware
epoch: a convolution accelerator, then an activation unit, then optionally a
pooling unit (../shared/design/STM32N6.md; the single-layer runs in
../shared/benchmarks/stm32n6/single_layer.csv show conv+ReLU+pool in one epoch).
The grouping rule here:

- An epoch starts at an *anchor*: Conv, ConvTranspose, Gemm/MatMul, a pooling
  op, or an element-wise op between activations (Add/Sub/Mul/Concat...).
- Into it fuse the ops that follow in a straight line (the previous output has
  exactly one consumer): activations (the activation units), and one pooling op
  after a convolution -- except after a 1x1 convolution, which the compiler runs
  in its special 1x1 mode and measured as two epochs (baseline_conv2d_1x1).
- A convolution whose kernel is taller than 3 rows is split into ceil(kh/3)
  epochs (native kernel height <= 3; baseline_conv2d_32f_7x7 ran as 3 epochs + tail).
- Views (Reshape, Flatten, Squeeze, Unsqueeze, Identity, Dropout) and the Q/DQ
  nodes of a QDQ model are free: they cost no time.
- Ops the NPU cannot run (Softmax, bilinear Resize, L2Norm, standalone
  BatchNorm, Gather, float ops) form software epochs on the Cortex-M55.

Op classes (one MAC efficiency each): conv3x3 (dense, stride 1, kernel > 1),
conv1x1 (dense 1x1 and Gemm), depthwise (group > 1), strided (dense, stride >
1), pool, eltwise, cpu, free.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..ir import Graph, Op

CONV_KINDS = frozenset({"Conv", "ConvTranspose", "Gemm", "MatMul"})
POOL_KINDS = frozenset({"MaxPool", "AveragePool", "GlobalAveragePool"})
ACTIVATION_KINDS = frozenset({"Relu", "Clip", "LeakyRelu", "PRelu", "Sigmoid", "HardSigmoid",
                              "HardSwish", "Tanh", "Affine"})
ELTWISE_KINDS = frozenset({"Add", "Sub", "Mul", "Div", "Concat", "Pad", "Slice", "Transpose",
                           "DepthToSpace", "SpaceToDepth", "Max", "Min"})
FREE_KINDS = frozenset({"Reshape", "Flatten", "Squeeze", "Unsqueeze", "Identity", "Dropout",
                        "QuantizeLinear", "DequantizeLinear", "Cast", "Shape"})
CPU_KINDS = frozenset({"Softmax", "L2Norm", "BatchNormalization", "Gather", "ReduceL2",
                       "ReduceMean", "ReduceSum", "ReduceMax", "Sqrt", "Expand"})

OP_CLASSES = ("conv3x3", "conv1x1", "depthwise", "strided", "pool", "eltwise", "cpu", "free")


def op_class(op: Op, graph: Graph) -> str:
    """The cost class of one op (see the module docstring)."""
    kind = op.kind
    if kind in FREE_KINDS:
        return "free"
    if kind == "Resize":
        # Nearest resize is pure data movement on the NPU; bilinear falls back to the CPU.
        return "eltwise" if op.attrs.get("mode", "nearest") == "nearest" else "cpu"
    if kind in CPU_KINDS:
        return "cpu"
    if kind in ("Gemm", "MatMul"):
        return "conv1x1"
    if kind in ("Conv", "ConvTranspose"):
        kernel = tuple(op.attrs.get("kernel_shape", (1, 1)))
        strides = tuple(op.attrs.get("strides", (1, 1)))
        if int(op.attrs.get("group", 1)) > 1:
            return "depthwise"
        if max(strides, default=1) > 1:
            return "strided"
        return "conv1x1" if all(k == 1 for k in kernel) else "conv3x3"
    if kind in POOL_KINDS:
        return "pool"
    if kind in ACTIVATION_KINDS or kind in ELTWISE_KINDS:
        return "eltwise"
    return "cpu"


@dataclass
class Epoch:
    """A run of ops the accelerator streams in one go (or one software op on the CPU)."""

    ops: list[Op] = field(default_factory=list)
    engine: str = "npu"          # "npu", "cpu" or "free"
    anchor_class: str = "eltwise"
    splits: int = 1              # hardware epochs this group costs (tall kernels)

    @property
    def name(self) -> str:
        return self.ops[0].name


def _kernel_rows(op: Op) -> int:
    kernel = op.attrs.get("kernel_shape") or (1, 1)
    return int(kernel[0])


def group_epochs(graph: Graph, order: list[str] | None = None) -> list[Epoch]:
    """Partition the ops (in ``order`` if given, else graph order) into epochs."""
    ops = list(graph.ops) if order is None else [graph.op(n) for n in order]
    consumers = graph.consumer_map()
    epochs: list[Epoch] = []
    current: Epoch | None = None
    for op in ops:
        cls = op_class(op, graph)
        if cls == "free":
            epochs.append(Epoch([op], engine="free", anchor_class="free"))
            continue
        if current is not None and _fuses(current, op, cls, consumers):
            current.ops.append(op)
            continue
        engine = "cpu" if cls == "cpu" else "npu"
        splits = max(1, math.ceil(_kernel_rows(op) / 3)) if op.kind in ("Conv", "ConvTranspose") else 1
        current = Epoch([op], engine=engine, anchor_class=cls, splits=splits)
        epochs.append(current)
        if engine == "cpu":
            current = None
    return epochs


def _fuses(epoch: Epoch, op: Op, cls: str, consumers: dict[str, list[Op]]) -> bool:
    last = epoch.ops[-1]
    if epoch.engine != "npu" or len(op.inputs) == 0:
        return False
    link = [name for name in op.inputs if name in last.outputs]
    if not link or len(consumers.get(link[0], [])) != 1:
        return False
    if op.kind in ACTIVATION_KINDS and op.kind != "Affine":
        return True
    anchor = epoch.ops[0]
    if cls == "pool" and anchor.kind in CONV_KINDS and not any(o.kind in POOL_KINDS for o in epoch.ops):
        return epoch.anchor_class != "conv1x1"
    return False
