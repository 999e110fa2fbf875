"""Instructions per layer and per model on QEMU's Cortex-M55 (mps3-an547), both kernel back ends.

    python benchmarks/m55_instructions.py [--out DIR] [--opt O2 O3] [--kernels portable cmsis-nn]
        [--cmsis-nn DIR] [--write docs/firmware.md] [MODEL ...]

Method. Each model is compiled with `gideon-deploy compile` (default calibration, --tile auto)
for each back end, then built as a release firmware (no guard words) with -DGD_PROFILE and
benchmarks/m55/bench_main.c, at each optimisation level (ours and CMSIS-NN's sources alike),
and run once on `qemu-system-arm -machine mps3-an547 -icount shift=0`. With icount, virtual time
advances 1 ns per executed instruction, so the SysTick (processor clock) counts instructions:
the firmware measures the instructions per tick with a loop of known length (2 instructions
per iteration; 31.25 expected for a 32 MHz clock), reads the 64-bit tick count (24-bit
counter + wraps counted in the SysTick exception) after every step of gd_model_run, and
subtracts the cost of an empty bracket (two marks back to back). Counts are instructions,
not cycles. Per conv layer the same call (CMSIS-NN's, or our kernel's where the cmsis-nn back end
keeps ours: the one-channel stem; same shapes, weights, multipliers and scratch, from the real
binding) is also timed alone in a separate firmware ("direct"): the ratio is the overhead of our
generated code around it, and a tiled segment's layers get a figure of their own. With the
keypoint post-processing in the model, bench_main.c also runs it once after gd_model_run
(post.bin): its instructions are reported beside the network's.

Without MODEL: the zoo's Gideon (affine). Prints a markdown table; --write replaces the part
of the given file between the markers <!-- m55-instructions --> and <!-- /m55-instructions -->.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gideon_deploy import pipeline, zoo  # noqa: E402
from gideon_deploy.codegen import build as B  # noqa: E402
from gideon_deploy.codegen.backend import select_backend  # noqa: E402
from gideon_deploy.codegen.spec import load_spec  # noqa: E402
from gideon_deploy.codegen.toolchain import ARM_CPU_FLAGS, WARN_FLAGS, find_tool, run_tool  # noqa: E402
from gideon_deploy.macs import op_macs  # noqa: E402
from gideon_deploy.paths import templates_dir  # noqa: E402
from gideon_deploy.target import load_target  # noqa: E402
from tests.codegen.callfirmware import Program, declare_calls, whole_text  # noqa: E402

SHARED = ROOT.parent / "shared"
BENCH = ROOT / "benchmarks" / "m55"
KERNELS = templates_dir() / "kernels"   # our kernels unprefixed, for the direct firmware
MARK_BEGIN, MARK_END = "<!-- m55-instructions -->", "<!-- /m55-instructions -->"
SITE = re.compile(r"^    /\* (?:op (.+?) \((\w+)\): (\d+) MACs|segment (\S+): (\d+) ops in (\d+) row bands \((\d+) MACs)", re.M)


def arm_flags(opt: str) -> list[str]:
    return [*WARN_FLAGS, *ARM_CPU_FLAGS, opt, "-ffunction-sections", "-fdata-sections"]


def library_flags(opt: str) -> list[str]:
    return ["-std=c99", *ARM_CPU_FLAGS, opt, "-ffunction-sections", "-fdata-sections"]


def run_counted(elf: Path, work: Path) -> bytes:
    cmd = [find_tool("qemu-system-arm"), "-machine", "mps3-an547", "-icount", "shift=0", "-nographic", "-monitor",
           "none", "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]
    proc = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=7200)
    if proc.returncode != 0:
        sys.exit(f"{elf.name} failed on QEMU ({proc.returncode}): {proc.stdout}{proc.stderr}")
    return (work / "marks.bin").read_bytes()


def model_firmware(build: Path, work: Path, opt: str) -> Path:
    fw = B.qemu_dir(build)
    includes, objects = B.library_objects(build, work / "model.elf", arm=True, flags=library_flags(opt))
    sources = [fw / "startup.c", fw / "semihost.c", BENCH / "bench_main.c", *B.c_sources(build)]
    elf = work / "model.elf"
    run_tool([find_tool("arm-none-eabi-gcc"), *arm_flags(opt), "-DGD_PROFILE", "-DGD_USE_SECTIONS",
              *B.include_flags(build), f"-I{fw}", *includes, "-nostdlib", "-nostartfiles", f"-L{build / 'c'}", "-T",
              str(fw / "mps3_an547.ld"), *B.qemu_extra_scripts(fw), "-Wl,--gc-sections", *map(str, sources), *objects, "-o", str(elf),
              "-lm", "-lc", "-lgcc"], what="benchmark firmware")
    return elf


def parse_marks(data: bytes) -> tuple[float, float, list[float]]:
    """(instructions per tick, empty-bracket instructions, instructions of every step)."""
    words = np.frombuffer(data, dtype="<u8")
    per_tick = 2.0 * float(words[3]) / float(words[1] - words[0])
    bracket = float(words[2]) * per_tick
    marks = words[4:].astype(np.float64)
    return per_tick, bracket, [float(d) * per_tick - bracket for d in np.diff(marks)]


def parse_post(path: Path, per_tick: float, bracket: float) -> dict | None:
    """The keypoint post-processing of one frame (bench_main.c post.bin), when the model has it."""
    if not path.exists():
        return None
    w = np.frombuffer(path.read_bytes(), dtype="<u8").astype(np.float64)
    return {"detect": (w[1] - w[0]) * per_tick - bracket, "describe": (w[2] - w[1]) * per_tick - bracket,
            "keypoints": int(w[3])}


def sites_of(build: Path) -> list[dict]:
    sites = []
    name = json.loads((build / "gd_build.json").read_text())["c"]["name"]
    for m in SITE.finditer((build / "c" / f"{name}.c").read_text()):
        if m.group(1):
            sites.append({"name": m.group(1), "kind": m.group(2), "macs": int(m.group(3))})
        else:
            sites.append({"name": m.group(4), "kind": f"segment of {m.group(5)} ops, {m.group(6)} bands",
                          "macs": int(m.group(7))})
    return sites


DIRECT_MAIN = r"""
void systick_handler(void) { wraps++; }
static uint64_t now(void)
{
    uint32_t w, v;
    do { w = wraps; v = SYST_CVR; } while (w != wraps);
    return ((uint64_t)w << 24) + (uint64_t)(0xFFFFFFu - v);
}
"""


def direct_firmware(build: Path, work: Path, opt: str, cmsis_nn: str) -> tuple[Path, list[str]]:
    """Every conv layer's call alone (CMSIS-NN's, or our kernel's where the back end keeps ours), bracketed by
    counter reads."""
    qgraph, params = load_spec(build)
    backend = select_backend("cmsis-nn", load_target("stm32n6"), cmsis_nn, env={})
    prog, names, body = Program(), [], []
    for i, op in enumerate(qgraph.ops):
        calls = backend.bind(qgraph, op, params[op.name], f"d{i}")
        if len(calls) != 1 or op.kind not in ("Conv", "Affine", "Gemm"):
            continue   # every conv layer: CMSIS-NN's call, or ours where the back end keeps ours (the stem)
        c = calls[0]
        declare_calls(prog, calls)
        src, dst = qgraph.tensor(c.reads[0]), qgraph.tensor(c.writes[0])
        prog.decls += [f"static int8_t d{i}_in[{src.size}] __attribute__((aligned(16)));",
                       f"static int8_t d{i}_out[{dst.size}] __attribute__((aligned(16)));"]
        ins = [f"d{i}_in" if n == c.reads[0] else "NULL" for n in op.inputs]
        text = whole_text(qgraph, c, ins, [f"d{i}_out"], {f"{op.name}@scratch": type("S", (), {"cid": "gd_scratch"})})
        k = len(names)
        body.append(f"    t[{2 * k}] = now(); {text} t[{2 * k + 1}] = now();")
        names.append(op.name)
    lines = ["#include <stdint.h>", "#include <stddef.h>", '#include "arm_nnfunctions.h"', '#include "semihost.h"',
             '#include "gd_kernels.h"',
             "#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)", "#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)",
             "#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)",
             "#define GD_CHECK_CMSIS(call) do { if ((call) != ARM_CMSIS_NN_SUCCESS) { return 4; } } while (0)",
             "#define GD_CHECK_SCRATCH(ok) ((void)0)", "static volatile uint32_t wraps;", DIRECT_MAIN,
             f"static int8_t gd_scratch[{prog.scratch}] __attribute__((aligned(16)));", *prog.decls,
             f"static uint64_t t[{2 * max(1, len(names)) + 2}];", "int main(void)", "{", "    int h;",
             "    SYST_RVR = 0xFFFFFFu; SYST_CVR = 0u; SYST_CSR = 7u;", "    (void)gd_scratch;",
             f"    t[{2 * len(names)}] = now(); t[{2 * len(names) + 1}] = now();", *body,
             '    h = sh_open("marks.bin", 1);',
             "    if (h < 0 || sh_write(h, t, sizeof(t)) != 0) { return 2; }", "    sh_close(h);", "    return 0;", "}"]
    (work / "direct.c").write_text("\n".join(lines) + "\n")
    lib = backend.library
    includes = [f"-I{d}" for d in lib.include_dirs(True)]
    objects = []
    for f in lib.sources(sorted(prog.functions)):
        obj = work / f"direct_{Path(f).stem}.o"
        run_tool([find_tool("arm-none-eabi-gcc"), *library_flags(opt), *includes, "-c", str(lib.root / f), "-o", str(obj)])
        objects.append(str(obj))
    fw = B.qemu_dir(build)
    elf = work / "direct.elf"
    run_tool([find_tool("arm-none-eabi-gcc"), *ARM_CPU_FLAGS, opt, "-std=c99", "-ffunction-sections", "-fdata-sections",
              *includes, f"-I{fw}", f"-I{KERNELS}", "-nostdlib", "-nostartfiles", "-T",
              str(fw / "mps3_an547.ld"), "-Wl,--gc-sections", str(fw / "startup.c"), str(fw / "semihost.c"),
              str(work / "direct.c"), *map(str, sorted(KERNELS.glob("*.c"))), *objects, "-o", str(elf),
              "-lm", "-lc", "-lgcc"], what="direct conv firmware")
    return elf, names


def direct_counts(data: bytes, per_tick: float, names: list[str]) -> dict[str, float]:
    t = np.frombuffer(data, dtype="<u8").astype(np.float64)
    bracket = (t[2 * len(names) + 1] - t[2 * len(names)]) * per_tick
    return {n: (t[2 * k + 1] - t[2 * k]) * per_tick - bracket for k, n in enumerate(names)}


def export_model(name: str, out: Path) -> Path:
    if name in ("gideon", "gideon-batchnorm", "superpoint"):
        path = out / f"{name}.onnx"
        opts = {"gideon": {"norm": "affine"}, "gideon-batchnorm": {"norm": "batchnorm"}}.get(name, {})
        zoo.export(name.split("-")[0], path, **opts)
        return path
    return Path(name)


def measure(model: str, kernels: str, opts: list[str], out: Path, cmsis_nn: str) -> dict:
    path = export_model(model, out)
    build = out / f"build_{Path(model).stem}_{kernels}"
    summary = pipeline.compile_model(path, build, kernels=kernels, cmsis_nn=cmsis_nn if kernels == "cmsis-nn" else None,
                                     log=lambda s: None)
    qgraph, _ = load_spec(build)
    macs = sum(op_macs(qgraph, op) for op in qgraph.ops)
    result = {"model": Path(model).stem, "kernels": kernels, "macs": macs, "tiled": summary["tiled"], "runs": {},
              "layer_macs": {op.name: op_macs(qgraph, op) for op in qgraph.ops}}
    for opt in opts:
        work = Path(tempfile.mkdtemp(prefix="m55-", dir=out))
        per_tick, bracket, steps = parse_marks(run_counted(model_firmware(build, work, opt), work))
        post = parse_post(work / "post.bin", per_tick, bracket)
        sites = sites_of(build)
        ops = {op.name: op for op in qgraph.ops}
        for site in sites:   # MACs as macs.py counts them (conv and FC), and the output elements
            if site["name"] in ops:
                op = ops[site["name"]]
                site.update(macs=op_macs(qgraph, op), elements=int(qgraph.tensor(op.outputs[0]).size))
        if len(sites) != len(steps):
            sys.exit(f"{build}: {len(sites)} call sites but {len(steps)} measured steps")
        run = {"instructions_per_tick": per_tick, "bracket": bracket, "total": sum(steps),
               "steps": [dict(s, instructions=n) for s, n in zip(sites, steps)], "post": post}
        if kernels == "cmsis-nn":
            elf, names = direct_firmware(build, work, opt, cmsis_nn)
            run["direct"] = direct_counts(run_counted(elf, work), per_tick, names)
        result["runs"][opt] = run
        print(f"{result['model']} {kernels} {opt}: {run['total'] / 1e6:.1f} M instructions, "
              f"{run['total'] / macs:.3f} per MAC ({per_tick:.3f} instructions per tick)", flush=True)
        if post:
            print(f"  post-processing: {post['detect'] + post['describe']:,.0f} instructions "
                  f"({post['keypoints']} keypoints), {100 * (post['detect'] + post['describe']) / run['total']:.2f} % "
                  "of the network", flush=True)
    return result


def table(results: list[dict]) -> str:
    lines = ["| model | kernels | opt | instructions | per MAC | model MACs |", "|---|---|---|---|---|---|"]
    for r in results:
        for opt, run in r["runs"].items():
            lines.append(f"| {r['model']} | {r['kernels']} | {opt} | {run['total'] / 1e6:,.1f} M | "
                         f"{run['total'] / r['macs']:.3f} | {r['macs'] / 1e6:,.1f} M |")
    posts = [(r, opt, run["post"]) for r in results for opt, run in r["runs"].items() if run.get("post")]
    if posts:
        lines += ["", "Keypoint post-processing of one frame after `gd_model_run` (bench_main.c: threshold, NMS and "
                  "top-K, then the descriptors; random int8 input):", "",
                  "| model | kernels | opt | keypoints | detect | describe | total | share of the network |",
                  "|---|---|---|---|---|---|---|---|"]
        for r, opt, p in posts:
            total = p["detect"] + p["describe"]
            lines.append(f"| {r['model']} | {r['kernels']} | {opt} | {p['keypoints']} | {p['detect']:,.0f} | "
                         f"{p['describe']:,.0f} | {total:,.0f} | {100 * total / r['runs'][opt]['total']:.2f} % |")
    lines += ["", "Per step: instructions, per MAC for the layers with MACs, else per output element; "
              "`direct` = the same call (CMSIS-NN's, or ours where the back end keeps ours) alone in a firmware "
              "of its own, `ratio` = step / direct:", ""]
    for r in results:
        for opt, run in r["runs"].items():
            lines += [f"**{r['model']}, {r['kernels']}, {opt}**", "",
                      "| step | kind | MACs | instructions | per MAC | per output element | direct call | ratio |",
                      "|---|---|---|---|---|---|---|---|"]
            direct = run.get("direct", {})
            for s in run["steps"]:
                per = f"{s['instructions'] / s['macs']:.3f}" if s["macs"] else "-"
                per_element = f"{s['instructions'] / s['elements']:.2f}" if not s["macs"] and s.get("elements") else "-"
                d = direct.get(s["name"])
                d_text = "-" if d is None else f"{d:,.0f}"
                ratio = "-" if d is None or d <= 0 else f"{s['instructions'] / d:.3f}"
                lines.append(f"| {s['name']} | {s['kind']} | {s['macs']:,} | {s['instructions']:,.0f} | {per} | "
                             f"{per_element} | {d_text} | {ratio} |")
            inside = [(n, d) for n, d in direct.items() if n not in {st["name"] for st in run["steps"]}]
            if inside:
                lines += ["", "Layers inside tiled segments, each call alone (whole tensor): " + "; ".join(
                    f"{n} {d:,.0f}" + (f" ({d / r['layer_macs'][n]:.3f} per MAC)" if r["layer_macs"].get(n) else "")
                    for n, d in inside)]
            lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("models", nargs="*", default=["gideon"])
    ap.add_argument("--out", default="/tmp/gideon_m55")
    ap.add_argument("--opt", nargs="+", default=["O2", "O3"], help="optimisation levels, e.g. O2 O3")
    ap.add_argument("--kernels", nargs="+", default=["portable", "cmsis-nn"])
    ap.add_argument("--cmsis-nn", default=str(SHARED / "third_party" / "CMSIS-NN"))
    ap.add_argument("--write", default=None)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    opts = [f"-{o.lstrip('-')}" for o in args.opt]
    results = [measure(m, k, opts, out, args.cmsis_nn) for m in args.models for k in args.kernels]
    (out / "m55_instructions.json").write_text(json.dumps(results, indent=2, sort_keys=True) + "\n")
    text = table(results)
    print(text)
    if args.write:
        doc = Path(args.write).read_text()
        head, rest = doc.split(MARK_BEGIN, 1)
        _, tail = rest.split(MARK_END, 1)
        Path(args.write).write_text(f"{head}{MARK_BEGIN}\n{text}\n{MARK_END}{tail}")


if __name__ == "__main__":
    main()
