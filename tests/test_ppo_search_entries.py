"""The on-policy zoo entries of the benchmark settings hold their MAPPO search's best trial
(tools/ppo_search_entries.py), the same in ippo.yml, mappo.yml and ppo_supersuit.yml."""

from __future__ import annotations

import importlib.util
import pathlib

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("ppo_search_entries", ROOT / "tools" / "ppo_search_entries.py")
tool = importlib.util.module_from_spec(spec)
spec.loader.exec_module(tool)


def test_every_benchmark_entry_holds_its_searchs_best_trial(capsys):
    assert tool.main(["--check"]) == 0, capsys.readouterr().out
    assert "no finished search journal" not in capsys.readouterr().out  # every setting was searched


@pytest.mark.parametrize("env_key", tool.SETTINGS)
def test_the_three_files_train_with_the_same_learner_settings(env_key):
    from sb3_br.zoo.config import load_run_config

    learner = {algo: {k: load_run_config(algo, env_key).hyperparams.get(k) for k in tool.KEYS}
               for algo in ("ippo", "mappo", "ppo_supersuit")}
    assert learner["ippo"] == learner["mappo"] == learner["ppo_supersuit"]
    assert all(v is not None for v in learner["mappo"].values())


def test_rewrite_replaces_the_hand_chosen_keys_and_keeps_the_rest():
    text = ("A-v0: &a\n  n_timesteps: 10\n  n_steps: 125\n  batch_size: 250\n  gamma: 0.95\n\n"
            "B-v0:\n  <<: *a\n  env_kwargs:\n    x: 1\n\n# trailing\n")
    block = tool.entry_block("B-v0", 3, 1.5, {k: 1 for k in tool.KEYS})
    out = tool.rewrite(tool.rewrite(text, "B-v0", block), "B-v0", block)  # twice: the same text
    parsed = yaml.safe_load(out)
    assert parsed["B-v0"]["env_kwargs"] == {"x": 1} and parsed["B-v0"]["gamma"] == 1
    assert parsed["A-v0"] == {"n_timesteps": 10, "n_steps": 125, "batch_size": 250, "gamma": 0.95}
    assert out.count("trial 3 (team reward 1.5)") == 1 and out.endswith("# trailing\n")


def test_the_docs_show_the_searches_as_the_journals_hold_them(capsys):
    assert tool.main(["--table"]) == 0
    table = capsys.readouterr().out.strip()
    page = (ROOT / "docs" / "modules" / "mappo.md").read_text()
    assert table in page, "docs/modules/mappo.md: paste tools/ppo_search_entries.py --table under its search section"
