"""Writing output files: checked before the work starts, written atomically.

Every command that writes a file goes through ``write_atomically``: a temporary
file in the destination folder, flushed to disk, given a normal file mode, then
renamed over the destination, so a failure never leaves a half-written file.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .errors import BadInputError


def check_output_path(path: str | Path, option: str = "-o") -> Path:
    """The output path, if a file can be written there (call it before the work starts)."""
    path = Path(path)
    if path.is_dir():
        raise BadInputError(f"{option} {path} is a folder; give a file name such as {path / 'out.onnx'}")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise BadInputError(f"{option} {path}: the folder {folder} does not exist (create it first)")
    return path


def write_atomically(path: str | Path, data: bytes | str, option: str = "-o") -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = check_output_path(path, option)
    payload = data.encode() if isinstance(data, str) else data
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise BadInputError(f"{option} {path}: cannot write it ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(payload)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it 0600; give it a normal file's mode
        os.replace(tmp, path)
    except OSError as exc:
        raise BadInputError(f"{option} {path}: cannot write it ({exc.strerror})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
