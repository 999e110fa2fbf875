"""`gideon-deploy zoo list`, `zoo export NAME [options] -o OUT.onnx` and `zoo affine STUDENT -o OUT.onnx`."""
from __future__ import annotations

from pathlib import Path

import click

from .. import zoo as zoo_lib
from .options import UNIT_INTERVAL, as_usage_error


@click.group("zoo")
def zoo() -> None:
    """The model zoo: the Gideon reference network and SuperPoint, exported to ONNX."""


@zoo.command("list")
def list_cmd() -> None:
    """List the zoo's models with a one-line description and their defaults."""
    for name, description, defaults in zoo_lib.list_models():
        click.echo(f"{name:<11} {description}")
        click.echo(f"{'':<11} defaults: {defaults}")


# Values stay strings here: the library validates them (the allowed values depend on the
# model) before any work, and a bad one is a usage error (exit 2) naming the option.
@zoo.command("export")
@click.argument("name")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Output .onnx file.")
@click.option("--norm", help="gideon: affine (default) or batchnorm.")
@click.option("--act", help="gideon: relu (default) or pwl (Hardtanh/Hardsigmoid).")
@click.option("--desc-dim", help="gideon: descriptor size, 8..512 (default 64).")
@click.option("--blocks", help="gideon: body blocks among conv,residual,bottleneck,inception "
                               "(default inception,residual,inception,residual).")
@click.option("--channels", help="gideon: body width, a multiple of 8 (default 96).")
@click.option("--height", help="Input height, a multiple of 8 (default 192).")
@click.option("--width", help="Input width, a multiple of 8 (default 256).")
@click.option("--seed", help="Seed of the untrained weights (default 0).")
@click.option("--weights", help="A state dict (.pth) to load, e.g. MagicLeap's superpoint_v1.pth.")
@click.option("--adaptive-threshold", type=UNIT_INTERVAL, help="Detection threshold to record in the metadata.")
@click.option("--pretrained", is_flag=True, help="gideon: the bundled distilled model (default options only).")
@click.option("--arch", "arch_path", type=click.Path(dir_okay=False),
              help="gideon: an architecture JSON from `zoo search` (seeded weights; --seed allowed).")
def export_cmd(name: str, output: str, adaptive_threshold: float | None, pretrained: bool, arch_path: str | None,
               **options) -> None:
    """Export zoo model NAME (gideon or superpoint) to ONNX; prints its size figures."""
    as_usage_error(zoo_lib.parse_options, name, **options)
    if arch_path is not None:
        _export_arch(name, output, arch_path, adaptive_threshold, pretrained, options)
        return
    if pretrained:
        from ..zoo.distill import export_pretrained

        if adaptive_threshold is not None:
            options["adaptive_threshold"] = adaptive_threshold
        fig = export_pretrained(output, name, **options)
        click.echo(f"wrote {fig['path']} ({fig['bytes']:,} bytes): {name}, {fig['metadata'].get('weights')}")
        return
    fig = zoo_lib.export(name, output, adaptive_threshold=adaptive_threshold, **options)
    click.echo(f"wrote {fig['path']} ({fig['bytes']:,} bytes): {name} at 1x1x{fig['height']}x{fig['width']}")
    click.echo(f"  params {fig['params']:,} ({fig['conv_layers']} convs)")
    click.echo(f"  int8 weights {fig['int8_weight_bytes'] / 1024:.2f} KB "
               f"({fig['int8_weight_bytes']:,} B = int8 conv weights + int32 biases)")
    click.echo(f"  MACs {fig['macs'] / 1e6:.1f} M")
    click.echo(f"  largest activation {fig['largest_activation_bytes'] / 1024:.1f} KB int8 "
               f"({fig['largest_activation']}); peak live {fig['peak_live_bytes'] / 1024:.1f} KB "
               "int8 in ONNX node order")


@zoo.command("affine")
@click.argument("student", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Output .onnx file.")
def affine_cmd(student: str, output: str) -> None:
    """Rewrite STUDENT, a Gideon distilled with --norm batchnorm, with Affine layers.

    Eval-mode BatchNorm is a per-channel affine map, so the result computes the
    same function (checked on onnxruntime) with the default options' graph, and
    keeps the student's metadata (docs/distill.md)."""
    from ..zoo.distill.affine import to_affine

    fig = to_affine(student, output)
    worst = max(fig["max_abs_diff"].values())
    click.echo(f"wrote {fig['path']} ({fig['bytes']:,} bytes): gideon --norm affine, "
               f"max |difference| to {Path(student).name} {worst:.1e} on onnxruntime")


def _export_arch(name, output, arch_path, adaptive_threshold, pretrained, options) -> None:
    from ..zoo.search.archnet import export_arch
    from ..zoo.search.space import load_arch

    given = sorted(k for k, v in options.items() if v is not None and k != "seed")
    if name != "gideon" or pretrained or given:
        raise click.UsageError("--arch: only with gideon, without --pretrained and without "
                               + (", ".join("--" + k.replace("_", "-") for k in given) or "other student options")
                               + " (the architecture file fixes them)")
    arch = load_arch(arch_path)
    seed = int(options.get("seed") or 0)
    if adaptive_threshold is not None and adaptive_threshold <= 0.0:
        raise click.UsageError(f"--adaptive-threshold {adaptive_threshold}: must be a probability in (0, 1]")
    fig = export_arch(arch, output, seed=seed, adaptive_threshold=adaptive_threshold)
    click.echo(f"wrote {fig['path']} ({fig['bytes']:,} bytes): gideon architecture {arch_path} at "
               f"1x1x{fig['height']}x{fig['width']}")
    click.echo(f"  blocks {', '.join(o if w is None else f'{o}/{w}' for o, w in arch.blocks)}; "
               f"params {fig['params']:,}; MACs {fig['macs'] / 1e6:.1f} M")


def register(group: click.Group) -> None:
    from .zoo_distill import distill_cmd
    from .zoo_search import search_cmd

    zoo.add_command(distill_cmd)
    zoo.add_command(search_cmd)
    group.add_command(zoo)
