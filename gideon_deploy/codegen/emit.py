"""generate(): the quantized graph, its integer params and the plan -> a C source tree.

Every number is computed here; the jinja templates (templates/codegen/, StrictUndefined)
only format. The call sequence follows ``plan.steps``: a plain step is one op on whole
tensors, a tiled segment runs band by band (schedule.py) on sliding line buffers.
The back end (backend.py) binds each op to its kernel calls; its kernels are copied
verbatim from templates/kernels/.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .. import __version__
from ..errors import InternalError, UnsupportedModelError
from ..intparams import scale_of, zp_of
from ..ir import Graph
from ..layout import LAYOUT_NAME, storage_shape
from ..paths import templates_dir
from .backend import PORTABLE, Backend
from .calltext import scratch_buffer, whole_call
from .ctext import Call, ConstArray, Struct, c_ident, c_string
from .files import copy_tree, environment, firmware_dir
from .postprocess import DEFAULT_THRESHOLD, keypoint_config
from .dropin import (ARENA_ALIGN, C_DIR, GUARD_BYTES, DropIn, copy_kernels, external_layout, harness_alias,
                     write_build_files)
from .schedule import band_schedule
from .slots import TensorSlot, arena_sizes, array_alignment, array_pools, tensor_slots

# template -> the file it writes in BUILD/c ({name}: the model's C name, --name)
TEMPLATES = {"gd_model.h": "{name}.h", "gd_model.c": "{name}.c", "gd_memory_map.h": "{name}_memory_map.h",
             "gd_weights.h": "{name}_weights.h", "gd_weights.c": "{name}_weights.c", "gd_section.h": "gd_section.h"}


@dataclass
class Generated:
    """What generate() wrote: the directory, its files, arena sizes per pool, call count."""

    out_dir: Path
    files: list[str]
    arenas: dict[str, int]
    weights_bytes: int
    calls: int
    manifest: dict[str, Any] = field(default_factory=dict)


def generate(qgraph: Graph, params: Mapping[str, Any], plan: Any, target: Any, out_dir: str | Path,
             cost: Mapping[str, float] | None = None, threshold: float | str = DEFAULT_THRESHOLD,
             backend: Backend = PORTABLE, dropin: DropIn | None = None, share_io: bool = False) -> Generated:
    """Write the C sources of ``qgraph`` to ``out_dir``/c (created), the harness beside it.

    ``cost``: op name -> estimated seconds (call-site comments); ``threshold``: the keypoint
    score threshold of the C post-processing, a float or "adaptive"; ``dropin``: the C name,
    arena mode and weight placement (dropin.py); ``share_io``: the plan lets intermediates
    reuse the input/output bytes (said in the header).
    """
    d = dropin or DropIn()
    out = Path(out_dir)
    cdir = out / C_DIR
    cdir.mkdir(parents=True, exist_ok=True)
    check_int8(qgraph)
    slots = tensor_slots(qgraph, plan)
    arenas = arena_sizes(plan, slots)
    calls = {op.name: backend.bind(qgraph, op, params[op.name], f"{d.name}_op{i}")
             for i, op in enumerate(qgraph.ops)}
    check_scratch(calls, slots, plan)
    kernels = backend.manifest([c for name in plan.order for c in calls[name]])
    sites, layers = call_sites(qgraph, plan, calls, slots, cost or {})
    arrays = [a for name in plan.order for c in calls[name] for a in c.arrays]
    structs = used_structs([s for name in plan.order for c in calls[name] for s in c.structs], sites)
    tables = [t for name in plan.order for c in calls[name] for t in c.pointer_tables]
    pools_of = array_pools(qgraph, plan, calls, target, arenas)
    ctx = context(qgraph, plan, target, slots, arenas, sites, arrays, structs, tables, layers, pools_of)
    ctx["kp"] = keypoint_config(qgraph, threshold)
    ctx["kernels"] = kernels
    ctx.update(dropin_context(d, arenas, share_io))
    for a in ctx["arenas"]:
        a["start"], a["start_debug"] = ctx["arena_starts"][a["pool"]], ctx["arena_starts_debug"][a["pool"]]
    env = environment()
    files, rendered = [], {}
    for template, pattern in TEMPLATES.items():
        name = pattern.format(name=d.name)
        rendered[name] = env.get_template(template + ".j2").render(**ctx)
        (cdir / name).write_text(rendered[name])
        files.append(f"{C_DIR}/{name}")
    files += copy_kernels(templates_dir() / "kernels", cdir, d, rendered[f"{d.name}.c"])
    files += copy_tree(templates_dir() / "harness", out / "harness", "harness")
    (out / "harness" / "gd_model.h").write_text(harness_alias(d, rendered[f"{d.name}.h"], next(iter(arenas), "")))
    files.append("harness/gd_model.h")
    files += copy_tree(firmware_dir() / "qemu-mps3-an547", out / "firmware" / "qemu-mps3-an547",
                       "firmware/qemu-mps3-an547", skip=("hello.c",))
    manifest = build_manifest(qgraph, plan, target, slots, arenas, layers, ctx["weights_bytes"])
    c_sources = sorted(f.split("/", 1)[1] for f in files if f.startswith(C_DIR + "/") and f.endswith(".c"))
    files += write_build_files(cdir, d, ctx["model_name"], __version__, c_sources, kernels)
    manifest["c"] = {"dir": C_DIR, "name": d.name, "arena": d.arena, "weights_in_sram": d.weights_in_sram,
                     "share_io": share_io, "sources": c_sources}
    if d.arena == "external":
        manifest["c"]["arena_bytes"] = ctx["external_bytes"]
    manifest["keypoints"] = ctx["kp"]
    manifest["weight_pools"] = sorted(set(pools_of.values()))
    manifest["kernels"] = kernels
    (out / "gd_build.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    files.append("gd_build.json")
    return Generated(out, files, arenas, ctx["weights_bytes"], sum(len(s["lines"]) for s in sites), manifest)


def dropin_context(d: DropIn, arenas: Mapping[str, int], share_io: bool) -> dict:
    """The template values of the drop-in options: names, the external arena's layout."""
    starts, total = external_layout(dict(arenas), 0)
    starts_debug, total_debug = external_layout(dict(arenas), GUARD_BYTES)
    return {"name": d.name, "NAME": d.upper, "external": d.arena == "external", "share_io": share_io,
            "weights_in_sram": d.weights_in_sram, "wconst": "" if d.weights_in_sram else "const ",
            "arena_align": ARENA_ALIGN, "guard": GUARD_BYTES, "external_bytes": total,
            "external_bytes_debug": total_debug, "arena_starts": starts, "arena_starts_debug": starts_debug}


def check_scratch(calls: Mapping[str, list[Call]], slots: Mapping[str, TensorSlot], plan: Any) -> None:
    """Every call that needs scratch finds its step's ``<step>@scratch``, large enough."""
    step_of = {o: s.name for s in plan.steps for o in s.ops}
    for name, op_calls in calls.items():
        need = max((c.scratch for c in op_calls), default=0)
        have = slots.get(scratch_buffer(step_of.get(name, name)))
        if need and (have is None or have.size < need):
            raise InternalError(f"op {name!r} needs {need} B of kernel scratch but the plan has "
                                f"{have.size if have else 0} B: plan with the back end's scratch_map")


def check_int8(g: Graph) -> None:
    for t in g.activations():
        if t.quant is None or t.quant.dtype != "int8":
            raise UnsupportedModelError(f"tensor {t.name!r} is {t.quant.dtype if t.quant else 'not quantized'}: "
                                        "the C kernels take int8 activations (quantize with int8 activations)")


def call_sites(g: Graph, plan: Any, calls: Mapping[str, list[Call]], slots: Mapping[str, TensorSlot],
               cost: Mapping[str, float]) -> tuple[list[dict], list[dict]]:
    """The body of gd_model_run: one site per plan step, and the list of dumpable layers."""
    segments = {s.name: s for s in plan.segments}
    by_ops = {tuple(s.ops): s for s in plan.segments}
    sites, layers = [], []
    for step in plan.steps:
        seg = segments.get(step.name) or by_ops.get(tuple(step.ops))
        if seg is not None:
            lines = band_schedule(g, seg, calls, slots)
            outs = list(seg.outputs)
            comment = (f"segment {seg.name}: {len(seg.ops)} ops in {seg.bands} row bands "
                       f"({seg.macs} MACs{time_text(cost, seg.ops)}); ops {', '.join(seg.ops)}")
        else:
            lines, outs = [], []
            for name in step.ops:
                for c in calls[name]:
                    lines.extend(whole_call(g, c, slots))
                outs.extend(g.op(name).outputs)
            op = g.op(step.ops[0])
            comment = (f"op {op.name} ({op.kind}): {sum(c.macs for n in step.ops for c in calls[n])} MACs"
                       f"{time_text(cost, step.ops)}")
        dumps = []
        for t in outs:
            layers.append({"layer": len(layers), "name": t})
            dumps.append({"layer": len(layers) - 1, "name": c_string(t), "cid": slots[t].cid,
                          "count": g.tensor(t).size})
        sites.append({"comment": c_string(comment), "lines": lines, "dumps": dumps})
    return sites, layers


def used_structs(structs: list[Struct], sites: list[dict]) -> list[Struct]:
    """The structs some call site references, directly or through another used struct."""
    words = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", " ".join(l for s in sites for l in s["lines"])))
    keep = []
    for st in reversed(structs):  # a struct is listed after the structs it points to
        if st.name in words:
            keep.append(st)
            values = [v for element in (st.fields if st.count else [st.fields]) for _, v in element]
            words.update(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", " ".join(values)))
    return keep[::-1]


def time_text(cost: Mapping[str, float], ops) -> str:
    known = [cost[o] for o in ops if o in cost]
    return f", est. {sum(known) * 1e6:.1f} us" if known else ""


def array_lines(values: np.ndarray, per_line: int = 24) -> list[str]:
    text = [str(int(v)) for v in values.tolist()]
    return [", ".join(text[i:i + per_line]) + "," for i in range(0, len(text), per_line)] or ["0,"]


def tensor_info(g: Graph, name: str, slots: Mapping[str, TensorSlot]) -> dict:
    t = g.tensor(name)
    stored = storage_shape(t.shape)
    layout = LAYOUT_NAME if len(t.shape) == 4 else "row-major"
    return {"name": c_string(name), "cid": slots[name].cid, "dtype": t.dtype, "size": t.size,
            "shape_text": "x".join(str(d) for d in t.shape), "shape_list": ", ".join(str(d) for d in t.shape),
            "layout": layout, "stored_text": "x".join(str(d) for d in stored),
            "scale": repr(scale_of(t.quant)), "zero_point": zp_of(t.quant)}


def context(g, plan, target, slots, arenas, sites, arrays: list[ConstArray], structs: list[Struct],
            tables, layers, pools_of) -> dict:
    arena_list = [{"pool": p, "ident": c_ident(p).lower(), "macro": c_ident(p).upper(), "size": s}
                  for p, s in arenas.items()]
    array_list = [{"name": a.name, "ctype": a.ctype, "count": max(1, a.values.size), "pool": pools_of[a.name],
                   "align": array_alignment(target, pools_of[a.name]),
                   "comment": a.comment or f"{a.name}: {a.values.size} x {a.ctype}",
                   "lines": array_lines(a.values)} for a in arrays]
    pools = [{"macro": c_ident(n).upper(), "base": f"0x{p.base:08X}u", "size": f"{p.size}u"}
             for n, p in sorted(target.pools.items())]
    struct_list = [{"ctype": s.ctype, "name": s.name, "count": s.count, "fields": s.fields} for s in structs]
    return {
        "model_name": c_string(g.name), "version": __version__, "target_name": target.name,
        "tiled": bool(plan.segments), "inputs": [tensor_info(g, n, slots) for n in g.inputs],
        "outputs": [tensor_info(g, n, slots) for n in g.outputs], "num_layers": max(1, len(layers)),
        "arenas": arena_list, "pools": pools, "tensors": list(slots.values()),
        "weights_bytes": sum(a.nbytes for a in arrays), "arrays": array_list, "structs": struct_list,
        "pointer_tables": tables, "sites": sites,
    }


def build_manifest(g, plan, target, slots, arenas, layers, weights_bytes) -> dict:
    """gd_build.json: what verify and the firmware builds need to know about this build."""
    def io(name):
        t = g.tensor(name)
        return {"name": name, "shape": list(t.shape), "dtype": t.dtype, "scale": scale_of(t.quant),
                "zero_point": zp_of(t.quant), "layout": LAYOUT_NAME if len(t.shape) == 4 else "row-major",
                "stored_shape": list(storage_shape(t.shape))}
    return {"model": g.name, "target": target.name, "inputs": [io(n) for n in g.inputs],
            "outputs": [io(n) for n in g.outputs], "arenas": dict(arenas),
            "plan_activation_bytes": {p: int(u.activations_bytes) for p, u in sorted(plan.pools.items())},
            "weights_bytes": int(weights_bytes), "layers": layers,
            "tiled": bool(plan.segments)}
