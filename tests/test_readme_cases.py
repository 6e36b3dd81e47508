"""The README's "Multi-agent cases" snippet runs as written and prints what it says."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def test_multi_agent_cases_snippet_runs(tmp_path, monkeypatch, capsys):
    section = README.read_text().split("### Multi-agent cases", 1)[1].split("\n### ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert len(blocks) == 1, "the section has one python block"
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "README.md", "exec"), {"__name__": "readme"})
    out = capsys.readouterr().out
    assert "{'adversary_0': 8, 'agent_0': 10, 'agent_1': 10}" in out  # each learner's own observation size
    assert "[25 25 25]" in out
