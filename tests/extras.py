"""Optional extras in tests: a test module that needs one skips, naming the extra, when it is not
installed (instead of failing at collection with an ``ImportError``)."""

from __future__ import annotations

import ctypes.util
import os
from types import ModuleType

import pytest


def need(module: str, extra: str) -> ModuleType:
    """``module``, or skip the calling test module saying which extra of sb3-br brings it.

    :param module: the import name (``"onnx"``, ``"ray"``, ``"optuna"``, ``"mpe2"``)
    :param extra: the extra of ``pyproject.toml`` that installs it (``"export"``, ``"ray"``, ``"tune"``, ``"mpe"``)
    """
    return pytest.importorskip(module, reason=f"needs the '{extra}' extra: pip install 'sb3-br[{extra}]'")


def skip_unless_vmas_can_render() -> None:
    """Skip the calling test where VMAS's renderer (pyglet) has nothing to draw with: no display and no
    EGL library. Where either exists, a failed render is a failure, not a skip."""
    if not os.environ.get("DISPLAY") and ctypes.util.find_library("EGL") is None:
        pytest.skip("VMAS renders through pyglet, which needs a display or EGL (libEGL); this machine has neither")
