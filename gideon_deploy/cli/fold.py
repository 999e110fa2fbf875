"""`gideon-deploy fold MODEL -o OUT.onnx`: fold BatchNorm/affine layers and fuse activations."""
from __future__ import annotations

import click

from ..passes import PASS_NAMES, fold_file
from .options import input_shape_option, parse_input_shapes


@click.command("fold")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Output .onnx file.")
@input_shape_option
@click.option("--skip-pass", "skip", multiple=True, metavar="NAME",
              help=f"Leave out a pass (repeatable): {', '.join(PASS_NAMES)}.")
@click.option("--dump-ir", "dump_dir", type=click.Path(file_okay=False),
              help="Write the IR text after each pass to DIR/NN_<pass>.txt.")
@click.option("--check/--no-check", default=True, show_default=True,
              help="Compare the folded model with the original in onnxruntime (seeded random inputs).")
def fold(model: str, output: str, input_shapes: tuple[str, ...], skip: tuple[str, ...],
         dump_dir: str | None, check: bool) -> None:
    """Write MODEL as a folded-affine ONNX: no BatchNormalization, activations fused, dead ops gone."""
    report = fold_file(model, output, parse_input_shapes(input_shapes), skip=skip, dump_dir=dump_dir, check=check)
    before, after = report.nodes_before, report.nodes_after
    click.echo(f"wrote {report.output}")
    click.echo(f"{'ONNX nodes':<20} {'before':>7} {'after':>7}")
    for kind in sorted(set(before) | set(after)):
        click.echo(f"{kind:<20} {before.get(kind, 0):>7} {after.get(kind, 0):>7}")
    click.echo(f"{'total':<20} {sum(before.values()):>7} {sum(after.values()):>7}")
    ir = ", ".join(f"{k} {v}" for k, v in report.ir_ops_after.items())
    click.echo(f"IR ops after: {sum(report.ir_ops_after.values())} ({ir}); {report.fused_clamps} with a fused clamp")
    for name, (err, span) in report.errors.items():
        click.echo(f"check {name}: max abs error {err:.3g} = {err / span if span else 0.0:.3g} of range {span:.4g}")


def register(group: click.Group) -> None:
    group.add_command(fold)
