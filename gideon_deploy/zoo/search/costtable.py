"""The search's cost table: per-candidate STM32N6 latency, activation peak and weights from `estimate`.

Every figure comes from the pipeline `gideon-deploy estimate` runs
(pipeline.load_int8, then pipeline.plan_and_estimate: fold, calibrate, int8,
plan, latency model) on a small, complete ONNX network that holds the
candidate *in its context*, at the deployment size (default 192x256):

- candidate (op, width) entering with width c: stem + [conv3 64 -> c if c != 64]
  + the candidate (c -> width) + heads; its *slot* figures are those of the ONNX
  nodes under ``/body/body.<last>/`` (archnet.py keeps Gideon's node names);
- heads entering with width c: stem + [conv3 to c, or a skip for c = 64] + heads:
  gives the stem's figures and the heads' (``det_*``, ``desc_*``, softmax, L2
  norm, pixel shuffle: everything not under /stem/ or /body/).

Figures of a region R of a network (its nodes):

    latency_R = sum of estimate's per-layer time_us over R's layers / 1000        (ms)
    live_R    = max over plan steps of R of sum of the sizes of the buffers live
                at that step (the plan's lifetimes; inputs and outputs are live
                throughout, as compile keeps them)                               (bytes)
    weights_R = sum of the plan's weight placements of R's constants             (bytes)

and a whole network of the space is priced from the table as

    latency  = latency_stem + sum_s latency(op_s, w_s | c_s) + latency_heads(c_S)
    peak     = max(live_stem, max_s live(op_s, w_s | c_s), live_heads(c_S))
    weights  = weights_stem + sum_s weights(op_s, w_s | c_s) + weights_heads(c_S)

c_s the width entering slot s (space.Arch.widths_in). A skip costs nothing.
``benchmarks/dnas.py`` measures how well these sums match `estimate` on whole
sampled networks (docs/search.md).

Each measured network is cached as JSON in the cache folder, named by a SHA-256
of the network's architecture JSON, the bytes of every file of the target's
folder (target, cost coefficients, fit) and the package version: a change of
any of them measures again.
"""
from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ... import __version__
from ...errors import BadInputError
from .space import STEM_WIDTH, Arch, Candidate, Space

CACHE_VERSION = 1
STEM, HEADS = "stem", "heads"


def no_cost() -> dict[str, float]:
    """The figures of a region with no layer (a skip, a region the network lacks)."""
    return {"latency_ms": 0.0, "live_bytes": 0, "weights_bytes": 0}


def default_cache() -> Path:
    return Path(tempfile.gettempdir()) / "gideon-search-cache"


def region_of(name: str) -> str:
    """'stem', 'body.<s>' or 'heads' of an ONNX node or constant name (Gideon's naming)."""
    n = name.lstrip("/")
    if n.startswith("stem/") or n.startswith("stem."):
        return STEM
    if n.startswith("body/body.") or n.startswith("body."):
        rest = n.split("body.", 1)[1]
        return "body." + rest.split("/", 1)[0].split(".", 1)[0]
    return HEADS


def _target_digest(target) -> str:
    h = hashlib.sha256()
    folder = Path(target.path).parent
    for p in sorted(folder.iterdir()):
        if p.is_file():
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def measure_onnx(path: str | Path, target) -> dict:
    """Whole-network and per-region figures of an ONNX file, as `estimate` computes them."""
    from ... import pipeline

    qgraph, _ = pipeline.load_int8(path)
    plan, est = pipeline.plan_and_estimate(qgraph, target)
    regions: dict[str, dict[str, float]] = {}

    def reg(name: str) -> dict[str, float]:
        return regions.setdefault(region_of(name), no_cost())

    for layer in est.layers:
        reg(layer.name)["latency_ms"] += layer.time_us / 1000.0
    for name, place in plan.weights.items():
        reg(name)["weights_bytes"] += place.size
    for i, step in enumerate(plan.steps):
        live = sum(plan.buffer_sizes[b] for b, lt in plan.lifetimes.items()
                   if b in plan.buffer_sizes and lt.start <= i <= lt.end)
        r = reg(step.ops[0])
        r["live_bytes"] = max(r["live_bytes"], live)
    return {"latency_ms": est.latency_ms, "peak_bytes": plan.activations_peak_bytes,
            "weights_bytes": plan.weights_bytes, "plan": plan.kind, "regions": regions}


def measure_arch(arch: Arch, target, cache: Path | None = None) -> dict:
    """measure_onnx of the seeded network of ``arch``, cached by (arch, target files, version)."""
    from .archnet import arch_onnx
    from .space import arch_json_text

    key = hashlib.sha256(json.dumps([CACHE_VERSION, __version__, arch_json_text(arch), _target_digest(target)])
                         .encode()).hexdigest()[:32]
    file = None if cache is None else Path(cache) / f"cost-{key}.json"
    if file is not None and file.is_file():
        try:
            return json.loads(file.read_text())
        except (OSError, json.JSONDecodeError):
            pass                                   # a damaged entry is measured again
    with tempfile.TemporaryDirectory() as tmp:
        onnx_path = Path(tmp) / "net.onnx"
        onnx_path.write_bytes(arch_onnx(arch))
        fig = measure_onnx(onnx_path, target)
    if file is not None:
        from ...fileio import write_atomically

        file.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(file, json.dumps(fig, sort_keys=True))
    return fig


def context_arch(space: Space, cand: Candidate | None, cin: int) -> Arch:
    """The network measuring ``cand`` entered with width ``cin`` (cand None: the heads entered with cin)."""
    pre: list[Candidate] = [] if cin == STEM_WIDTH else [("conv3", cin)]
    if cand is None:
        blocks = pre or [("skip", None)]
    else:
        blocks = pre + [cand]
    return Arch(tuple(blocks), space.norm, space.act, space.desc_dim, space.height, space.width)


@dataclass
class CostTable:
    """Figures per (input width, candidate) and of the stem and heads; ``price(arch)`` sums them."""

    space: Space
    cand: dict[tuple[int, int], dict[str, float]]        # (input width, candidate index) -> figures
    heads: dict[int, dict[str, float]]                   # input width -> figures
    stem: dict[str, float]

    def entry(self, cin: int, j: int) -> dict[str, float]:
        if self.space.candidates()[j][0] == "skip":
            return no_cost()
        return self.cand[(cin, j)]

    def price(self, arch: Arch) -> dict[str, float]:
        """Latency (ms), peak (bytes) and weights (bytes) of ``arch`` from the table."""
        cands = self.space.candidates()
        widths = arch.widths_in()
        lat, peak, wts = self.stem["latency_ms"], self.stem["live_bytes"], self.stem["weights_bytes"]
        for s, c in enumerate(arch.blocks):
            if c not in cands:
                raise BadInputError(f"block {s} {c} is not in the search space")
            e = self.entry(widths[s], cands.index(c))
            lat, peak, wts = lat + e["latency_ms"], max(peak, e["live_bytes"]), wts + e["weights_bytes"]
        h = self.heads[widths[-1]]
        return {"latency_ms": lat + h["latency_ms"], "peak_bytes": max(peak, h["live_bytes"]),
                "weights_bytes": wts + h["weights_bytes"]}

    def cheapest(self, max_peak: float | None = None, objective: str = "latency_ms") -> tuple[float, Arch | None]:
        """The least table ``objective`` (latency_ms or weights_bytes) over the space, every region's
        peak within ``max_peak``.

        Dynamic programming over the width entering each slot: both objectives are
        sums of per-slot terms given that width, and the peak is within the limit
        when every region's is. Returns (value, arch), or (inf, None) when nothing fits."""
        cands = self.space.candidates()
        fits = (lambda e: True) if max_peak is None else (lambda e: e["live_bytes"] <= max_peak)
        inf = float("inf")
        if not fits(self.stem):
            return inf, None
        best: dict[int, tuple[float, list[int]]] = {STEM_WIDTH: (float(self.stem[objective]), [])}
        for _ in range(self.space.slots):
            nxt: dict[int, tuple[float, list[int]]] = {}
            for cin, (cost, path) in sorted(best.items()):
                for j, (op, w) in enumerate(cands):
                    e = self.entry(cin, j)
                    if not fits(e):
                        continue
                    cout = cin if op == "skip" else int(w)
                    c = cost + e[objective]
                    if cout not in nxt or c < nxt[cout][0]:
                        nxt[cout] = (c, path + [j])
            best = nxt
        options = [(cost + self.heads[c][objective], path) for c, (cost, path) in best.items()
                   if fits(self.heads[c])]
        if not options:
            return inf, None
        cost, path = min(options, key=lambda t: (t[0], t[1]))
        return cost, self.space.arch(path)

    def smallest_peak(self) -> float:
        """The least table peak of any architecture of the space."""
        values = sorted({self.stem["live_bytes"], *(e["live_bytes"] for e in self.cand.values()),
                         *(e["live_bytes"] for e in self.heads.values())})
        for v in values:
            if self.cheapest(v)[1] is not None:
                return float(v)
        return float("inf")

    def to_json(self) -> dict:
        cands = self.space.candidates()
        return {"stem": self.stem,
                "heads": {str(c): v for c, v in sorted(self.heads.items())},
                "candidates": [{"op": cands[j][0], "width": cands[j][1], "cin": cin, **v}
                               for (cin, j), v in sorted(self.cand.items())]}


def _region(fig: dict, name: str) -> dict[str, float]:
    return dict(fig["regions"].get(name) or no_cost())


def build_table(space: Space, target=None, cache: Path | None = None,
                progress: Callable[[int, int], None] | None = None) -> CostTable:
    """Measure (or read from the cache) every candidate in every input width, and the heads."""
    from ...target import load_target

    target = load_target("stm32n6") if target is None else target
    cache = default_cache() if cache is None else cache
    cands = space.candidates()
    jobs: list[tuple[int, int | None]] = [(c, None) for c in space.input_widths()]
    jobs += [(c, j) for c in space.input_widths() for j, (op, _) in enumerate(cands) if op != "skip"]
    table = CostTable(space, {}, {}, {})
    for n, (cin, j) in enumerate(jobs):
        if progress:
            progress(n, len(jobs))
        arch = context_arch(space, None if j is None else cands[j], cin)
        fig = measure_arch(arch, target, cache)
        if j is None:
            table.heads[cin] = _region(fig, HEADS)
            if cin == STEM_WIDTH:
                table.stem = _region(fig, STEM)
        else:
            table.cand[(cin, j)] = _region(fig, f"body.{len(arch.blocks) - 1}")
    if progress:
        progress(len(jobs), len(jobs))
    return table
