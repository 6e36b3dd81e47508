"""Without an optional extra: its test modules skip naming it, and ``export`` says what to install."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest
from team_helpers import TINY, make_env
from zoo_helpers import ROOT, call_main, cli_env

from sb3_br import BRTD3

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _blocked(tmp_path: pathlib.Path, *modules: str) -> dict[str, str]:
    """A subprocess environment in which ``modules`` are not installed (packages that raise
    ``ModuleNotFoundError`` on import shadow the real ones)."""
    for module in modules:
        (tmp_path / module).mkdir()
        (tmp_path / module / "__init__.py").write_text(f"raise ModuleNotFoundError({'No module named ' + repr(module)!r})\n")
    env = cli_env()
    env["PYTHONPATH"] = f"{tmp_path}:{env['PYTHONPATH']}"
    return env


def test_modules_of_a_missing_extra_skip_naming_it(tmp_path: pathlib.Path) -> None:
    files = ["tests/test_export.py", "tests/test_learner_ray.py", "tests/test_ray_grid.py"]
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "--co", "-rs", "-p", "no:cacheprovider", *files],
                          cwd=ROOT, env=_blocked(tmp_path, "onnx", "ray"), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 5, proc.stdout + proc.stderr  # 5: nothing collected, and no collection error
    assert "error" not in proc.stdout.lower()
    # The skip is reported at need()'s line in tests/extras.py, whatever that line is.
    assert re.search(r"SKIPPED \[1\] tests/extras.py:\d+: needs the 'export' extra: pip install 'sb3-br\[export\]'",
                     proc.stdout), proc.stdout
    assert re.search(r"SKIPPED \[2\] tests/extras.py:\d+: needs the 'ray' extra: pip install 'sb3-br\[ray\]'",
                     proc.stdout), proc.stdout


def test_export_without_onnx_is_one_line_naming_the_extra(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str],
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = call_main(["train", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "-n", "10", "--seed", "0",
                              "--eval-freq", "-1", "--verbose", "0", "--env-kwargs", "n_agents:2", "max_cycles:5",
                              "-params", "learning_starts:5", "batch_size:4"], capsys)
    assert code == 0, err
    monkeypatch.setitem(sys.modules, "onnx", None)  # import onnx now fails as when it is not installed
    code, _, err = call_main(["export", "--algo", "br_td3", "--env", "CooperativeCollection-v0", "-o", "deploy"], capsys)
    assert code == 2
    assert err.strip().splitlines() == [
        "sb3-br export: error: exporting to ONNX needs the onnx package, which is not installed: pip install 'sb3-br[export]'"
    ]
    assert not (tmp_path / "deploy").exists()
    with pytest.raises(ImportError, match=r"pip install 'sb3-br\[export\]'"):
        BRTD3("MlpPolicy", make_env("single"), seed=0, **TINY).export(tmp_path / "api")
