"""Where the shipped data lives: templates/, targets/ and the shared material.

In a source checkout they sit at the top of the repository; in an installed
wheel they are package data (gideon_deploy._templates, gideon_deploy._targets).
This is the one function that resolves them.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent


def _data_dir(top: str, package: str) -> Path:
    local = _REPO / top
    if local.is_dir():
        return local
    return Path(str(resources.files(package)))


def templates_dir() -> Path:
    return _data_dir("templates", "gideon_deploy._templates")


def targets_dir() -> Path:
    return _data_dir("targets", "gideon_deploy._targets")


def shared_dir() -> Path:
    """The read-only shared material (models, images, benchmarks); GIDEON_SHARED overrides."""
    env = os.environ.get("GIDEON_SHARED")
    return Path(env) if env else _REPO.parent / "shared"
