"""SuperGideon: every slot a Gumbel-softmax choice among the space's candidates; the expected cost (torch).

Super-network. Gideon's stem and heads, and per slot one module per candidate
(space.Space.candidates()), each built for the widest input c_max (the largest
of 64 and the widths). A candidate entered with c < c_max channels sees its
input zero-padded to c_max channels: a convolution over zero channels adds
nothing, max-pooling keeps them zero, so this equals the candidate built for c
with its weights' first c input channels, which is how ``subnet`` extracts the
sampled network (``W[:, :c]``). The one exception is the skip connection of the
residual and bottleneck blocks, which is the identity when c == width and a 1x1
conv-norm otherwise: both are kept and the right one is used. The heads' first
convolutions take c_max channels in the same way.

Sampling (Gumbel-softmax, straight-through, one path per slot as in GDAS). With
architecture logits alpha_s (one per candidate) and temperature tau, per slot

    g_j = -log(-log u_j),  u_j ~ U(0, 1)      (torch.Generator seeded by (seed, step))
    y   = softmax(alpha_s / tau + g),   i = argmax_j (alpha_s / tau + g)_j
    out = ((y_i - stop_gradient(y_i)) + 1) * candidate_i(x)

so the forward pass is exactly the discrete sub-network i (the gate is 1.0) and
the gradient reaches alpha_s through y_i. By the Gumbel-max property the sampled
index has probability p_s = softmax(alpha_s / tau): the expectations below,
taken under p, are the exact expectations over the sampled network. The
temperature is annealed exponentially, tau(t) = tau0 * (tau1 / tau0)^(t / T),
from tau0 (5: nearly uniform sampling, exploration) to tau1 (0.05) over the T
search steps, so that p sharpens to the argmax architecture: at the end the
expected cost is the cost of the architecture the search returns.

Expected cost (costtable.py gives per-candidate figures given the input width).
q_s, the distribution of the width entering slot s, starts as the stem's 64 and

    q_{s+1}(c') = sum_{j not skip, width_j = c'} p_s(j) + p_s(skip) q_s(c')
    E[latency] = L_stem + sum_s sum_c q_s(c) sum_j p_s(j) L(j | c) + sum_c q_S(c) L_heads(c)
    E[weights] likewise (exact: slot choices are independent, q_s depends only on slots < s)
    E[peak]   ~= max(P_stem, max_s sum_c q_s(c) sum_j p_s(j) P(j | c), sum_c q_S(c) P_heads(c))

(the peak is a max over regions; the max of the regional expectations is a
lower bound of the expected max, exact once the distribution is one-hot).
"""
from __future__ import annotations

import math
import zlib

import torch
import torch.nn.functional as F
from torch import nn

from ..gideon import GideonOutput, StemBodyHeads, normalize_descriptors
from ..layers import ConvNormAct
from .archnet import ArchGideon, make_block
from .space import OPS, STEM_WIDTH, Arch, Space

TAU0, TAU1 = 5.0, 0.05


def temperature(step: int, steps: int, tau0: float = TAU0, tau1: float = TAU1) -> float:
    """Exponential annealing from tau0 at step 0 to tau1 at step ``steps``."""
    t = min(max(step, 0), steps) / max(steps, 1)
    return tau0 * (tau1 / tau0) ** t


def step_generator(seed: int, step: int) -> torch.Generator:
    mixed = (seed * 0x9E3779B97F4A7C15 + zlib.crc32(f"gumbel/{step}".encode())) % (2**63 - 1)
    return torch.Generator().manual_seed(mixed)


def gumbel_sample(alpha: torch.Tensor, tau: float, gen: torch.Generator) -> tuple[list[int], torch.Tensor]:
    """(index per slot, straight-through gates: value 1.0, gradient of softmax(alpha / tau + g)_i)."""
    u = torch.rand(alpha.shape, generator=gen, dtype=alpha.dtype).clamp(1e-10, 1.0 - 1e-7)
    g = -torch.log(-torch.log(u))
    logits = alpha / tau + g
    y = torch.softmax(logits, dim=-1)
    idx = torch.argmax(logits.detach(), dim=-1)
    picked = y.gather(1, idx[:, None])[:, 0]
    return [int(i) for i in idx], (picked - picked.detach()) + 1.0    # exactly 1.0 forward


def probabilities(alpha: torch.Tensor, tau: float) -> torch.Tensor:
    """p_s = softmax(alpha_s / tau): the distribution of the sampled candidate of each slot."""
    return torch.softmax(alpha / tau, dim=-1)


def _pad(x: torch.Tensor, c: int) -> torch.Tensor:
    return x if x.shape[1] == c else F.pad(x, (0, 0, 0, 0, 0, c - x.shape[1]))


class SuperCandidate(nn.Module):
    """One candidate of a slot, built for c_max inputs; entered with fewer channels, zero-padded."""

    def __init__(self, op: str, width: int, cmax: int, norm: str, act: str):
        super().__init__()
        self.op, self.width, self.cmax = op, width, cmax
        self.kind = OPS[op][0]
        self.block = make_block(op, cmax, width, norm, act)
        self.proj = (ConvNormAct(cmax, width, 1, norm=norm, act=act, role=None)
                     if self.kind in ("residual", "bottleneck") and cmax == width else None)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c = x.shape[1]
        xp = _pad(x, self.cmax)
        if self.kind not in ("residual", "bottleneck"):
            return self.block(xp)
        if c == self.width:
            skip = x
        else:
            skip = self.block.skip(xp) if self.proj is None else self.proj(xp)
        return self.block.act(self.block.branch(xp) + skip)

    def source_key(self, key: str) -> str:
        """The key of this module's state dict holding sub-network block key ``key``."""
        if key.startswith("skip.") and self.proj is not None:
            return "proj." + key[len("skip."):]
        return "block." + key


def _sliced(src: torch.Tensor, dst: torch.Tensor, what: str) -> torch.Tensor:
    if src.shape == dst.shape:
        return src
    if src.dim() == 4 and src.shape[0] == dst.shape[0] and src.shape[2:] == dst.shape[2:] \
            and src.shape[1] >= dst.shape[1]:
        return src[:, :dst.shape[1]]
    raise RuntimeError(f"{what}: supernet tensor {tuple(src.shape)} does not give {tuple(dst.shape)}")


class SuperGideon(StemBodyHeads):
    def __init__(self, space: Space):
        super().__init__()
        self.space = space
        self.cands = space.candidates()
        self.cmax = max(space.input_widths())
        self.build(space.norm, space.act, nn.Sequential(), self.cmax, space.desc_dim)   # body: the slots
        self.slots = nn.ModuleList(
            nn.ModuleList(nn.Identity() if op == "skip" else SuperCandidate(op, w, self.cmax, space.norm, space.act)
                          for op, w in self.cands) for _ in range(space.slots))
        self.alpha = nn.Parameter(torch.zeros(space.slots, len(self.cands)))
        self.sample: list[int] = [0] * space.slots
        self.gates: torch.Tensor | None = None

    def weight_parameters(self) -> list[nn.Parameter]:
        return [p for n, p in self.named_parameters() if n != "alpha"]

    def set_sample(self, sample: list[int], gates: torch.Tensor | None = None) -> None:
        self.sample, self.gates = list(sample), gates

    def forward_train(self, image: torch.Tensor) -> GideonOutput:
        x = self.stem(image)
        for s, j in enumerate(self.sample):
            y = self.slots[s][j](x)
            x = y if self.gates is None else y * self.gates[s]
        x = _pad(x, self.cmax)
        logits = self.det_out(self.det_hidden(x))
        raw = self.desc_out(self.desc_hidden(x))
        return GideonOutput(logits, raw, normalize_descriptors(raw))

    def arch(self, sample: list[int] | None = None) -> Arch:
        return self.space.arch(self.sample if sample is None else sample)

    def argmax(self) -> list[int]:
        return [int(i) for i in torch.argmax(self.alpha.detach(), dim=-1)]

    def subnet(self, sample: list[int] | None = None) -> ArchGideon:
        """The sampled network as an ArchGideon with the supernet's (sliced) weights, in eval mode."""
        sample = self.sample if sample is None else list(sample)
        arch = self.space.arch(sample)
        with torch.random.fork_rng(devices=[]):
            net = ArchGideon(arch)
        own = self.state_dict()
        out = {}
        for key, dst in net.state_dict().items():
            if key.startswith("body."):
                s, rest = key[len("body."):].split(".", 1)
                cand = self.slots[int(s)][sample[int(s)]]
                src_key = f"slots.{s}.{sample[int(s)]}." + cand.source_key(rest)
            else:
                src_key = key
            out[key] = _sliced(own[src_key], dst, key) if dst.dtype.is_floating_point else own[src_key]
        net.load_state_dict(out)
        return net.eval()


class ExpectedCost:
    """E[latency], E[peak], E[weights] of the sampled network under p = softmax(alpha) (see the header)."""

    def __init__(self, table):
        space = table.space
        self.space = space
        cands = space.candidates()
        self.widths = list(space.input_widths())
        ci = {c: i for i, c in enumerate(self.widths)}
        nc, nj = len(self.widths), len(cands)
        self.lat = torch.zeros(nc, nj, dtype=torch.float64)
        self.peak = torch.zeros(nc, nj, dtype=torch.float64)
        self.wts = torch.zeros(nc, nj, dtype=torch.float64)
        self.out = torch.zeros(nj, nc, dtype=torch.float64)
        self.skip = None
        for j, (op, w) in enumerate(cands):
            if op == "skip":
                self.skip = j
                continue
            self.out[j, ci[int(w)]] = 1.0
            for c in self.widths:
                e = table.entry(c, j)
                self.lat[ci[c], j], self.peak[ci[c], j], self.wts[ci[c], j] = \
                    e["latency_ms"], e["live_bytes"], e["weights_bytes"]
        h = [table.heads[c] for c in self.widths]
        self.h_lat = torch.tensor([e["latency_ms"] for e in h], dtype=torch.float64)
        self.h_peak = torch.tensor([float(e["live_bytes"]) for e in h], dtype=torch.float64)
        self.h_wts = torch.tensor([float(e["weights_bytes"]) for e in h], dtype=torch.float64)
        self.stem = table.stem
        self.q0 = torch.zeros(nc, dtype=torch.float64)
        self.q0[ci[STEM_WIDTH]] = 1.0

    def __call__(self, probs: torch.Tensor) -> dict[str, torch.Tensor]:
        p = probs.to(torch.float64)
        q = self.q0
        lat = torch.tensor(float(self.stem["latency_ms"]), dtype=torch.float64)
        wts = torch.tensor(float(self.stem["weights_bytes"]), dtype=torch.float64)
        peaks = [torch.tensor(float(self.stem["live_bytes"]), dtype=torch.float64)]
        for s in range(p.shape[0]):
            lat = lat + q @ (self.lat @ p[s])
            wts = wts + q @ (self.wts @ p[s])
            peaks.append(q @ (self.peak @ p[s]))
            nq = p[s] @ self.out
            q = nq + p[s, self.skip] * q if self.skip is not None else nq
        lat = lat + q @ self.h_lat
        wts = wts + q @ self.h_wts
        peaks.append(q @ self.h_peak)
        return {"latency_ms": lat, "peak_bytes": torch.stack(peaks).max(), "weights_bytes": wts}

    def of_sample(self, sample: list[int]) -> dict[str, float]:
        onehot = torch.zeros(len(sample), self.lat.shape[1], dtype=torch.float64)
        for s, j in enumerate(sample):
            onehot[s, j] = 1.0
        return {k: float(v) for k, v in self(onehot).items()}


def entropy(probs: torch.Tensor) -> float:
    p = probs.detach().clamp_min(1e-12)
    return float(-(p * p.log()).sum(-1).mean() / math.log(p.shape[-1]))
