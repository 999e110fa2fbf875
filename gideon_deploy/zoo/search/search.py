"""The search loop: distillation losses + the STM32N6 cost penalty, Gumbel-softmax, checkpoints.

Data and distillation losses are `zoo distill`'s (distill/train.py): the teacher's
targets are computed once per augmented photo and cached; step t draws its batch
with ``default_rng([seed, 1, t])`` (square crops of ``crop`` pixels, the reduced
training resolution); the loss of the sampled network is the uncertainty-weighted
focal + relational KL. Step t samples one candidate per slot with the Gumbel
generator seeded by (seed, t) at temperature tau(t) (supernet.py), so a resumed
search draws the same batches and the same networks as an uninterrupted one.

Objective of step t (weights theta and architecture logits alpha, one joint step,
end to end as the paper):

    L = L_distill(theta, sampled network) + lambda * sum_k relu(E_k(alpha) / limit_k - 1)

over the limits given (k: latency --latency-ms, peak activations
--max-activations, weights --max-weights), E_k the expected cost of supernet.py
from the cost table at the deployment size. With ``latency_mode="target"`` (the
default) the latency term is two-sided, lambda * |E_latency / target - 1|: the
search spends the latency it is given (with a one-sided limit a short search on
few photos drifts to the cheapest networks, whose shared weights train fastest;
docs/search.md has the measurement). AdamW for theta (lr 1e-3, weight
decay 1e-4, gradient norm clipped at 5 as distill), Adam for alpha (lr 0.01,
betas 0.5/0.999, as DARTS). During the first ``warmup`` fraction of the steps
alpha stays at 0 (uniform sampling) so that every candidate's weights train first.

Result: per slot the most probable candidate (argmax alpha). When its table cost
breaks a limit (the expectation can meet a limit that the argmax does not) it is
repaired greedily: the slot change that loses the least log-probability per unit
of excess removed, until every limit holds (``repaired`` in the result).
Checkpoint (``search.pt`` in --checkpoint, atomically, every ``ckpt_every`` steps
and at the end): supernet, logits, both optimizers, loss weights, step, history.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ...errors import BadInputError, BudgetExceededError
from .space import Arch, Space

CHECKPOINT = "search.pt"
LATENCY_MODES = ("target", "limit")
LIMIT_KEYS = {"latency_ms": "--latency-ms", "peak_bytes": "--max-activations", "weights_bytes": "--max-weights"}


@dataclass
class SearchConfig:
    steps: int = 400
    batch: int = 4
    crop: int = 96
    augs: int = 4
    seed: int = 0
    lr: float = 1e-3
    weight_decay: float = 1e-4
    lr_arch: float = 0.01
    clip: float = 5.0
    warmup: float = 0.25
    tau0: float = 5.0
    tau1: float = 0.05
    penalty: float = 2.0
    latency_ms: float | None = None
    latency_mode: str = "target"
    max_activations: int | None = None
    max_weights: int | None = None
    ckpt_every: int = 50
    threads: int = 1
    kp_threshold: float = 0.005
    space: dict[str, Any] = field(default_factory=dict)

    def limits(self) -> dict[str, float]:
        out = {"latency_ms": self.latency_ms, "peak_bytes": self.max_activations,
               "weights_bytes": self.max_weights}
        return {k: float(v) for k, v in out.items() if v is not None}


def check_budget(table, cfg: SearchConfig) -> None:
    """BudgetExceededError when no architecture of the space meets the limits (naming the cheapest)."""
    lim = cfg.limits()
    if "peak_bytes" in lim:
        least = table.smallest_peak()
        if least > lim["peak_bytes"]:
            raise BudgetExceededError(f"--max-activations {int(lim['peak_bytes']):,} B: impossible, the smallest "
                                      f"activation peak in the search space is {int(least):,} B")
    peak = lim.get("peak_bytes")
    if "latency_ms" in lim:
        least, arch = table.cheapest(peak)
        if least > lim["latency_ms"]:
            within = " within --max-activations" if peak else ""
            blocks = "none" if arch is None else ", ".join(o if w is None else f"{o}/{w}" for o, w in arch.blocks)
            raise BudgetExceededError(f"--latency-ms {lim['latency_ms']:g}: impossible, the cheapest architecture "
                                      f"of the search space{within} takes {least:.3f} ms ({blocks})")
    if "weights_bytes" in lim:
        least, _ = table.cheapest(peak, "weights_bytes")
        if least > lim["weights_bytes"]:
            raise BudgetExceededError(f"--max-weights {int(lim['weights_bytes']):,} B: impossible, the smallest "
                                      f"weights in the search space are {int(least):,} B")


def penalty(expected: dict, limits: dict[str, float], latency_mode: str = "limit"):
    import torch

    total = torch.zeros((), dtype=torch.float64)
    for k, lim in limits.items():
        ratio = expected[k] / lim - 1.0
        total = total + (ratio.abs() if k == "latency_ms" and latency_mode == "target" else torch.relu(ratio))
    return total


def repair(sample: list[int], probs: np.ndarray, price: Callable[[list[int]], dict], limits: dict[str, float],
           ) -> tuple[list[int], bool]:
    """Greedy: while a limit breaks, the single-slot change with the least log-prob loss per excess removed."""
    def excess(s):
        c = price(s)
        return sum(max(0.0, c[k] / v - 1.0) for k, v in limits.items())

    cur, changed = list(sample), False
    logp = np.log(np.maximum(probs, 1e-12))
    while excess(cur) > 0:
        e0, best = excess(cur), None
        for s in range(len(cur)):
            for j in range(probs.shape[1]):
                if j == cur[s]:
                    continue
                trial = cur[:s] + [j] + cur[s + 1:]
                gain = e0 - excess(trial)
                if gain <= 0:
                    continue
                score = (logp[s, cur[s]] - logp[s, j]) / gain
                if best is None or score < best[0]:
                    best = (score, trial)
        if best is None:
            break
        cur, changed = best[1], True
    return cur, changed


class Searcher:
    """Supernet, loss weights, the two optimizers; checkpointable."""

    def __init__(self, space: Space, table, cfg: SearchConfig):
        import torch

        from ..distill.losses import UncertaintyWeights
        from ..init import calibrate_norms, init_convs
        from .supernet import ExpectedCost, SuperGideon

        self.cfg, self.space = cfg, space
        with torch.random.fork_rng(devices=[]):
            self.net = SuperGideon(space)
        init_convs(self.net, cfg.seed, linear_outputs=("det_out", "desc_out"))
        for j in range(len(self.net.cands)):            # every candidate's norms, from a pass through it
            self.net.set_sample([j] * space.slots)
            calibrate_norms(self.net, cfg.seed)
        self.net.train()
        self.cost = ExpectedCost(table)
        self.uw = UncertaintyWeights(2)
        self.opt = torch.optim.AdamW([
            {"params": self.net.weight_parameters(), "weight_decay": cfg.weight_decay},
            {"params": list(self.uw.parameters()), "weight_decay": 0.0}], lr=cfg.lr)
        self.opt_arch = torch.optim.Adam([self.net.alpha], lr=cfg.lr_arch, betas=(0.5, 0.999))
        self.step = 0
        self.history: list[dict] = []

    def probs(self, step: int | None = None):
        """The sampling distribution at ``step`` (default: the current one; cfg.steps: the end)."""
        from .supernet import probabilities, temperature

        t = self.step if step is None else step
        return probabilities(self.net.alpha, temperature(t, self.cfg.steps, self.cfg.tau0, self.cfg.tau1))

    def train_step(self, pool) -> dict:
        import torch

        from ..distill.train import batch_losses, draw_batch
        from .supernet import gumbel_sample, step_generator, temperature

        cfg, t = self.cfg, self.step
        rng = np.random.default_rng([cfg.seed, 1, t])
        x, kp, td = draw_batch(pool, rng, cfg.batch, cfg.crop)
        tau = temperature(t, cfg.steps, cfg.tau0, cfg.tau1)
        searching = t >= int(cfg.warmup * cfg.steps)
        sample, gates = gumbel_sample(self.net.alpha, tau, step_generator(cfg.seed, t))
        self.net.set_sample(sample, gates if searching else None)
        ld, lr, _ = batch_losses(self.net, x, kp, td)
        loss = self.uw(ld, lr)
        exp = self.cost(self.probs(t))
        pen = penalty(exp, cfg.limits(), cfg.latency_mode)
        total = loss + (cfg.penalty * pen).float() if searching else loss
        self.opt.zero_grad(set_to_none=True)
        self.opt_arch.zero_grad(set_to_none=True)
        total.backward()
        params = self.net.weight_parameters() + list(self.uw.parameters())
        torch.nn.utils.clip_grad_norm_(params, cfg.clip)
        self.opt.step()
        if searching:
            self.opt_arch.step()
        self.step += 1
        return {"loss": float(loss.detach()), "det": float(ld.detach()), "desc": float(lr.detach()),
                "tau": tau, "penalty": float(pen.detach()), "E_latency_ms": float(exp["latency_ms"].detach())}

    def state(self, key: str) -> dict:
        return {"key": key, "step": self.step, "net": self.net.state_dict(), "uw": self.uw.state_dict(),
                "opt": self.opt.state_dict(), "opt_arch": self.opt_arch.state_dict(), "history": self.history}

    def load(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.uw.load_state_dict(state["uw"])
        self.opt.load_state_dict(state["opt"])
        self.opt_arch.load_state_dict(state["opt_arch"])
        self.step = int(state["step"])
        self.history = list(state["history"])


def config_key(cfg: SearchConfig, teacher: Path, photos: list[Path]) -> str:
    from ..distill.train import run_key

    d = asdict(cfg)
    for k in ("steps", "threads", "ckpt_every"):   # none of them changes the search's result
        d.pop(k)
    return run_key(d, teacher, photos)


def _save(folder: Path, state: dict) -> None:
    from ..distill.train import save_checkpoint

    save_checkpoint(folder, state, CHECKPOINT)


def _load(folder: Path | None, key: str) -> dict | None:
    from ..distill.train import load_checkpoint

    return load_checkpoint(folder, key, CHECKPOINT, "teacher, photos, space, limits, seed, batch or crop")


def run_search(teacher, images: list, space: Space, table, cfg: SearchConfig, checkpoint: Path | None = None,
               cache: Path | None = None, progress=None, stop_after: int | None = None) -> tuple[Searcher, dict]:
    """Search (or resume) to cfg.steps (``stop_after``: stop at that step, as an interruption would)."""
    import torch

    from ..distill.train import VAL_AUGS, make_pool, split_photos

    torch.set_num_threads(max(1, cfg.threads))
    check_budget(table, cfg)
    photos, train_idx, val_idx = split_photos(images)
    cb = (lambda what: (lambda i, n: progress(what, i, n, {}))) if progress else (lambda what: None)
    pool = make_pool(teacher, photos, train_idx, cfg.augs, cfg.seed, cache, "train", cb("teacher targets"))
    val = make_pool(teacher, photos, val_idx, VAL_AUGS, cfg.seed, cache, "val", cb("teacher targets (val)"))
    s = Searcher(space, table, cfg)
    key = config_key(cfg, teacher.path, photos)
    state = _load(checkpoint, key)
    if state is not None:
        s.load(state)
    start, t0 = s.step, time.perf_counter()
    end = cfg.steps if stop_after is None else min(cfg.steps, stop_after)
    while s.step < end:
        info = s.train_step(pool)
        if s.step % 10 == 0 or s.step == cfg.steps:
            s.history.append({"step": s.step, **info})
        if checkpoint is not None and (s.step % cfg.ckpt_every == 0 or s.step == end):
            _save(checkpoint, s.state(key))
        if progress:
            progress("search", s.step, cfg.steps, {k: info[k] for k in ("loss", "tau", "E_latency_ms")})
    summary = result(s, table, val)
    summary.update({"steps": s.step, "steps_this_run": s.step - start,
                    "seconds_this_run": round(time.perf_counter() - t0, 1), "teacher": teacher.path.name,
                    "photos": len(photos), "train_samples": int(len(pool["images"]))})
    return s, summary


def result(s: Searcher, table, val=None) -> dict:
    """The chosen architecture, its table cost and the search's expectation at the end."""
    import torch

    from ..distill.train import validate

    probs = s.probs(s.cfg.steps).detach()
    lim = s.cfg.limits()
    sample, repaired = repair(s.net.argmax(), probs.numpy().astype(np.float64),
                              lambda smp: table.price(s.space.arch(smp)), lim)
    arch: Arch = s.space.arch(sample)
    exp = {k: float(v) for k, v in s.cost(probs).items()}
    out = {"arch": arch, "sample": sample, "repaired": repaired, "expected": exp,
           "table": table.price(arch), "limits": lim, "history": s.history,
           "probabilities": [[round(float(v), 4) for v in row] for row in probs],
           "candidates": [f"{o}{'' if w is None else '/' + str(w)}" for o, w in s.space.candidates()]}
    if val is not None:
        with torch.no_grad():
            s.net.set_sample(sample)
            vd, vr = validate(s.net, val)
        out["val_det"], out["val_desc"] = vd, vr
    return out


def search_json(summary: dict, cfg: SearchConfig, compiled: dict | None = None) -> dict:
    """The "search" section of the architecture JSON."""
    d = {"expected": summary["expected"], "table": summary["table"], "limits": summary["limits"],
         "repaired": summary["repaired"], "steps": summary["steps"], "seed": cfg.seed,
         "teacher": summary["teacher"], "crop": cfg.crop, "batch": cfg.batch,
         "tau": [cfg.tau0, cfg.tau1], "probabilities": summary["probabilities"],
         "candidates": summary["candidates"]}
    if "val_det" in summary:
        d["val"] = {"det": summary["val_det"], "desc": summary["val_desc"]}
    if compiled is not None:
        d["estimate"] = compiled
        d["agreement"] = {k: (compiled[k] / summary["expected"][k] - 1.0) if summary["expected"][k] else 0.0
                          for k in ("latency_ms", "peak_bytes", "weights_bytes")}
    return json.loads(json.dumps(d, default=float))


def check_limits(cfg: SearchConfig) -> None:
    """--latency-mode one of LATENCY_MODES, every limit a finite positive number (else BadInputError)."""
    if cfg.latency_mode not in LATENCY_MODES:
        raise BadInputError(f"--latency-mode {cfg.latency_mode}: choose one of {', '.join(LATENCY_MODES)}")
    for k, v in cfg.limits().items():
        if not math.isfinite(v) or v <= 0:
            raise BadInputError(f"{LIMIT_KEYS[k]} {v}: must be a positive number")
