"""The drop-in part of a BUILD: ``BUILD/c/`` holds only what goes into firmware.

- The model's C files are named after the model (``--name NAME``, default: the model file's
  stem made a C identifier): ``NAME.h`` (the API: ``NAME_init``, ``NAME_run``,
  ``NAME_input(i)``, ``NAME_output(i)``, ``NAME_*`` macros), ``NAME.c``, ``NAME_weights.c/.h``,
  ``NAME_memory_map.h``.
- Our kernels are copied from templates/kernels/ (only the files the model's calls reach) with
  one line put in front of each: ``#include "gd_prefix.h"``, a generated header of
  ``#define gd_conv_s8 NAME_gd_conv_s8`` lines for every kernel function the sources define.
  So two models link into one firmware, each with its own copy of the kernels under its own
  names, and the kernel sources themselves are never rewritten: a kernel added to
  templates/kernels/ is found by the same scan (``kernel_functions``).
- ``CMakeLists.txt`` (a static library ``NAME``) and ``NAME.mk`` (``NAME_SRCS``, ``NAME_INCS``
  for make). CMSIS-NN stays the user's: both refer to it through ``CMSIS_NN_PATH``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import BadInputError

C_DIR = "c"
PREFIX_HEADER = "gd_prefix.h"
PREFIX_LINE = f'#include "{PREFIX_HEADER}" /* gideon-deploy: this model\'s names of the kernel symbols */\n'
ARENA_MODES = ("static", "external")
ARENA_ALIGN = 16
GUARD_BYTES = 64   # debug builds: guard bytes before and after every arena (NAME.c's GD_GUARD_BYTES)

C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern float for goto
if inline int long register restrict return short signed sizeof static struct switch typedef union unsigned
void volatile while _Bool _Complex _Imaginary""".split())


@dataclass(frozen=True)
class DropIn:
    """How the C of a build is named and linked (compile's --name, --arena, --weights-in-sram)."""

    name: str = "model"
    arena: str = "static"
    weights_in_sram: bool = False

    @property
    def upper(self) -> str:
        return self.name.upper()


def check_name(name: str) -> str:
    """``name`` when it is a C identifier that can prefix the model's symbols, else BadInputError."""
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name or "") or name in C_KEYWORDS:
        raise BadInputError(f"--name {name!r}: not a C identifier (a letter, then letters, digits or _; "
                            "not a C keyword): it prefixes every symbol of the generated C")
    if name.lower().startswith("gd_") or name.lower() == "gd":
        raise BadInputError(f"--name {name!r}: the gd_ prefix is the kernels' own; choose another name")
    return name


def name_from_model(model: str | Path) -> str:
    """The default --name: the model file's stem as a C identifier (alike-t.onnx -> alike_t)."""
    stem = Path(str(model)).name.split(".")[0]
    name = re.sub(r"[^A-Za-z0-9_]", "_", stem).strip("_") or "model"
    if not name[0].isalpha():
        name = "m_" + name
    if name in C_KEYWORDS or name.lower().startswith("gd_") or name.lower() == "gd":
        name = "model_" + name
    return check_name(name)


def check_arena(arena: str) -> str:
    if arena not in ARENA_MODES:
        raise BadInputError(f"--arena {arena!r}: choose one of {list(ARENA_MODES)}")
    return arena


# an external function or object: starts in column 0, not static/typedef/extern, the gd_ name followed
# by "(" (a function), "[" or "=" (a table)
DEFINITION = re.compile(r"^(?!static\b|typedef\b|extern\b|#|/|\s)[A-Za-z_][\w \t\*]*?\b(gd_\w+)\s*[\(\[=]", re.M)
IDENT = re.compile(r"\bgd_\w+\b")


def kernel_functions(sources: dict[str, str]) -> dict[str, set[str]]:
    """File name -> the external functions and tables it defines (a definition starts in column 0,
    not static)."""
    return {f: set(DEFINITION.findall(text)) for f, text in sources.items() if f.endswith(".c")}


def needed_kernel_files(sources: dict[str, str], generated: str) -> list[str]:
    """The kernel files the generated code reaches (a .c file is kept when it defines a gd_ name that
    the generated code or a kept file uses), all headers, and the keypoint post-processing (part of
    the API). A name used only inside a header's static inline function does not count: call the
    kernel, not a header wrapper, from the generated code (the link tests would fail otherwise)."""
    defines = kernel_functions(sources)
    owner = {fn: f for f, fns in defines.items() for fn in fns}
    todo, keep = set(IDENT.findall(generated)), {f for f in sources if f.endswith(".h") or "keypoints" in f}
    seen: set[str] = set()
    for f in sorted(keep):
        if f.endswith(".c"):
            todo |= set(IDENT.findall(sources[f]))
    while todo:
        ident = todo.pop()
        seen.add(ident)
        f = owner.get(ident)
        if f is not None and f not in keep:
            keep.add(f)
            todo |= set(IDENT.findall(sources[f])) - seen
    return sorted(keep)


def prefix_header(d: DropIn, functions: list[str]) -> str:
    guard = f"{d.upper}_GD_PREFIX_H"
    lines = [f"/* {PREFIX_HEADER} - the kernel functions of model \"{d.name}\" under its own names, so that",
             " * several models link into one program. Generated file: included first by every kernel file. */",
             f"#ifndef {guard}", f"#define {guard}", ""]
    lines += [f"#define {fn} {d.name}_{fn}" for fn in sorted(functions)]
    return "\n".join(lines + ["", f"#endif /* {guard} */", ""])


def copy_kernels(src: Path, dst: Path, d: DropIn, generated: str) -> list[str]:
    """Copy the kernel files the model needs into BUILD/c, each after the prefix line; write gd_prefix.h."""
    sources = {f.name: f.read_text() for f in sorted(src.iterdir()) if f.suffix in (".c", ".h")}
    files = needed_kernel_files(sources, generated)
    functions = sorted({fn for f, fns in kernel_functions(sources).items() if f in files for fn in fns})
    for f in files:
        (dst / f).write_text(PREFIX_LINE + sources[f])
    (dst / PREFIX_HEADER).write_text(prefix_header(d, functions))
    return [f"{C_DIR}/{f}" for f in files + [PREFIX_HEADER]]


def harness_alias(d: DropIn, api_header: str, pool: str = "") -> str:
    """BUILD/harness/gd_model.h: the old gd_model_* / GD_* names of the verification harness and the
    firmware stubs mapped onto the model's prefixed API (our own programs keep one spelling)."""
    macros = sorted(set(re.findall(rf"^#define {d.upper}_(\w+)", api_header, re.M)) - {"H"})  # not the guard
    lines = ["/* gd_model.h - the verification harness's and firmware stubs' names for the API of model",
             f" * \"{d.name}\" ({d.name}.h). Generated file; not part of the drop-in C (BUILD/c). */",
             "#ifndef GD_MODEL_H", "#define GD_MODEL_H", "", f'#include "{PREFIX_HEADER}"', f'#include "{d.name}.h"', ""]
    lines += [f"#define GD_{m} {d.upper}_{m}" for m in macros]
    for old, new in (("run", "run"), ("input", "input"), ("output", "output"), ("input_name", "input_name"),
                     ("output_name", "output_name")):
        lines.append(f"#define gd_model_{old} {d.name}_{new}")
    lines += [f"#define gd_profile_mark {d.name}_profile_mark", f"#define gd_layer_dump {d.name}_layer_dump", ""]
    if d.arena == "external":
        lines += ["/* --arena external: the harness supplies the arena (in the first pool's arena section). */",
                  "#if defined(GD_USE_SECTIONS)", f'__attribute__((section(".gd_arena.{pool}")))', "#endif",
                  f"static int8_t gd_harness_arena[{d.upper}_ARENA_BYTES] __attribute__((aligned({d.upper}_ARENA_ALIGN)));",
                  "static int gd_model_init(void)", "{",
                  f"    int rc = {d.name}_init_arena(gd_harness_arena, sizeof gd_harness_arena);",
                  f"    return rc != 0 ? rc : {d.name}_init();", "}"]
    else:
        lines.append(f"#define gd_model_init {d.name}_init")
    return "\n".join(lines + ["", "#endif /* GD_MODEL_H */", ""])


def external_layout(arenas: dict[str, int], guard: int) -> tuple[dict[str, int], int]:
    """--arena external: each pool's arena at a 16-byte aligned offset of the one caller buffer."""
    starts, at = {}, 0
    for pool, size in arenas.items():
        starts[pool] = at
        at += -(-(size + 2 * guard) // ARENA_ALIGN) * ARENA_ALIGN
    return starts, max(at, ARENA_ALIGN)


def write_build_files(cdir: Path, d: DropIn, model_name: str, version: str, sources: list[str],
                      kernels: dict) -> list[str]:
    """CMakeLists.txt, NAME.mk and (--weights-in-sram) NAME_sections.ld in BUILD/c."""
    from .files import environment

    env = environment("dropin")
    ctx = {"name": d.name, "model_name": model_name, "version": version, "sources": sources,
           "cmsis": kernels.get("backend") == "cmsis-nn", "cmsis_sources": list(kernels.get("sources", [])),
           "weights_in_sram": d.weights_in_sram}
    outputs = {"CMakeLists.txt.j2": "CMakeLists.txt", "model.mk.j2": f"{d.name}.mk"}
    if d.weights_in_sram:
        outputs["sections.ld.j2"] = f"{d.name}_sections.ld"
    for template, name in outputs.items():
        (cdir / name).write_text(env.get_template(template).render(**ctx))
    return [f"{C_DIR}/{n}" for n in outputs.values()]
