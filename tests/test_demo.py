"""The README's main job runs end to end (at a tiny budget) and writes what it promises."""

from __future__ import annotations

import numpy as np

from sb3_br.demo import main


def test_demo_writes_curve_gif_and_model(tmp_path, capsys):
    results = main(["--timesteps", "1600", "--eval-episodes", "4", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "trained team" in out and "random team" in out
    for name in ("learning_curve.png", "trained_team.gif", "br_td3_team.zip", "evaluations.npz"):
        assert (tmp_path / name).stat().st_size > 0, name
    evaluations = np.load(tmp_path / "evaluations.npz")
    assert len(evaluations["timesteps"]) == 10  # ten evaluations over the run
    assert len(results["trained"].successes) == len(results["random"].successes) == 4
