"""`gideon-deploy quantize MODEL --calib DATA -o OUT.qdq.onnx`: int8 post-training quantization."""
from __future__ import annotations

import click

from ..quant.api import quantize_file
from ..quant.observers import MODEL_OBSERVER, OBSERVERS
from ..quant.report import format_report
from .options import COUNT, FINITE, NON_NEGATIVE, input_shape_option, parse_input_shapes


@click.command("quantize")
@click.argument("model", type=click.Path(dir_okay=False))
@click.option("--calib", "calib", type=click.Path(), default=None,
              help="Calibration data: a folder of images (png/ppm/pgm/bmp; jpg with the eval extra) or "
                   ".npy/.npz arrays (default: the 34 real photos bundled with gideon-deploy).")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="The QDQ ONNX to write.")
@click.option("--observer", type=click.Choice((MODEL_OBSERVER,) + OBSERVERS), default=MODEL_OBSERVER,
              show_default=True,
              help="How activation ranges are chosen; model (default): the ONNX metadata quant_observer if the model "
                   "names one (the bundled Gideon: percentile), else minmax.")
@click.option("--samples", type=COUNT, default=None, help="Calibration samples (the folder repeats if needed).")
@click.option("--report", "report_path", type=click.Path(dir_okay=False), default=None,
              help="Write the quantization report as JSON.")
@click.option("--report-samples", type=NON_NEGATIVE, default=8, show_default=True,
              help="Calibration inputs the SQNR report is measured on.")
@click.option("--sqnr-threshold", type=FINITE, default=20.0, show_default=True,
              help="Name the ops whose output SQNR (dB) is under this.")
@click.option("--fixed-nonlinear", is_flag=True,
              help="TFLite's fixed output grids for Sigmoid/Softmax (1/256) and Tanh/L2Norm (1/128).")
@click.option("--quiet", is_flag=True, help="No progress bar.")
@input_shape_option
def quantize(model, calib, output, observer, samples, report_path, report_samples, sqnr_threshold,
             fixed_nonlinear, quiet, input_shapes) -> None:
    """Calibrate MODEL (float ONNX), quantize it to int8 and write a QDQ ONNX and a report."""
    report = quantize_file(model, output, calib, observer=observer, samples=samples, quiet=quiet,
                           input_shapes=parse_input_shapes(input_shapes), report_samples=report_samples,
                           report_path=report_path, sqnr_threshold_db=sqnr_threshold,
                           fixed_nonlinear=fixed_nonlinear)
    click.echo(f"calibration: {report['samples']} samples from {report['calibration_source']}, "
               f"{report['calibration_seconds']:.1f} s")
    click.echo(format_report(report), nl=False)
    click.echo(f"wrote {output}" + (f" and {report_path}" if report_path else ""))


def register(group: click.Group) -> None:
    group.add_command(quantize)
