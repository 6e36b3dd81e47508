"""Helpers every family may import: the default network size and atomic file writes."""

from __future__ import annotations

import os
import pathlib
import tempfile
from collections.abc import Callable
from typing import IO

DEFAULT_NET_ARCH = [64, 64]  # Table A3: (64, 64) hidden layers for every network


def atomic_write(path: str | os.PathLike, write: Callable[[IO[bytes]], None]) -> pathlib.Path:
    """Call ``write(file)`` on a temporary file, then move it over ``path`` in one step.

    An interrupted write leaves the previous file intact, so a crash mid-run never breaks a
    checkpoint, a log or a figure.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise
    return path
