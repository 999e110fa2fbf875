"""``verify``: build the generated C, run it, compare with the int8 interpreter bit for bit.

Inputs are real images from ``--inputs DIR`` (preprocessed like calibration and
quantized with the input's scale and zero point) or seeded random int8 tensors. The C
runs on the host (gcc, ASan + UBSan, guard words around every arena) and/or on QEMU's
Cortex-M55 (mps3-an547, semihosting). Every output of every input must equal
``run_int8``; the first difference raises VerificationMismatchError naming the tensor,
the flat index and both values. ``layers`` dumps every whole intermediate from C and
reports the first layer that differs. For information, the distance of the int8 result
to onnxruntime on the QDQ model (the QDQ reference: graph optimizations off) is
reported (it is not a pass/fail criterion).
"""
from __future__ import annotations

import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from ..errors import BadInputError, GideonError, InternalError, VerificationMismatchError
from ..interp.int8 import quantize_array, run_int8
from ..ir import Graph
from ..layout import from_storage, to_storage
from . import build as B
from .dropin import external_layout
from .manifest import Manifest, read_manifest
from .postprocess import compare_keypoints
from .spec import load_spec

GUARD_BYTES = 64  # GD_GUARD_BYTES of the debug build (templates/codegen/gd_model.c.j2)


@dataclass
class Check:
    """One comparison verify made: what, on which platform, how much, and its first difference."""

    platform: str
    what: str                       # outputs | layers | keypoints | arenas
    compared: int                   # values, tensors, keypoints or arenas compared
    difference: str | None = None   # None: identical

    @property
    def identical(self) -> bool:
        return self.difference is None


@dataclass
class Report:
    build: str
    platforms: list[str]
    samples: int
    input_source: str
    checks: list[Check] = field(default_factory=list)
    seconds: dict[str, float] = field(default_factory=dict)
    sizes: dict[str, int] = field(default_factory=dict)
    arena_problems: list[str] = field(default_factory=list)
    layers_checked: int = 0
    keypoints: dict[str, int] = field(default_factory=dict)
    ort: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def identical(self) -> bool:
        """True only when every platform's outputs were compared and every comparison matched."""
        compared = {c.platform for c in self.checks if c.what == "outputs"}
        return compared == set(self.platforms) and all(c.identical for c in self.checks)

    def to_json(self) -> dict:
        data = {k: getattr(self, k) for k in sorted(self.__dataclass_fields__)}
        data["checks"] = [dict(asdict(c), identical=c.identical) for c in self.checks]
        data["identical"] = self.identical
        return data

    def record(self, check: Check) -> None:
        """Keep the comparison; the first one that differs ends verification (exit 6)."""
        self.checks.append(check)
        if not check.identical:
            raise VerificationMismatchError(f"{check.platform}, {check.difference}", report=self)


def make_inputs(qgraph: Graph, count: int, inputs_dir: str | Path | None, seed: int = 0) -> tuple[list[list[np.ndarray]], str]:
    """``count`` input sets: real images from ``inputs_dir`` or seeded random int8."""
    if inputs_dir is None:
        rng = np.random.default_rng(seed)
        return ([[rng.integers(-128, 128, qgraph.tensor(n).shape, dtype=np.int8) for n in qgraph.inputs]
                 for _ in range(count)], f"random int8 (seed {seed})")
    if len(qgraph.inputs) != 1:
        raise BadInputError(f"--inputs feeds one image per run but the model has {len(qgraph.inputs)} inputs")
    from ..quant.data import iter_calibration

    name = qgraph.inputs[0]
    shape = tuple(qgraph.tensor(name).shape)
    samples = []
    for x in iter_calibration(str(inputs_dir), shape, samples=count):
        arr = x[name] if isinstance(x, dict) else x
        samples.append([quantize_array(np.asarray(arr).reshape(shape), qgraph.tensor(name).quant)])
    if not samples:
        raise BadInputError(f"no images or .npy arrays found in {inputs_dir}")
    return samples, f"{len(samples)} real inputs from {inputs_dir}"


def first_difference(name: str, want: np.ndarray, got: np.ndarray) -> str | None:
    want, got = np.asarray(want).ravel(), np.asarray(got).ravel()
    if want.shape != got.shape:
        return f"tensor {name!r}: C wrote {got.size} values, the interpreter {want.size}"
    diff = np.flatnonzero(want != got)
    if diff.size == 0:
        return None
    i = int(diff[0])
    return (f"tensor {name!r} differs at flat index {i} of {want.size}: interpreter {int(want[i])}, "
            f"C {int(got[i])} ({diff.size} values differ)")


def stored_to_ir(values: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """C output bytes (stored layout, NHWC for 4-D) in the interpreter's NCHW layout, when the sizes agree."""
    ref = np.asarray(ref)
    return from_storage(values, ref.shape) if values.size == ref.size else values


def compare_outputs(qgraph: Graph, refs: list[dict[str, np.ndarray]], got: list[list[np.ndarray]],
                    platform: str) -> Check:
    """Every output of every input, value for value."""
    compared = 0
    for s, (ref, outs) in enumerate(zip(refs, got)):
        for name, values in zip(qgraph.outputs, outs):
            problem = first_difference(name, ref[name], stored_to_ir(values, ref[name]))
            if problem:
                return Check(platform, "outputs", compared, f"input {s}: {problem}")
            compared += int(np.size(values))
    return Check(platform, "outputs", compared)


def compare_layers(manifest: Manifest, work: Path, ref_all: dict[str, np.ndarray], platform: str) -> Check:
    """Sample 0's dump of every whole layer, in order; the first one that differs is named."""
    checked = 0
    for index, name in manifest.layers:
        data = B.read_layer(work, index)
        problem = (f"layer {index} ({name}) was not dumped by the C runner" if data is None
                   else first_difference(name, ref_all[name], stored_to_ir(data, ref_all[name])))
        if problem:
            return Check(platform, "layers", checked,
                         f"input 0: first differing layer {index} of {len(manifest.layers)}: {problem}")
        checked += 1
    return Check(platform, "layers", checked)


def compare_arenas(elf: Path, manifest: Manifest, guard_bytes: int, platform: str, build: Path | None = None) -> Check:
    """The arena symbols of an ELF against the plan: one static array per pool, or (--arena external)
    the harness's one buffer of NAME_ARENA_BYTES, every pool's arena (and guards) laid out in it."""
    if build is not None and external_arena(build):
        want = external_layout(manifest.arenas, guard_bytes)[1]
        got = B.symbol_sizes(elf, "gd_harness_arena").get("gd_harness_arena")
        problem = None if got == want else f"the external arena buffer is {got} B, the plan needs {want} B"
        return Check(platform, "arenas", 1, problem)
    problems = B.check_arenas(elf, manifest.arenas, guard_bytes)
    return Check(platform, "arenas", len(manifest.arenas), "; ".join(problems) or None)


def external_arena(build: Path) -> bool:
    import json

    try:
        c = json.loads((build / "gd_build.json").read_text()).get("c", {})
    except (OSError, ValueError, AttributeError):
        return False
    return isinstance(c, dict) and c.get("arena") == "external"


@contextmanager
def c_of_the_build(report: Report, platform: str, what: str) -> Iterator[None]:
    """Building or running BUILD's C failed (does not compile, crashes, wrong output files): a mismatch."""
    try:
        yield
    except InternalError as exc:
        report.record(Check(platform, what, 0, f"the C of {report.build} failed: {exc.message}"))


def reference_outputs(qgraph: Graph, params: dict, samples: list[list[np.ndarray]], layers: bool,
                      spec: Path) -> list[dict[str, np.ndarray]]:
    """The interpreter's outputs (and, with ``layers``, every tensor of sample 0)."""
    try:
        return [run_int8(qgraph, params, dict(zip(qgraph.inputs, s)), outputs="all" if (layers and i == 0) else None)
                for i, s in enumerate(samples)]
    except GideonError:
        raise
    except Exception as exc:  # noqa: BLE001 - compile ran the interpreter on this graph: the spec was edited
        raise BadInputError(f"{spec}: the int8 interpreter cannot run this spec ({type(exc).__name__}: {exc}); "
                            "compile the model again") from None


def ort_distance(build: Path, qgraph: Graph, samples: list[list[np.ndarray]], refs) -> dict[str, float]:
    """Max |dequantized int8 - onnxruntime(QDQ)| per output, in units of the output scale.

    onnxruntime runs the build's QDQ model as the QDQ reference (frontend.qdq_reference_session:
    graph optimizations off), so the figure does not depend on the CPU.
    """
    from ..frontend import qdq_reference_session
    from ..interp.int8 import dequantize_array

    path = build / "model.qdq.onnx"
    if not path.is_file():
        return {}
    sess = qdq_reference_session(path)
    feeds_names = [i.name for i in sess.get_inputs()]
    out_names = [o.name for o in sess.get_outputs()]
    worst: dict[str, float] = {}
    for arrays, ref in zip(samples, refs):
        feeds = {n: dequantize_array(a, qgraph.tensor(n).quant) for n, a in zip(qgraph.inputs, arrays)
                 if n in feeds_names}
        results = dict(zip(out_names, sess.run(out_names, feeds)))
        for name in qgraph.outputs:
            if name not in results:
                continue
            q = qgraph.tensor(name).quant
            ours = dequantize_array(ref[name], q).astype(np.float64)
            scale = float(np.asarray(q.scale).reshape(()))
            d = float(np.max(np.abs(ours - np.asarray(results[name], dtype=np.float64).reshape(ours.shape)))) / scale
            worst[name] = max(worst.get(name, 0.0), round(d, 3))
    return worst


def verify_build(build: str | Path, on: str = "host", inputs: str | Path | None = None,
                 count: int = 3, layers: bool = False, seed: int = 0) -> Report:
    """Build, run and compare; raises VerificationMismatchError (with the report) at the first difference.

    Everything verify builds and runs lives in a private scratch folder, removed at the end:
    BUILD is only read (concurrent runs and read-only builds are fine).
    """
    build = Path(build).resolve()
    if count < 1:
        raise BadInputError(f"-n/--count {count}: verify needs at least one input (e.g. -n 3)")
    if seed < 0:
        raise BadInputError(f"--seed {seed}: a seed is a non-negative integer")
    if not build.is_dir() or not (build / "gd_build.json").is_file():
        raise BadInputError(f"{build} is not a gideon-deploy build (no gd_build.json): run `gideon-deploy compile`")
    platforms = {"host": ["host"], "qemu": ["qemu"], "both": ["host", "qemu"]}.get(on)
    if platforms is None:
        raise BadInputError(f"--on {on!r}: expected host, qemu or both")
    qgraph, params = load_spec(build)
    manifest = read_manifest(build, qgraph)
    samples, source = make_inputs(qgraph, count, inputs, seed)
    report = Report(str(build), platforms, len(samples), source)
    t0 = time.perf_counter()
    refs = reference_outputs(qgraph, params, samples, layers, build / "gd_spec.json")
    report.seconds["interpreter"] = round(time.perf_counter() - t0, 3)
    scratch = Path(tempfile.mkdtemp(prefix="gideon-verify-"))
    try:
        for platform in platforms:
            run_platform(report, build, scratch, platform, qgraph, manifest, samples, refs, layers)
        if shutil.which("arm-none-eabi-gcc"):
            with c_of_the_build(report, "stm32n6", "arenas"):
                n6 = B.build_stm32n6(build, scratch / "stm32n6_model.elf")
                report.sizes = B.size_report(n6)
            arenas = compare_arenas(n6, manifest, 0, "stm32n6", build)
            report.arena_problems += [arenas.difference] if arenas.difference else []
            report.record(arenas)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    try:
        report.ort = ort_distance(build, qgraph, samples, refs)
    except Exception as exc:  # noqa: BLE001 - informational only
        report.notes.append(f"onnxruntime comparison skipped: {type(exc).__name__}: {exc}")
    return report


def run_platform(report: Report, build: Path, scratch: Path, platform: str, qgraph: Graph, manifest: Manifest,
                 samples: list[list[np.ndarray]], refs: list[dict[str, np.ndarray]], layers: bool) -> None:
    """Build and run the C on one platform and record every comparison."""
    work = scratch / platform
    sizes = [qgraph.tensor(n).size for n in qgraph.outputs]
    with c_of_the_build(report, platform, "outputs"):
        t0 = time.perf_counter()
        if platform == "host":
            exe = B.build_host(build, scratch / "host_runner", layers=layers)
        else:
            exe = B.build_qemu(build, scratch / "qemu_runner.elf", layers=layers)
        report.seconds[f"{platform}_build"] = round(time.perf_counter() - t0, 3)
        B.write_inputs(work, [[to_storage(np.asarray(a)) for a in s] for s in samples], layers)   # NHWC
        t0 = time.perf_counter()
        (B.run_host if platform == "host" else B.run_qemu)(exe, work)
        report.seconds[f"{platform}_run"] = round(time.perf_counter() - t0, 3)
        got = B.read_outputs(work, len(samples), sizes)
    if layers:
        check = compare_layers(manifest, work, refs[0], platform)
        report.layers_checked = check.compared
        report.record(check)
    report.record(compare_outputs(qgraph, refs, got, platform))
    points, problem = compare_keypoints(manifest.keypoints, qgraph, refs, work, len(samples))
    report.keypoints[platform] = points
    report.record(Check(platform, "keypoints", points, problem))
    if platform == "qemu":
        arenas = compare_arenas(exe, manifest, GUARD_BYTES, platform, build)
        report.arena_problems += [arenas.difference] if arenas.difference else []
        report.record(arenas)


def summarize(report: Report) -> Sequence[str]:
    if not report.identical:
        return [f"verify {report.build}: NOT verified ("
                + "; ".join(c.difference or f"{c.platform} {c.what} identical" for c in report.checks) + ")"]
    outputs = sum(c.compared for c in report.checks if c.what == "outputs")
    lines = [f"verify {report.build}: {report.samples} inputs ({report.input_source}) on "
             f"{' and '.join(report.platforms)}: every output bit-exact with the int8 interpreter "
             f"({outputs:,} values compared)"]
    if report.layers_checked:
        lines.append(f"  layers: {report.layers_checked} whole intermediate tensors identical")
    if any(report.keypoints.values()):
        lines.append("  keypoints + descriptors (C post-processing) bit-exact with eval/keypoints.py: "
                     + ", ".join(f"{k} {v} points" for k, v in report.keypoints.items()))
    if report.sizes:
        lines.append("  STM32N6 stub (arm-none-eabi-size): " + ", ".join(f"{k} {v}" for k, v in report.sizes.items())
                     + " bytes; arena symbols equal the plan")
    if report.ort:
        lines.append("  onnxruntime QDQ distance (output LSB, information): "
                     + ", ".join(f"{k} {v}" for k, v in sorted(report.ort.items())))
    lines.append("  seconds: " + ", ".join(f"{k} {v}" for k, v in report.seconds.items()))
    lines.extend(f"  note: {n}" for n in report.notes)
    return lines
