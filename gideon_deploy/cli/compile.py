"""`gideon-deploy compile MODEL --target stm32n6 -o BUILD`: every stage in one go (pipeline.compile_model)."""
from __future__ import annotations

import click

from .. import pipeline
from ..plan.planner import TILE_MODES
from ..quant.observers import MODEL_OBSERVER, OBSERVERS
from ..codegen.dropin import check_name
from .options import (COUNT, KP_THRESHOLD, LIMIT_MS, SIZE, as_usage_error, input_shape_option, kernel_options,
                      parse_input_shapes)


@click.command("compile")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--target", "target_name", default="stm32n6", show_default=True,
              help="Target name (targets/NAME/target.toml) or path to a target .toml.")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="The BUILD folder: new, empty or a previous build (replaced only when the whole compile succeeds).")
@click.option("--calib", "calibration", type=click.Path(exists=True), default=None,
              help="Calibration images or .npy/.npz (default: the 34 real photos bundled with gideon-deploy).")
@click.option("--samples", type=COUNT, default=None, help="Use at most N calibration samples.")
@click.option("--observer", type=click.Choice((MODEL_OBSERVER,) + OBSERVERS), default=MODEL_OBSERVER,
              show_default=True,
              help="How activation ranges are chosen; model (default): the ONNX metadata quant_observer if the model "
                   "names one (the bundled Gideon: percentile), else minmax.")
@click.option("--tile", type=click.Choice(TILE_MODES), default="auto", show_default=True,
              help="Row-band tiling: auto (only where the untiled plan does not fit), on, off.")
@click.option("--profile", default=None, help="Clock profile for the estimate (default: the target's).")
@click.option("--max-activations", "--budget-activations", "budget_activations", type=SIZE, default=None,
              help="Plan within this activation peak (--tile auto: the fastest plan that fits), else fail "
                   "(exit 5). --budget-activations is the old spelling.")
@click.option("--max-weights", "--budget-weights", "budget_weights", type=SIZE, default=None,
              help="Fail (exit 5) above this weight size (--budget-weights: the old spelling).")
@click.option("--max-latency-ms", "--budget-latency-ms", "budget_latency_ms", type=LIMIT_MS, default=None,
              help="Fail (exit 5) above this estimated latency (--budget-latency-ms: the old spelling).")
@click.option("--verify", "verify_on", flag_value="host", default=None,
              help="Build the C and check it bit for bit against the int8 interpreter (host).")
@click.option("--verify-on", "verify_on", type=click.Choice(["host", "qemu", "both"]),
              help="Verify on the host, on QEMU's Cortex-M55, or both.")
@click.option("--stop-after", type=click.Choice(pipeline.STOP_POINTS), default=None,
              help="Stop after this stage (the BUILD holds what was written so far).")
@click.option("--dump-ir", type=click.Path(file_okay=False), default=None,
              help="Write the IR text after every pass into this folder.")
@click.option("--force", is_flag=True,
              help="Replace -o even when it is a folder compile did not write (never one holding the model).")
@click.option("--name", default=None,
              help="C name of the model: prefixes every symbol and macro of BUILD/c (NAME_init, NAME_run, "
                   "NAME_INPUT0_SIZE, ...) [default: the model file name as a C identifier].")
@click.option("--arena", type=click.Choice(["static", "external"]), default="static", show_default=True,
              help="static: one static arena per memory pool; external: the application passes one buffer "
                   "to NAME_init_arena(buffer, bytes).")
@click.option("--weights-in-sram", is_flag=True,
              help="Weights in a section with its run address in SRAM and its load address in flash, "
                   "copied by NAME_init() (default: const, in flash).")
@click.option("--share-io", is_flag=True,
              help="Let intermediate tensors reuse the bytes of the inputs and outputs (a smaller arena; "
                   "a run then overwrites its input).")
@click.option("--kp-threshold", type=KP_THRESHOLD, default="model", show_default=True,
              help="Keypoint score threshold of the generated C post-processing: model (the model's "
                   "metadata adaptive_threshold, as eval uses it; 0.005 without one), adaptive (the "
                   "per-frame EMA) or a score in [0, 1].")
@kernel_options
@input_shape_option
def compile_cmd(model, target_name, out_dir, calibration, samples, observer, tile, profile, budget_activations,
                budget_weights, budget_latency_ms, verify_on, stop_after, dump_ir, force, name, arena,
                weights_in_sram, share_io, kp_threshold, kernels, cmsis_nn, cmsis_core, input_shapes) -> None:
    """Compile MODEL (float ONNX) to int8 C: fold, quantize, plan, estimate, generate (and verify)."""
    if name is not None:
        as_usage_error(check_name, name)
    limits = {"activations": budget_activations, "weights": budget_weights, "latency_ms": budget_latency_ms}
    budgets = {k: v for k, v in limits.items() if v is not None}
    summary = pipeline.compile_model(
        model, out_dir, target_name, input_shapes=parse_input_shapes(input_shapes), calibration=calibration,
        samples=samples, observer=observer, tile=tile, profile=profile, budgets=budgets, verify_on=verify_on,
        stop_after=stop_after, dump_ir=dump_ir, force=force, kernels=kernels, cmsis_nn=cmsis_nn, cmsis_core=cmsis_core,
        name=name, arena=arena, weights_in_sram=weights_in_sram, share_io=share_io, kp_threshold=kp_threshold,
        log=lambda line: click.echo(line, err=True))
    click.echo(pipeline.format_summary(summary), nl=False)
    click.echo("seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["seconds"].items()))
    click.echo(f"wrote {summary['build']}")


def register(group: click.Group) -> None:
    group.add_command(compile_cmd)
