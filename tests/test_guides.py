"""The guides' snippets run as written and print what the guides say they print."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from stable_baselines3 import TD3

pytestmark = pytest.mark.usefixtures("one_torch_thread")

GUIDES = Path(__file__).resolve().parents[1] / "docs" / "guides"


def run_snippet(page: str) -> dict:
    """Execute the one python block of ``docs/guides/{page}.md``; its globals after the run."""
    path = GUIDES / f"{page}.md"
    blocks = re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)
    assert len(blocks) == 1, f"{path.name} has one python block"
    namespace = {"__name__": "guide"}
    exec(compile(blocks[0], str(path), "exec"), namespace)
    return namespace


def test_multi_agent_cases_snippet_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    run_snippet("multi_agent")
    out = capsys.readouterr().out
    assert "{'adversary_0': 8, 'agent_0': 10, 'agent_1': 10}" in out  # each learner's own observation size
    assert "[25 25 25]" in out


def test_competitive_snippet_runs(capsys):
    run_snippet("competitive")
    out = capsys.readouterr().out
    assert "('general_sum', 'general_sum', 'general_sum')" in out and "\n3\n" in out


def test_team_snippet_builds_the_team_it_describes():
    model = run_snippet("team")["model"]
    assert model.n_envs == 16 and model.agent_names == ["agent_0", "agent_1", "agent_2"]
    assert isinstance(model.agents["agent_0"], TD3)
    assert model.agents["agent_1"].learning_rate == 3e-4 and model.agents["agent_0"].learning_rate == 1e-3
    noises = [learner.action_noise for learner in model.agents.values()]
    assert noises[0] is not noises[1]  # each agent its own noise process
