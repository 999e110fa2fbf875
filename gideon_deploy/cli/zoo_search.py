"""`gideon-deploy zoo search --teacher T.onnx --images DIR [limits] -o arch.json` (docs/search.md)."""
from __future__ import annotations

import click

from .options import COUNT, LIMIT_MS, NON_NEGATIVE, SIZE
from .zoo_distill import _Bar, _split_dirs


def _ints(value: str | None, flag: str) -> tuple[int, ...] | None:
    if value is None:
        return None
    try:
        return tuple(int(v) for v in value.split(",") if v.strip())
    except ValueError:
        raise click.UsageError(f"{flag} {value!r}: give comma-separated integers, e.g. 64,96,128") from None


@click.command("search")
@click.option("--teacher", required=True, help="Teacher ONNX (SuperPoint-style or ALIKE-style outputs).")
@click.option("--images", required=True, multiple=True,
              help="Folder of training photos (repeatable, or comma-separated).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="Architecture JSON to write.")
@click.option("--latency-ms", type=LIMIT_MS, help="Latency limit of the found network on the target (latency model).")
@click.option("--latency-mode", type=click.Choice(["target", "limit"]), default="target", show_default=True,
              help="target: the search aims at --latency-ms (two-sided penalty); limit: only above it is penalised. "
                   "Either way the result is within it.")
@click.option("--max-activations", type=SIZE, help="Activation peak limit, e.g. 827KB.")
@click.option("--max-weights", type=SIZE, help="Weights limit, e.g. 601KB.")
@click.option("--height", type=COUNT, default=192, show_default=True,
              help="Deployment input height (the teacher's): the cost is measured at this size.")
@click.option("--width", type=COUNT, default=256, show_default=True, help="Deployment input width (the teacher's).")
@click.option("--crop", type=COUNT, default=96, show_default=True,
              help="Training crop in pixels (multiple of 8): the reduced training resolution.")
@click.option("--slots", type=COUNT, default=4, show_default=True, help="Searchable body blocks.")
@click.option("--ops", default=None, help="Candidate ops (default conv3,conv5,residual3,residual5,bottleneck3,"
                                          "bottleneck5,inception,skip).")
@click.option("--widths", default=None, help="Candidate widths (default 64,96,128).")
@click.option("--norm", type=click.Choice(["affine", "batchnorm"]), default="affine", show_default=True)
@click.option("--act", type=click.Choice(["relu", "pwl"]), default="relu", show_default=True)
@click.option("--desc-dim", type=COUNT, default=64, show_default=True)
@click.option("--steps", type=COUNT, default=400, show_default=True, help="Search steps (in total, on resume).")
@click.option("--batch", type=COUNT, default=4, show_default=True)
@click.option("--augs", type=COUNT, default=4, show_default=True, help="Augmented samples per training photo.")
@click.option("--penalty", type=LIMIT_MS, default=2.0, show_default=True, help="Weight of the cost penalty.")
@click.option("--seed", type=NON_NEGATIVE, default=0, show_default=True)
@click.option("--threads", type=COUNT, default=1, show_default=True, help="torch threads.")
@click.option("--checkpoint", type=click.Path(file_okay=False), help="Folder of the resumable checkpoint.")
@click.option("--cache", type=click.Path(file_okay=False),
              help="Folder of the cost table and teacher targets (default: gideon-search-cache in the temp dir).")
def search_cmd(teacher, images, output, latency_ms, latency_mode, max_activations, max_weights, height, width, crop,
               slots, ops, widths, norm, act, desc_dim, steps, batch, augs, penalty, seed, threads, checkpoint, cache) -> None:
    """Search Gideon's body on the STM32N6 cost (Gumbel-softmax DNAS with the distillation losses)."""
    from ..zoo.search import search_architecture
    from ..zoo.search.search import SearchConfig

    space = {"slots": slots, "norm": norm, "act": act, "desc_dim": desc_dim, "height": height, "width": width}
    if ops is not None:
        space["ops"] = tuple(o.strip() for o in ops.split(",") if o.strip())
    if widths is not None:
        space["widths"] = _ints(widths, "--widths")
    from ..zoo.search.space import Space
    from .options import as_usage_error

    as_usage_error(Space, **space)
    if crop % 8 or crop > min(height, width):
        raise click.UsageError(f"--crop {crop}: a multiple of 8 within the input size {height}x{width}")
    cfg = SearchConfig(steps=steps, batch=batch, crop=crop, augs=augs, seed=seed, penalty=penalty,
                       latency_ms=latency_ms, latency_mode=latency_mode, max_activations=max_activations,
                       max_weights=max_weights, threads=threads)
    s = search_architecture(teacher, _split_dirs(images), output, space=space, config=cfg, checkpoint=checkpoint,
                            cache=cache, progress=_Bar())
    arch, est, exp = s["arch"], s["estimate"], s["expected"]
    click.echo(f"wrote {s['path']}: {', '.join(o if w is None else f'{o}/{w}' for o, w in arch.blocks)}"
               + (" (repaired to meet the limits)" if s["repaired"] else ""))
    click.echo(f"  steps {s['steps']} ({s['steps_this_run']} this run, {s['seconds_this_run']:.0f} s)")
    click.echo(f"  search's expectation: latency {exp['latency_ms']:.3f} ms, peak {exp['peak_bytes'] / 1024:.1f} KiB, "
               f"weights {exp['weights_bytes'] / 1024:.1f} KiB")
    click.echo(f"  estimate of its ONNX: latency {est['latency_ms']:.3f} ms, peak {est['peak_bytes'] / 1024:.1f} KiB, "
               f"weights {est['weights_bytes'] / 1024:.1f} KiB ({est['plan']})")
