"""Hand-built int8 graphs for the planner tests (shapes only; no weights values needed)."""
from __future__ import annotations

import numpy as np

from gideon_deploy.ir import Graph, Op, Tensor


class Builder:
    """Append ops to a batch-1 NCHW int8 graph: b.conv('x', 16, k=3) -> output name."""

    def __init__(self, name: str = "hand"):
        self.tensors: dict[str, Tensor] = {}
        self.ops: list[Op] = []
        self.inputs: list[str] = []
        self.name = name

    def input(self, name: str, shape: tuple[int, ...], dtype: str = "int8") -> str:
        self.tensors[name] = Tensor(name, tuple(shape), dtype)
        self.inputs.append(name)
        return name

    def _out(self, name: str, shape, dtype="int8") -> str:
        self.tensors[name] = Tensor(name, tuple(int(d) for d in shape), dtype)
        return name

    def const(self, name: str, shape, dtype="int8") -> str:
        self.tensors[name] = Tensor(name, tuple(shape), dtype, data=np.zeros(shape, dtype=dtype))
        return name

    def op(self, kind: str, inputs, out: str, shape, dtype="int8", **attrs) -> str:
        self._out(out, shape, dtype)
        self.ops.append(Op(kind, f"{kind.lower()}_{out}", tuple(inputs), (out,), attrs))
        return out

    def conv(self, x: str, cout: int, out: str, k: int = 3, stride: int = 1, pad: int | None = None) -> str:
        n, cin, h, w = self.tensors[x].shape
        pad = k // 2 if pad is None else pad
        oh, ow = (h + 2 * pad - k) // stride + 1, (w + 2 * pad - k) // stride + 1
        wt = self.const(out + "_w", (cout, cin, k, k))
        b = self.const(out + "_b", (cout,), "int32")
        return self.op("Conv", (x, wt, b), out, (n, cout, oh, ow), kernel_shape=(k, k), strides=(stride, stride),
                       pads=(pad, pad, pad, pad), dilations=(1, 1), group=1)

    def pool(self, x: str, out: str, k: int = 2) -> str:
        n, c, h, w = self.tensors[x].shape
        return self.op("MaxPool", (x,), out, (n, c, h // k, w // k), kernel_shape=(k, k), strides=(k, k),
                       pads=(0, 0, 0, 0), dilations=(1, 1), ceil_mode=0)

    def add(self, a: str, b: str, out: str) -> str:
        return self.op("Add", (a, b), out, self.tensors[a].shape)

    def concat(self, xs, out: str) -> str:
        shape = list(self.tensors[xs[0]].shape)
        shape[1] = sum(self.tensors[x].shape[1] for x in xs)
        return self.op("Concat", xs, out, shape, axis=1)

    def graph(self, outputs) -> Graph:
        return Graph(tensors=dict(self.tensors), ops=tuple(self.ops), inputs=tuple(self.inputs),
                     outputs=tuple(outputs), name=self.name).verify()


def chain_graph(sizes: list[int]) -> Graph:
    """A chain x -> t0 -> t1 ... of element-wise ops whose outputs have the given byte sizes."""
    b = Builder("chain")
    prev = b.input("x", (1, sizes[0], 1, 1))
    for i, s in enumerate(sizes[1:]):
        prev = b.op("Relu", (prev,), f"t{i}", (1, s, 1, 1))
    return b.graph([prev])


def superpoint_like(h: int = 192, w: int = 256) -> Graph:
    """SuperPoint's encoder and heads with the real channel counts (shapes only)."""
    b = Builder("superpoint_like")
    x = b.input("image", (1, 1, h, w))
    x = b.conv(x, 64, "c1a"); x = b.conv(x, 64, "c1b"); x = b.pool(x, "p1")
    x = b.conv(x, 64, "c2a"); x = b.conv(x, 64, "c2b"); x = b.pool(x, "p2")
    x = b.conv(x, 128, "c3a"); x = b.conv(x, 128, "c3b"); x = b.pool(x, "p3")
    x = b.conv(x, 128, "c4a"); x = b.conv(x, 128, "c4b")
    pa = b.conv(x, 256, "pa"); pb = b.conv(pa, 65, "pb", k=1)
    da = b.conv(x, 256, "da"); db = b.conv(da, 256, "db", k=1)
    return b.graph([pb, db])

