"""The explicit list of command modules; each module's register(group) adds its commands."""
from __future__ import annotations

import importlib

import click

MODULES = [
    "plan",
    "zoo",
    "fold",
    "eval",
    "inspect",
    "run",
    "quantize",
    "compile",
    "codegen",
    "estimate",
    "report",
]


def register_all(group: click.Group) -> None:
    for name in MODULES:
        importlib.import_module(f"{__package__}.{name}").register(group)
