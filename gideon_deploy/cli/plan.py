"""`gideon-deploy plan MODEL` (the memory plan) and `gideon-deploy check MODEL` (the budget gate)."""
from __future__ import annotations

import importlib
import json

import click

from .. import pipeline
from ..errors import BudgetExceededError, GideonError
from ..plan.budget import check_budgets
from ..plan.planner import TILE_MODES
from ..plan.report import format_report, plan_to_svg
from ..plan.types import plan_to_json
from ..target import load_target
from ..fileio import check_output_path, write_atomically
from .options import LIMIT_MS, MAX_ACTIVATIONS_HELP, SIZE, input_shape_option, kernel_options, parse_input_shapes

target_option = click.option("--target", "target_name", default="stm32n6", show_default=True,
                             help="Target name (targets/NAME/target.toml) or path to a target .toml.")
calib_option = click.option("--calib", "calib", type=click.Path(exists=True), default=None,
                            help="Calibration images for a float model (default: the bundled real photos).")
tile_option = click.option("--tile", type=click.Choice(TILE_MODES), default="auto", show_default=True,
                           help="auto: tile only where the untiled plan does not fit on chip; on: always; off: never.")


def _write_json(path: str, data: dict) -> None:
    write_atomically(path, json.dumps(data, indent=2, sort_keys=True) + "\n", "--json")


def _load(model: str, target_name: str, input_shapes: tuple[str, ...], calib: str | None, kernels: dict):
    """(target, int8 graph, how it was made, the kernel scratch of the back end compile would choose)."""
    target = load_target(target_name)
    qgraph, how = pipeline.load_int8(model, parse_input_shapes(input_shapes), calibration=calib)
    # no note on the default back end here: the memory commands print their own report only
    return target, qgraph, how, pipeline.kernel_scratch(qgraph, target, **kernels)


share_io_option = click.option("--share-io", is_flag=True,
                                help="Plan as compile --share-io: intermediates may reuse the input/output bytes.")


@click.command("plan")
@click.argument("model", type=click.Path(dir_okay=False))
@target_option
@tile_option
@share_io_option
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the plan as JSON.")
@click.option("--svg", "svg_path", type=click.Path(dir_okay=False), help="Write the memory-over-time picture.")
@click.option("--tensors/--no-tensors", default=True, show_default=True, help="List every tensor's placement.")
@click.option("--max-activations", type=SIZE, help=MAX_ACTIVATIONS_HELP)
@click.option("--pareto", is_flag=True, help="Also print (and with --json write) the memory/latency frontier "
              "of the candidate plans.")
@click.option("--profile", default=None, help="Clock profile for the latency model (default: the target's).")
@calib_option
@kernel_options
@input_shape_option
def plan_cmd(model, target_name, tile, share_io, json_path, svg_path, tensors, max_activations, pareto, profile,
             calib, kernels, cmsis_nn, cmsis_core, input_shapes) -> None:
    """Plan MODEL's memory on the target: order, tiling, pools, offsets (float ONNX is quantized first)."""
    for path, option in ((json_path, "--json"), (svg_path, "--svg")):
        if path:
            check_output_path(path, option)
    target, qgraph, how, scratch = _load(model, target_name, input_shapes, calib,
                                         dict(kernels=kernels, cmsis_nn=cmsis_nn, cmsis_core=cmsis_core))
    plan = pipeline.plan_model(qgraph, target, tile, max_activations, profile, scratch, share_io)
    click.echo(f"model {model} ({how}, {len(qgraph.ops)} ops)")
    click.echo(format_report(plan, target, tensors=tensors), nl=False)
    data = plan_to_json(plan)
    if pareto:
        from ..plan.frontier import format_frontier, frontier_to_json

        points = pipeline.frontier(qgraph, target, tile, profile, scratch, share_io)
        click.echo(format_frontier(points, plan), nl=False)
        data["frontier"] = frontier_to_json(points)
    if json_path:
        _write_json(json_path, data)
        click.echo(f"wrote {json_path}")
    if svg_path:
        write_atomically(svg_path, plan_to_svg(plan, target), "--svg")
        click.echo(f"wrote {svg_path}")


@click.command("check")
@click.argument("model", type=click.Path(dir_okay=False))
@target_option
@tile_option
@share_io_option
@click.option("--max-activations", type=SIZE, help="Limit on the activation peak, e.g. 1MiB or 700KB "
              "(with --tile auto the plan is made to meet it at the least latency).")
@click.option("--max-weights", type=SIZE, help="Limit on the weights, e.g. 1.5MiB.")
@click.option("--max-latency-ms", type=LIMIT_MS, metavar="MS", help="Limit on the estimated latency (latency model).")
@click.option("--profile", default=None, help="Clock profile for the latency (default: the target's).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the verdict as JSON (for CI).")
@calib_option
@kernel_options
@input_shape_option
def check_cmd(model, target_name, tile, share_io, max_activations, max_weights, max_latency_ms, profile, json_path,
              calib, kernels, cmsis_nn, cmsis_core, input_shapes) -> None:
    """Exit 0 when MODEL meets every given limit, else exit 5 with one line per violated limit."""
    if max_activations is None and max_weights is None and max_latency_ms is None:
        raise click.UsageError("give at least one limit: --max-activations, --max-weights or --max-latency-ms")
    if json_path:
        check_output_path(json_path, "--json")
    limits = {}
    if max_activations is not None:
        limits["activations"] = max_activations
    if max_weights is not None:
        limits["weights"] = max_weights
    target, qgraph, _, scratch = _load(model, target_name, input_shapes, calib,
                                       dict(kernels=kernels, cmsis_nn=cmsis_nn, cmsis_core=cmsis_core))
    try:
        plan, no_plan = pipeline.plan_model(qgraph, target, tile, max_activations, profile, scratch, share_io), None
    except BudgetExceededError as exc:   # no plan fits: check the default one, say what the smallest is
        plan = pipeline.plan_model(qgraph, target, tile, None, profile, scratch, share_io)
        no_plan = "note: " + str(exc).removeprefix("over budget: ")   # the limit's own line says "over budget"
    latency = None
    if max_latency_ms is not None:
        latency = _latency_ms(qgraph, plan, target, profile)
        limits["latency_ms"] = max_latency_ms
    verdict = check_budgets(plan, limits, latency)
    if no_plan:
        verdict["no_plan_within_activations"] = no_plan
    if json_path:
        _write_json(json_path, verdict)
    for line in verdict["violations"]:
        click.echo(line)
    if no_plan:
        click.echo(no_plan)
    if verdict["violations"]:
        raise BudgetExceededError(f"{len(verdict['violations'])} budget limit(s) exceeded for {model}")
    click.echo(f"ok: {model} meets every limit ({', '.join(verdict['summary'])})")


def _latency_ms(qgraph, plan, target, profile) -> float:
    try:
        cost = importlib.import_module("gideon_deploy.cost")
        estimate = cost.estimate
    except (ImportError, AttributeError):
        raise GideonError("--max-latency-ms needs the latency model (gideon_deploy.cost.estimate), "
                          "which this installation lacks") from None
    return float(estimate(qgraph, plan, target, profile=profile or target.default_profile).latency_ms)


def register(group: click.Group) -> None:
    group.add_command(plan_cmd)
    group.add_command(check_cmd)
