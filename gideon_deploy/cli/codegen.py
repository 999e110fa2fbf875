"""`gideon-deploy compile MODEL -o BUILD` and `gideon-deploy verify BUILD`: parse and print only."""
from __future__ import annotations

import json
import time

import click

from ..codegen.compile import compile_model
from ..codegen.verify import summarize, verify_build
from ..plan.planner import TILE_MODES
from .options import input_shape_option, parse_input_shapes


@click.command("compile")
@click.argument("model", type=click.Path(dir_okay=False, exists=True))
@click.option("--target", "target_name", default="stm32n6", show_default=True,
              help="Target name (targets/NAME/target.toml) or path to a target .toml.")
@click.option("-o", "--output", "out_dir", required=True, type=click.Path(file_okay=False),
              help="The BUILD directory to write (C sources, firmware, NPU hand-off).")
@click.option("--calibration", type=click.Path(exists=True), default=None,
              help="Calibration images or .npy/.npz (default: ../shared/images/calib).")
@click.option("--samples", type=int, default=8, show_default=True, help="Calibration samples.")
@click.option("--tile", type=click.Choice(TILE_MODES), default="auto", show_default=True,
              help="Row-band tiling: auto (only where the untiled plan does not fit), on, off.")
@input_shape_option
def compile_cmd(model, target_name, out_dir, calibration, samples, tile, input_shapes) -> None:
    """Compile MODEL (float ONNX) to int8 C for the target: load, fold, quantize, plan, generate."""
    t0 = time.perf_counter()
    summary = compile_model(model, out_dir, target_name, parse_input_shapes(input_shapes), calibration,
                            samples, tile)
    arenas = ", ".join(f"{pool} {size} B" for pool, size in summary["arenas"].items())
    click.echo(f"compiled {model} -> {summary['build']}: {summary['ops']} ops, {summary['calls']} kernel calls"
               f"{' (tiled)' if summary['tiled'] else ''}")
    click.echo(f"  arenas: {arenas}; constants {summary['weights_bytes']} B")
    click.echo(f"  NPU hand-off: {', '.join(summary['handoff'])}")
    click.echo("  seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in summary["seconds"].items())
               + f", total {time.perf_counter() - t0:.2f}")


@click.command("verify")
@click.argument("build", type=click.Path(file_okay=False, exists=True))
@click.option("--on", "on", type=click.Choice(["host", "qemu", "both"]), default="host", show_default=True,
              help="Run the C on the host (gcc + ASan/UBSan), on QEMU's Cortex-M55, or both.")
@click.option("--inputs", "inputs_dir", type=click.Path(exists=True), default=None,
              help="Real images or .npy arrays to run (default: seeded random int8 inputs).")
@click.option("-n", "--count", type=int, default=3, show_default=True, help="Number of inputs.")
@click.option("--layers", is_flag=True, help="Dump every intermediate from C; report the first differing layer.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the random inputs.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the report as JSON.")
def verify_cmd(build, on, inputs_dir, count, layers, seed, json_path) -> None:
    """Build BUILD's C, run it and compare every output with the int8 interpreter, bit for bit."""
    t0 = time.perf_counter()
    report = verify_build(build, on=on, inputs=inputs_dir, count=count, layers=layers, seed=seed)
    report.seconds["total"] = round(time.perf_counter() - t0, 3)
    for line in summarize(report):
        click.echo(line)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(report.to_json(), f, indent=2, sort_keys=True)
            f.write("\n")


def register(group: click.Group) -> None:
    group.add_command(compile_cmd)
    group.add_command(verify_cmd)
