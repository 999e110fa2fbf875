"""Command-line entry point. Parses options and prints; the work happens elsewhere.

Each command group lives in its own module below and is added to ``main`` in the
explicit list at the end of this file.
"""
from __future__ import annotations

import os
import sys
import traceback

import click

from .. import __version__
from ..errors import EXIT_INTERNAL, GideonError


class _Main(click.Group):
    """Maps GideonError to its exit code with a one-line message; anything else is a bug."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except GideonError as exc:
            click.echo(f"error: {exc.message}", err=True)
            sys.exit(exc.exit_code)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)
        except Exception as exc:  # noqa: BLE001 - the last line of defence
            if os.environ.get("GIDEON_DEBUG"):
                traceback.print_exc()
            click.echo(f"internal error: {type(exc).__name__}: {exc} "
                       "(a bug in gideon-deploy; rerun with GIDEON_DEBUG=1 for the traceback)", err=True)
            sys.exit(EXIT_INTERNAL)


@click.group(cls=_Main, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="gideon-deploy")
def main() -> None:
    """gideon-deploy: compile ONNX keypoint networks to int8 C for the STM32N6."""


# Command modules, in the order `--help` lists them. Each defines `register(main)`.
from . import _commands  # noqa: E402

_commands.register_all(main)
