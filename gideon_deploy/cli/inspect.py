"""`gideon-deploy inspect MODEL`: per-layer op, output shape, parameters, MACs, activation bytes."""
from __future__ import annotations

import json

import click

from ..errors import BadInputError
from ..frontend import load_model
from ..frontend.summary import format_summary, summarize_graph
from .options import input_shape_option, parse_input_shapes


@click.command("inspect")
@click.argument("model", type=click.Path(dir_okay=False))
@input_shape_option
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Also write the table as JSON to FILE.")
def inspect(model: str, input_shapes: tuple[str, ...], json_path: str | None) -> None:
    """Print a per-layer table of MODEL (an ONNX file) with totals."""
    graph = load_model(model, parse_input_shapes(input_shapes))
    summary = summarize_graph(graph)
    click.echo(format_summary(summary), nl=False)
    if json_path:
        try:
            with open(json_path, "w") as f:
                json.dump(summary, f, indent=1, sort_keys=True)
                f.write("\n")
        except OSError as exc:
            raise BadInputError(f"cannot write {json_path}: {exc.strerror}") from None
        click.echo(f"wrote {json_path}")


def register(group: click.Group) -> None:
    group.add_command(inspect)
