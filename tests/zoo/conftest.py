"""Fixtures shared by the zoo tests."""
from __future__ import annotations

import shutil

import pytest

from tests.conftest import IMAGES


@pytest.fixture(scope="module")
def photos(shared, tmp_path_factory):
    """Three shared calibration photos in a folder of their own (a tiny --images folder)."""
    d = tmp_path_factory.mktemp("photos")
    for name in ("brick.png", "camera.png", "coins.png"):
        shutil.copy(IMAGES / "calib" / name, d / name)
    return d
