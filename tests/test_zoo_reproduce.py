"""``sb3-br reproduce``: the grid at a tiny budget, Table 1 and Figure 3, and resuming."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest
from zoo_helpers import call_main, run_cli

from sb3_br.zoo.reproduce import PAPER_TABLE1

ALGOS = ["br_td3-d", "br_sac-n"]
# 200 steps (budget 0.0002 of 1,000,000) of 10-step episodes, an evaluation every 2nd episode.
GRID = ["reproduce", "-f", "out", "--algos", *ALGOS, "--seeds", "0", "1", "--budget", "0.0002",
        "--env-kwargs", "max_cycles:10", "--eval-env-kwargs", "max_cycles:10",
        "-params", "learning_starts:40", "batch_size:32", "buffer_size:500", "gradient_steps:1", "eval_every_episodes:2"]
SETTINGS = {"random": "CooperativeCollection-v0", "static": "CooperativeCollectionStatic-v0"}


def _runs(out: pathlib.Path) -> list[pathlib.Path]:
    return sorted(p.parent for p in out.glob("runs/*/*/seed_*/done.json"))


@pytest.mark.slow
def test_reproduce_writes_table1_and_figure3_then_resumes(tmp_path: pathlib.Path, capsys, monkeypatch):
    proc = run_cli([*GRID, "--n-jobs", "2"], tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "out"
    runs = _runs(out)
    assert len(runs) == 2 * 2 * 2  # algorithms x goal settings x seeds
    records = {p: json.loads((p / "done.json").read_text()) for p in runs}
    for path, record in records.items():
        assert record["num_timesteps"] == 200 and record["n_evaluations"] == 10
        assert record["settings"]["hyperparams"]["n_timesteps"] == 200
        with np.load(path / "evaluations.npz") as ev:
            assert ev["results"].shape == (10, 1, 3) and int(ev["d_ev"][-1]) == record["d_ev"]

    table = (out / "table1.md").read_text()
    for setting in SETTINGS:
        for metric in ("r(2)", "d_ev", "d_ex"):
            assert f"| {setting} | {metric} |" in table
    assert "| goals | metric | br-TD3-d | br-SAC-n |" in table
    # The paper's numbers beside the measured ones, and the measured d_ex is the sum over seeds.
    (mean, std), _, d_ex = PAPER_TABLE1["static"]["br-TD3-d"]
    assert f"({mean:.2f} ± {std:.2f})".replace("-", "−") in table and f"({d_ex})" in table
    static_td3 = [r for p, r in records.items() if "br_td3-d" in p.parts and SETTINGS["static"] in p.parts]
    d_ex_row = next(line for line in table.splitlines() if line.startswith("| static | d_ex |"))
    assert d_ex_row.split("|")[3].strip() == f"{sum(r['d_ex'] for r in static_td3)} ({d_ex})"
    figure = (out / "figure3.png").read_bytes()
    assert figure[:8] == b"\x89PNG\r\n\x1a\n" and len(figure) > 10_000
    assert "window shrunk from 31 to 9" in proc.stdout  # 10 evaluations per run: the figure says so

    # An interrupted grid: one run lost its completion mark (and half its files). A second call
    # skips the seven finished runs, reruns that one, and rewrites the table.
    lost = runs[0]
    (lost / "done.json").unlink()
    (lost / "evaluations.npz").unlink()
    untouched = {p: (p / "evaluations.npz").stat().st_mtime_ns for p in runs[1:]}
    monkeypatch.chdir(tmp_path)
    code, stdout, err = call_main(GRID, capsys)
    assert code == 0, err
    assert "8 runs (7 finished, skipped; 1 to run" in stdout
    assert len(_runs(out)) == 8
    assert {p: (p / "evaluations.npz").stat().st_mtime_ns for p in runs[1:]} == untouched
    assert json.loads((lost / "done.json").read_text())["n_evaluations"] == 10

    # Other settings in the same folder are refused, not mixed in.
    code, _, err = call_main([*GRID, "--budget", "0.0003"], capsys)
    assert code == 2 and "was made with other settings" in err
