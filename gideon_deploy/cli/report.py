"""`gideon-deploy report BUILD`: write BUILD/report.html (parse and print only)."""
from __future__ import annotations

import click

from ..report import write_report


@click.command("report")
@click.argument("build", type=click.Path())
@click.option("--target", "target_name", default=None,
              help="Target name or .toml (default: the one named in BUILD/plan.json).")
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Where to write the page (default: BUILD/report.html).")
def report_cmd(build, target_name, output) -> None:
    """Write one self-contained HTML page about BUILD: summary, memory, latency, SQNR, memory map."""
    path = write_report(build, target_name, output)
    click.echo(f"wrote {path}")


def register(group: click.Group) -> None:
    group.add_command(report_cmd)
