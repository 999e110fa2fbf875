"""The architecture search's figures (issue 18, docs/search.md): cost-table fidelity, a real search, a sweep.

    python benchmarks/dnas.py cost [--n 20] [--seed 0]
    python benchmarks/dnas.py search [--latency-ms 9] [--steps 600] [--work /tmp/gideon-dnas]
    python benchmarks/dnas.py sweep [--targets 7,8,9] [--steps 600] [--distill-steps 300] [--seeds 0,1]
                                    [--jobs 2] [--warps 3] [--no-distill] [--work ...] [--json OUT]
    python benchmarks/dnas.py figure --from OUT.json --svg docs/search_sweep.svg

cost: the search's predicted cost (the cost table summed as costtable.py says)
against `estimate` (pipeline.load_int8 + plan_and_estimate, what the CLI runs)
on ``--n`` sub-networks of the default space drawn uniformly with the seed, at
192x256: per network and the mean / max absolute difference in % of latency,
peak activations and weights. Also the expected cost under a random logit
matrix against the mean of the table prices of 2000 networks sampled from it.

search: `zoo search` (teacher alike-t, photos ../shared/images/train, crop 96,
batch 4, 4 augmentations, seed 0, one torch thread) with its wall time, then
`gideon-deploy compile` of the found architecture's ONNX (with the budgets
--max-latency-ms, --max-activations 827KB, --max-weights 601KB): its latency,
peak and weights next to the search's expectation.

sweep: a search per latency target, then each found architecture and the zoo
Gideon distilled with the same budget (zoo distill, --distill-steps, batch 8,
crop 128, the same photos, --augs / --kp-threshold / --balance as `zoo
distill`'s, defaults the paper's 0.005 and uncertainty weights; one run per
seed of --seeds, default --seed; a
larger --distill-steps resumes the checkpoints of a shorter run), compiled
without budgets for their figures, then evaluated in float32 on the held-out
synthetic set of benchmarks/eval_large.py (17 photos, --warps changed images
each): the validation losses against the teacher (focal detection, relational
KL), Rep / MMA@3 / MS with their 95 % intervals, the teacher agreement (the
share of the student's best 1000 points within 1 px of one of the teacher's,
eval/agreement.py, with its interval; beside it what uniformly random points would
get, and the bundled Gideon's, as references), and each found network's paired change
against the zoo Gideon of the same seed (the same pairs resampled, bootstrap.py),
per seed and over the seeds pooled. Then the curve (JSON `curve`): the found networks
in the order of compiled latency, each figure's mean over the seeds and whether it is
monotone, and each step to the next network as a pooled paired change with its
interval (over the pairs) and the number of seeds whose own change is positive.
--jobs N runs N searches or distillations at once (one torch thread each).
Everything goes to --work (resumable: the searches and distillations checkpoint).
--finished-only trains nothing: it evaluates the students of --seeds that finished
(a network then has as many seeds as finished; each step pools the seeds both share).

figure: from a sweep's --json, the accuracy/latency curve (one chart per
figure of CURVE: the mean over the seeds of each student against its compiled
latency, the zoo Gideon highlighted, a line at the paper's 9.0 ms) as one SVG.
"""
from __future__ import annotations

import argparse
import json
import random
import subprocess
import sys
import time
from pathlib import Path

from gideon_deploy.paths import shared_dir

SHARED = shared_dir()
TEACHER = SHARED / "models" / "alike-t_192x256.onnx"
PHOTOS = SHARED / "images" / "train"
BUNDLED = Path(__file__).resolve().parent.parent / "gideon_deploy" / "zoo" / "weights" / "gideon_default.onnx"


def pct(a: float, b: float) -> float:
    return 100.0 * abs(a / b - 1.0) if b else 0.0


def part_cost(args) -> dict:
    import numpy as np
    import torch

    from gideon_deploy.target import load_target
    from gideon_deploy.zoo.search.costtable import build_table, measure_arch
    from gideon_deploy.zoo.search.space import Space
    from gideon_deploy.zoo.search.supernet import ExpectedCost

    torch.set_num_threads(1)
    space, target = Space(), load_target("stm32n6")
    t0 = time.perf_counter()
    table = build_table(space, target, cache=args.work / "cost")
    t_table = time.perf_counter() - t0
    rng, n = random.Random(args.seed), len(space.candidates())
    rows = []
    for _ in range(args.n):
        arch = space.arch([rng.randrange(n) for _ in range(space.slots)])
        p, m = table.price(arch), measure_arch(arch, target)
        rows.append({"blocks": ",".join(o if w is None else f"{o}/{w}" for o, w in arch.blocks),
                     **{f"{k}_table": p[k] for k in ("latency_ms", "peak_bytes", "weights_bytes")},
                     **{f"{k}_estimate": m[k] for k in ("latency_ms", "peak_bytes", "weights_bytes")},
                     "plan": m["plan"]})
    print("| blocks | latency table / estimate (ms) | peak table / estimate (B) | weights table / estimate (B) |")
    print("|---|---|---|---|")
    for r in rows:
        print(f"| {r['blocks']} | {r['latency_ms_table']:.3f} / {r['latency_ms_estimate']:.3f} | "
              f"{r['peak_bytes_table']:,} / {r['peak_bytes_estimate']:,} | "
              f"{r['weights_bytes_table']:,} / {r['weights_bytes_estimate']:,} |")
    out = {"networks": len(rows), "table_seconds": round(t_table, 1)}
    for k in ("latency_ms", "peak_bytes", "weights_bytes"):
        d = [pct(r[f"{k}_table"], r[f"{k}_estimate"]) for r in rows]
        out[f"{k}_mean_abs_pct"], out[f"{k}_max_abs_pct"] = float(np.mean(d)), float(np.max(d))
    # the expectation against sampling
    cost = ExpectedCost(table)
    alpha = torch.randn(space.slots, n, generator=torch.Generator().manual_seed(args.seed))
    p = torch.softmax(alpha, -1).double()
    exp = cost(p)
    g = np.random.default_rng(args.seed)
    ps = [p[s].numpy() / p[s].numpy().sum() for s in range(space.slots)]
    draws = [[int(g.choice(n, p=ps[s])) for s in range(space.slots)] for _ in range(2000)]
    mc = np.mean([table.price(space.arch(d))["latency_ms"] for d in draws])
    out["expected_latency_ms"], out["sampled_mean_latency_ms"] = float(exp["latency_ms"]), float(mc)
    print(json.dumps(out, indent=1, sort_keys=True))
    return out


def compile_check(onnx_path: Path, build: Path, latency_ms: float | None, budgets: bool = True) -> dict:
    """`gideon-deploy compile` of the ONNX (with the budgets, or without them: figures only)."""
    cmd = [sys.executable, "-m", "gideon_deploy", "compile", str(onnx_path), "-o", str(build)]
    if budgets:
        cmd += ["--max-activations", "827KB", "--max-weights", "601KB"]
    if budgets and latency_ms is not None:
        cmd += ["--max-latency-ms", str(latency_ms)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        return {"exit_code": r.returncode, "message": (r.stdout + r.stderr).strip().splitlines()[-1:]}
    s = json.loads((build / "summary.json").read_text())
    return {"exit_code": 0, "latency_ms": s["latency_ms"], "peak_bytes": s["activations_peak_bytes"],
            "weights_bytes": s["weights_bytes"]}


def run_search(args, target: float, tag: str) -> dict:
    from gideon_deploy.zoo.search import search_architecture
    from gideon_deploy.zoo.search.archnet import export_arch
    from gideon_deploy.zoo.search.search import SearchConfig

    out = args.work / f"arch-{tag}.json"
    cfg = SearchConfig(steps=args.steps, batch=4, crop=96, augs=4, seed=args.seed, latency_ms=target, threads=1)
    t0 = time.perf_counter()
    s = search_architecture(TEACHER, [PHOTOS], out, config=cfg, checkpoint=args.work / f"ck-{tag}",
                            cache=args.work / "cost")
    wall = time.perf_counter() - t0
    onnx_path = args.work / f"arch-{tag}.onnx"
    export_arch(s["arch"], onnx_path)
    comp = compile_check(onnx_path, args.work / f"build-{tag}", target)
    row = {"target_ms": target, "blocks": ",".join(o if w is None else f"{o}/{w}" for o, w in s["arch"].blocks),
           "wall_s": round(wall, 1), "search_s": s["seconds_this_run"], "steps": s["steps"],
           "repaired": s["repaired"], "expected": s["expected"], "estimate": s["estimate"], "compile": comp,
           "supernet_val": {"det": s.get("val_det"), "desc": s.get("val_desc")}, "arch_json": str(out)}
    if comp.get("exit_code") == 0:
        row["agreement_pct"] = {k: 100.0 * (comp[k] / s["expected"][k] - 1.0)
                                for k in ("latency_ms", "peak_bytes", "weights_bytes")}
    print(json.dumps(row, sort_keys=True), flush=True)
    return row


def distill_one(args, tag: str, arch_json: Path | None, seed: int) -> dict:
    """One student distilled (resumable) and compiled without budgets; no evaluation."""
    import torch

    from gideon_deploy.zoo.distill import DistillConfig, distill
    from gideon_deploy.zoo.search.space import load_arch

    torch.set_num_threads(1)
    name = f"{tag}-s{seed}"
    out, ckdir = student_files(args, tag, seed)
    cfg = DistillConfig(steps=args.distill_steps, batch=8, crop=128, augs=args.augs, val_every=50, seed=seed,
                        threads=1, kp_threshold=args.kp_threshold, balance=args.balance, schedule=args.schedule)
    t0 = time.perf_counter()
    s = distill(TEACHER, [PHOTOS], out, config=cfg, checkpoint=ckdir,
                cache=args.work / "targets", arch=None if arch_json is None else load_arch(arch_json))
    h = s["history"][-1]
    row = {"student": tag, "seed": seed, "onnx": str(out), "train_s": round(time.perf_counter() - t0, 1),
           "val_det": h["val_det"], "val_desc": h["val_desc"],
           "compile": compile_check(out, args.work / f"sbuild-{name}", None, budgets=False)}
    print(json.dumps(row, sort_keys=True), flush=True)
    return row


def student_files(args, tag: str, seed: int) -> tuple[Path, Path]:
    """The student's ONNX and its distillation checkpoint folder in --work."""
    return args.work / f"student-{tag}-s{seed}.onnx", args.work / f"dck-{tag}-s{seed}"


def distilled(args, tag: str, seed: int) -> bool:
    """Whether the student's distillation in --work has run all --distill-steps (its ONNX written)."""
    import torch

    from gideon_deploy.zoo.distill.train import CHECKPOINT

    out, ckdir = student_files(args, tag, seed)
    ck = ckdir / CHECKPOINT
    if not out.is_file() or not ck.is_file():
        return False
    return torch.load(ck, map_location="cpu", weights_only=False)["step"] >= args.distill_steps


FIGURES = ("rep_i", "rep_v", "mma3_i", "mma3_v", "ms_i", "ms_v")


def float_run(model: Path | str, dataset):
    """The float32 protocol.Run of one model (its default threshold, as `eval`)."""
    from gideon_deploy.eval.keypoints import parse_threshold
    from gideon_deploy.eval.protocol import run_models
    from gideon_deploy.eval.runners import OrtModel

    m = OrtModel(model)
    return run_models(dataset, m.size, m, parse_threshold("adaptive"), m.metadata_threshold)


def pooled_change(runs, bases, seed: int) -> dict:
    """figure -> [change %, 95 % interval] of ``runs`` against ``bases`` (run i against base i over
    the same pairs), the runs' pairs side by side, each sequence a cluster of its own run
    (eval.evaluate.compare_rows does this for one pair of runs; here also pooled over seeds)."""
    import numpy as np

    from gideon_deploy.eval.bootstrap import change_ci
    from gideon_deploy.eval.protocol import KINDS

    out = {}
    for kind, key in KINDS:
        for name in ("rep", "mma3", "ms"):
            q, f, seqs = [], [], []
            for i, (run, base) in enumerate(zip(runs, bases)):
                a, s = run.values(kind, name)
                b, _ = base.values(kind, name)
                q.append(a)
                f.append(b)
                seqs += [f"s{i}/{x}" for x in s]
            q, f = np.concatenate(q), np.concatenate(f)
            out[f"{name}_{key}"] = [float(100.0 * (q.mean() / f.mean() - 1.0)), change_ci(q, f, seqs, seed)]
    return out


def chance_agreement(teacher_run, size: tuple[int, int]) -> float:
    """The teacher agreement of points placed uniformly at random: the mean share of the
    image within DISTANCE of one of the teacher's points (integer pixels; eval/agreement.py)."""
    import numpy as np

    from gideon_deploy.eval.agreement import DISTANCE, KEEP

    shares = []
    h, w = size
    r = int(DISTANCE)
    offsets = [(dx, dy) for dx in range(-r, r + 1) for dy in range(-r, r + 1) if dx * dx + dy * dy <= DISTANCE ** 2]
    for xy in teacher_run.frames_xy.values():
        mask = np.zeros((h, w), bool)
        pts = np.round(np.asarray(xy, np.float64).reshape(-1, 2)[:KEEP]).astype(np.int64)
        for dx, dy in offsets:
            x, y = pts[:, 0] + dx, pts[:, 1] + dy
            ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            mask[y[ok], x[ok]] = True
        shares.append(mask.mean())
    return float(np.mean(shares))


def run_figures(run, teacher_run, seed: int) -> dict:
    """FIGURES with their intervals and the teacher agreement of one student's run."""
    from gideon_deploy.eval.agreement import run_agreement

    summ, ag = run.summary(seed), run_agreement(run, teacher_run, seed)
    return {**{k: summ[k] for k in FIGURES}, "ci": {k: summ["ci"][k] for k in FIGURES},
            "teacher_agreement": ag["keypoints"], "teacher_agreement_ci": ag["keypoints_ci"]}


def reference_row(path: Path, dataset, teacher_run) -> dict:
    """The bundled Gideon through the same evaluation (not distilled here: a reference)."""
    return {"onnx": str(path), **run_figures(float_run(path, dataset), teacher_run, 0)}


def evaluate_students(rows: list[dict], dataset, teacher_run) -> tuple[dict, dict]:
    """Float figures and teacher agreement of every row (added to it); returns the pooled paired
    changes against the zoo Gideon and the found networks' curve (both need the runs)."""
    runs = {}
    for r in rows:
        runs[(r["student"], r["seed"])] = run = float_run(r["onnx"], dataset)
        r.update(run_figures(run, teacher_run, r["seed"]))
    pooled = {}
    for r in rows:
        base = runs.get(("zoo-gideon", r["seed"]))
        if r["student"] != "zoo-gideon" and base is not None:
            r["vs_zoo"] = pooled_change([runs[(r["student"], r["seed"])]], [base], r["seed"])
    for tag in sorted({r["student"] for r in rows} - {"zoo-gideon"}):
        seeds = sorted(s for (t, s) in runs if t == tag and ("zoo-gideon", s) in runs)
        if seeds:
            pooled[tag] = {"seeds": seeds, **pooled_change([runs[(tag, s)] for s in seeds],
                                                           [runs[("zoo-gideon", s)] for s in seeds], 0)}
    return pooled, curve(rows, runs)


def seed_means(rows: list[dict], keys) -> dict[str, tuple[float, int, dict[str, float]]]:
    """student -> (its compiled latency, its number of seeds, key -> mean over those seeds)."""
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["student"], []).append(r)
    return {t: (rs[0]["compile"]["latency_ms"], len(rs), {k: sum(r[k] for r in rs) / len(rs) for k in keys})
            for t, rs in by.items()}


def curve(rows: list[dict], runs: dict) -> dict:
    """The found networks' accuracy/latency curve: in the order of their compiled latency, the
    mean of each figure over the seeds, whether those means are monotone (non-decreasing), and
    each step (a network against the next cheaper one, pooled over their common seeds, the same
    pairs resampled together) as a change in % with its paired 95 % interval. That interval
    resamples the pairs, not the training seeds: beside it, each seed's own change (student
    against student of the same seed, from their figures) and how many of them are positive."""
    keys = FIGURES + ("teacher_agreement",)
    by = seed_means([r for r in rows if r["student"] != "zoo-gideon" and r["compile"].get("exit_code") == 0], keys)
    order = sorted(by, key=lambda t: (by[t][0], t))
    lat = {t: by[t][0] for t in order}
    means = {k: [by[t][2][k] for t in order] for k in keys}
    fig, steps = {(r["student"], r["seed"]): r for r in rows}, []
    for lo, hi in zip(order, order[1:]):
        seeds = sorted(s for (t, s) in runs if t == hi and (lo, s) in runs)
        if seeds:
            per_seed = {k: [100.0 * (fig[(hi, s)][k] / fig[(lo, s)][k] - 1.0) if fig[(lo, s)][k] else float("nan")
                            for s in seeds] for k in FIGURES}
            steps.append({"from": lo, "to": hi, "seeds": seeds, "per_seed": per_seed,
                          "seeds_up": {k: sum(x > 0 for x in v) for k, v in per_seed.items()},
                          **pooled_change([runs[(hi, s)] for s in seeds], [runs[(lo, s)] for s in seeds], 0)})
    return {"order": order, "latency_ms": [lat[t] for t in order], "means": means,
            "monotone": {k: all(a <= b for a, b in zip(v, v[1:])) for k, v in means.items()}, "steps": steps}


def print_curve(c: dict) -> None:
    print("\nThe curve, in the order of compiled latency (mean over seeds; monotone = non-decreasing):\n")
    print("| figure | " + " | ".join(f"{t} ({ms:.3f} ms)" for t, ms in zip(c["order"], c["latency_ms"]))
          + " | monotone |")
    print("|---|" + "---|" * (len(c["order"]) + 1))
    for k, v in c["means"].items():
        print(f"| {k} | " + " | ".join(f"{x:.4f}" for x in v) + f" | {'yes' if c['monotone'][k] else 'no'} |")
    print("\nEach step against the next cheaper network (pooled over the common seeds, paired 95 % interval\n"
          "over the pairs; then how many seeds' own change is positive):\n")
    print("| step | seeds | " + " | ".join(FIGURES) + " |")
    print("|---|---|" + "---|" * len(FIGURES))
    for st in c["steps"]:
        print(f"| {st['from']} -> {st['to']} | {','.join(map(str, st['seeds']))} | "
              + " | ".join(f"{_chg(st[k])}, {st['seeds_up'][k]}/{len(st['seeds'])} up" for k in FIGURES) + " |")


def _ci(ci) -> str:
    return "-" if not ci else f"[{ci[0]:.3f}, {ci[1]:.3f}]"


def _chg(c) -> str:
    return "-" if not c else f"{c[0]:+.1f} % [{c[1][0]:+.1f}, {c[1][1]:+.1f}]" if c[1] else f"{c[0]:+.1f} %"


def print_sweep(searches: list[dict], students: list[dict], pooled: dict) -> None:
    blocks = {f"{r['target_ms']:g}ms": r["blocks"] for r in searches}
    print("| student | seed | blocks | latency (ms) | peak (B) | weights (B) | val det | val desc | "
          "teacher agreement | Rep i / v | MMA@3 i / v | MS i / v |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for st in students:
        c = st["compile"]
        figs = " | ".join(f"{c[k]:,}" if c.get("exit_code") == 0 else "-"
                          for k in ("latency_ms", "peak_bytes", "weights_bytes"))
        print(f"| {st['student']} | {st['seed']} | {blocks.get(st['student'], 'zoo default')} | {figs} | "
              f"{st['val_det']:.4f} | {st['val_desc']:.4f} | {st['teacher_agreement']:.3f} "
              f"{_ci(st['teacher_agreement_ci'])} | {st['rep_i']:.3f} / {st['rep_v']:.3f} | "
              f"{st['mma3_i']:.3f} / {st['mma3_v']:.3f} | {st['ms_i']:.3f} / {st['ms_v']:.3f} |")
    print("\nChange against the zoo Gideon of the same seed (paired 95 % interval):\n")
    print("| student | seed | " + " | ".join(FIGURES) + " |")
    print("|---|---|" + "---|" * len(FIGURES))
    for st in students:
        if "vs_zoo" in st:
            print(f"| {st['student']} | {st['seed']} | " + " | ".join(_chg(st["vs_zoo"][k]) for k in FIGURES) + " |")
    for tag, p in pooled.items():
        print(f"| {tag} | {','.join(map(str, p['seeds']))} pooled | " + " | ".join(_chg(p[k]) for k in FIGURES) + " |")


CURVE = (("rep_i", "Rep (illumination)"), ("mma3_i", "MMA@3 (illumination)"), ("rep_v", "Rep (viewpoint)"),
         ("mma3_v", "MMA@3 (viewpoint)"), ("teacher_agreement", "teacher agreement"))


def curve_svg(result: dict) -> str:
    """The sweep's accuracy/latency charts stacked in one SVG (report/charts.py's step_chart)."""
    from gideon_deploy.report.charts import Point, step_chart

    by = seed_means(result["students"], [key for key, _ in CURVE])
    charts, h = [], 260
    red = " (red: zoo Gideon)" if "zoo-gideon" in by else ""
    sets = {tuple(sorted(r["seed"] for r in result["students"] if r["student"] == t)) for t in by}
    counts = sorted({len(x) for x in sets})
    if len(sets) == 1:
        (seeds,) = sets
        over = f"seed {seeds[0]}" if len(seeds) == 1 else f"mean over seeds {', '.join(map(str, seeds))}"
    elif counts == [1]:
        over = "one seed per network (not the same one)"
    elif len(counts) == 1:
        over = f"mean over {counts[0]} seeds per network (not the same seeds)"
    else:
        over = f"mean over {counts[0]}-{counts[-1]} seeds per network"
    for key, label in CURVE:
        pts = []
        for tag, (lat, n, means) in sorted(by.items()):
            mean = means[key]
            pts.append(Point(lat, mean, f"{tag}: {lat:.3f} ms, {label} {mean:.3f} (mean of {n} seeds)",
                             highlight=tag == "zoo-gideon"))
        chart = step_chart(pts, f"{label}, {over}, against predicted latency{red}",
                           "predicted latency on the STM32N6 (ms)", label, height=h,
                           markers=((9.0, "9.0 ms (paper)"),),
                           x_min=0.9 * min(p.x for p in pts))
        charts.append(chart.replace('<svg xmlns="http://www.w3.org/2000/svg" ',
                                    f'<svg y="{len(charts) * h}" ', 1))
    width = 1000
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{len(charts) * h}" '
            f'viewBox="0 0 {width} {len(charts) * h}">\n' + "".join(charts) + "</svg>\n")


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: end this worker when the sweep's process is gone (killed, not just
    interrupted), instead of training on as an orphan into the same checkpoint folders."""
    import os
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(2.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def pool_map(jobs: int, fn, calls: list[tuple]) -> list:
    """fn(*call) for every call, ``jobs`` at a time in fresh processes (results in call order)."""
    if jobs <= 1:
        return [fn(*c) for c in calls]
    import multiprocessing as mp
    import os
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=_exit_with_parent,
                             initargs=(os.getpid(),)) as ex:
        futures = [ex.submit(fn, *c) for c in calls]
        return [f.result() for f in futures]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=["cost", "search", "sweep", "figure"])
    ap.add_argument("--from", dest="from_json", type=Path, help="figure: a sweep's --json")
    ap.add_argument("--svg", type=Path, help="figure: the SVG to write")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latency-ms", type=float, default=9.0)
    ap.add_argument("--targets", default="7,8,9")
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--distill-steps", type=int, default=300)
    ap.add_argument("--seeds", help="sweep: distillation seeds, comma-separated (default: --seed)")
    ap.add_argument("--jobs", type=int, default=1, help="sweep: searches / distillations run at once")
    ap.add_argument("--augs", type=int, default=8, help="sweep: augmentations per photo (zoo distill --augs)")
    ap.add_argument("--kp-threshold", type=float, default=0.005,
                    help="sweep: teacher keypoint threshold (zoo distill; the bundled model's recipe: 0.2)")
    ap.add_argument("--balance", default="uncertainty", choices=["uncertainty", "sum"],
                    help="sweep: loss balance (zoo distill; the bundled model's recipe: sum)")
    ap.add_argument("--schedule", default="plateau", choices=["plateau", "cosine"],
                    help="sweep: learning-rate schedule (zoo distill --schedule)")
    ap.add_argument("--no-zoo", action="store_true",
                    help="sweep: do not distil the zoo Gideon beside the found networks (no change against it)")
    ap.add_argument("--warps", type=int, default=3, help="sweep: changed images per held-out photo")
    ap.add_argument("--no-distill", action="store_true", help="sweep: the searches only")
    ap.add_argument("--finished-only", action="store_true",
                    help="sweep: train nothing more; evaluate the students of --seeds whose distillation "
                         "finished in --work (a sweep stopped before its last students)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/gideon-dnas"))
    ap.add_argument("--json", type=Path, help="also write the result as JSON")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    if args.part == "figure":
        if not args.from_json or not args.svg:
            ap.error("figure needs --from SWEEP.json and --svg OUT.svg")
        args.svg.write_text(curve_svg(json.loads(args.from_json.read_text())))
        return
    import torch

    torch.set_num_threads(1)
    if args.part == "cost":
        result = part_cost(args)
    elif args.part == "search":
        result = run_search(args, args.latency_ms, f"{args.latency_ms:g}ms")
    else:
        from gideon_deploy.eval.evaluate import load_dataset

        sys.path.insert(0, str(Path(__file__).parent))
        from eval_large import photo_sources

        from gideon_deploy.eval.runners import OrtModel
        from gideon_deploy.target import load_target
        from gideon_deploy.zoo.search.costtable import build_table
        from gideon_deploy.zoo.search.space import Space

        build_table(Space(), load_target("stm32n6"), cache=args.work / "cost")   # once, before the jobs
        targets = [float(t) for t in args.targets.split(",")]
        searches = pool_map(args.jobs, run_search, [(args, t, f"{t:g}ms") for t in targets])
        if args.no_distill:
            if args.json:
                args.json.write_text(json.dumps({"searches": searches}, indent=1, sort_keys=True, default=str))
            return
        seeds = [int(x) for x in (args.seeds or str(args.seed)).split(",")]
        calls = [] if args.no_zoo else [(args, "zoo-gideon", None, sd) for sd in seeds]
        calls += [(args, f"{r['target_ms']:g}ms", Path(r["arch_json"]), sd) for r in searches for sd in seeds]
        if args.finished_only:
            calls = [c for c in calls if distilled(args, c[1], c[3])]
            if not calls:
                raise SystemExit(f"--finished-only: no finished student of seeds {seeds} in {args.work}")
        students = pool_map(args.jobs, distill_one, calls)
        dataset = load_dataset(synthetic=photo_sources(held_out=True), warps=args.warps)
        teacher_run = float_run(TEACHER, dataset)
        pooled, cur = evaluate_students(students, dataset, teacher_run)
        t = teacher_run.summary(0)
        bundled = reference_row(BUNDLED, dataset, teacher_run)
        chance = chance_agreement(teacher_run, OrtModel(TEACHER).size)
        result = {"bundled_gideon": bundled, "teacher_agreement_chance": chance, "searches": searches,
                  "students": students, "pooled_vs_zoo": pooled, "curve": cur,
                  "recipe": {"augs": args.augs, "kp_threshold": args.kp_threshold, "balance": args.balance,
                             "schedule": args.schedule},
                  "teacher": {k: t[k] for k in FIGURES}, "distill_steps": args.distill_steps,
                  "search_steps": args.steps, "warps": args.warps}
        print_sweep(searches, students, pooled)
        print_curve(cur)
        print("\nteacher: " + ", ".join(f"{k} {t[k]:.3f}" for k in FIGURES))
        print("bundled Gideon (reference): teacher agreement "
              f"{bundled['teacher_agreement']:.3f} {_ci(bundled['teacher_agreement_ci'])}, "
              + ", ".join(f"{k} {bundled[k]:.3f}" for k in FIGURES))
        print(f"teacher agreement of uniformly random points: {chance:.3f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, sort_keys=True, default=str))


if __name__ == "__main__":
    main()
