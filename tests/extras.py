"""Optional extras in tests: a test module that needs one skips, naming the extra, when it is not
installed (instead of failing at collection with an ``ImportError``)."""

from __future__ import annotations

from types import ModuleType

import pytest


def need(module: str, extra: str) -> ModuleType:
    """``module``, or skip the calling test module saying which extra of sb3-br brings it.

    :param module: the import name (``"onnx"``, ``"ray"``, ``"optuna"``, ``"mpe2"``)
    :param extra: the extra of ``pyproject.toml`` that installs it (``"export"``, ``"ray"``, ``"tune"``, ``"mpe"``)
    """
    return pytest.importorskip(module, reason=f"needs the '{extra}' extra: pip install 'sb3-br[{extra}]'")
