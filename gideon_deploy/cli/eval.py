"""`gideon-deploy eval MODEL (--hpatches DIR | --pairs DIR | --synthetic IMAGES...) [options]`."""
from __future__ import annotations

import json
from pathlib import Path

import click

from ..errors import BadInputError
from ..fileio import check_output_path, write_atomically
from .options import COUNT, NON_NEGATIVE, THRESHOLD, input_shape_option, parse_input_shapes


@click.command("eval")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--hpatches", type=click.Path(file_okay=False), help="HPatches sequences folder (i_*/v_*).")
@click.option("--pairs", type=click.Path(file_okay=False), help="Folders of 1.png, k.png and H_1_k.")
@click.option("--synthetic", type=click.Path(), multiple=True,
              help="Photos (a folder or file; repeatable) for seeded synthetic pairs.")
@click.option("--seed", type=NON_NEGATIVE, default=0, show_default=True, help="Seed of the synthetic pairs.")
@click.option("--limit", type=COUNT, help="--synthetic: use N photos evenly spaced in path order.")
@click.option("--warps", type=COUNT, default=1, show_default=True,
              help="--synthetic: changed images per photo and kind (an illumination and a viewpoint sequence).")
@click.option("--bootstrap-seed", type=NON_NEGATIVE, default=0, show_default=True,
              help="Seed of the bootstrapped 95 % intervals.")
@click.option("--int8", "int8", metavar="QDQ_OR_CALIB",
              help="The int8 row: a QDQ .onnx, or a folder of calibration images to quantize with.")
@click.option("--threshold", type=THRESHOLD, default="adaptive", show_default=True,
              help="Detection threshold: 0.005, 0.1, 0.3 (or any in [0, 1]) or adaptive.")
@click.option("--ort-int8", is_flag=True, help="Add onnxruntime's quantize_static (QDQ, per-channel MinMax) row.")
@click.option("--calib", type=click.Path(file_okay=False),
              help="Calibration photos for --ort-int8 (default: the --int8 folder, else the bundled photos).")
@click.option("--noise-floor", is_flag=True,
              help="Add a float32 row on inputs moved by one grey level (seeded): the change and agreement "
                   "an imperceptible input noise gives, to read the int8 row's against.")
@click.option("--no-orb", is_flag=True, help="Leave out the ORB baseline row.")
@click.option("--heatmap-output", help="Name of the detector output (default: detected).")
@click.option("--desc-output", help="Name of the descriptor output (default: detected).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False), help="Write the results as JSON.")
@click.option("--per-pair", is_flag=True, help="Include every pair's figures in the JSON.")
@input_shape_option
def eval_cmd(model: str, hpatches, pairs, synthetic, seed: int, limit, warps: int, bootstrap_seed: int, int8,
             threshold: str, ort_int8: bool, calib, noise_floor: bool, no_orb: bool, heatmap_output, desc_output,
             json_path, per_pair: bool, input_shapes) -> None:
    """The HPatches figures (Rep, MMA, MS, Cor per kind, 95 % intervals) for MODEL, float32 against int8."""
    from ..eval.evaluate import evaluate, format_table, load_dataset

    if not Path(model).is_file():
        raise BadInputError(f"{model}: no such model file")
    if json_path:
        check_output_path(json_path, "--json")
    dataset = load_dataset(hpatches, pairs, list(synthetic) or None, seed, limit, warps)
    result = evaluate(model, dataset, int8=int8, threshold=threshold, ort_int8=ort_int8,
                      orb=not no_orb, calib=calib, input_shapes=parse_input_shapes(input_shapes),
                      heatmap_output=heatmap_output, desc_output=desc_output, details=per_pair,
                      bootstrap_seed=bootstrap_seed, noise_floor=noise_floor,
                      progress=lambda msg: click.echo(f"running {msg} ...", err=True))
    click.echo(format_table(result))
    if json_path:
        write_atomically(json_path, json.dumps(result, indent=2, sort_keys=True) + "\n", "--json")
        click.echo(f"wrote {json_path}")


def register(group: click.Group) -> None:
    group.add_command(eval_cmd)
