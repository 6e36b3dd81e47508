"""rgb_array rendering (numpy only) and the GIF helpers of ``envs.render``."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

import envs
from envs import render
from envs.raster import AGENT_COLOURS, GOAL_DONE, GOAL_OPEN


def _pixel(world_xy: tuple[float, float], size: int = 300, half_view: float = 1.2) -> tuple[int, int]:
    """(row, col) of a world point in a frame (VIEW_MARGIN 1.2 around the default arena)."""
    scale = size / (2 * half_view)
    return int((half_view - world_xy[1]) * scale), int((world_xy[0] + half_view) * scale)


def test_frame_shows_agents_and_goal_state() -> None:
    goals = [(0.5, 0.5), (-0.5, -0.5)]
    env = envs.make("CooperativeCollection-v0", n_agents=2, static_goals=True, goals=goals, render_mode="rgb_array")
    env.reset(seed=0)
    env.set_state(positions=[(0.5, 0.5), (0.0, -0.8)])
    before = env.render()
    assert before.shape == (300, 300, 3) and before.dtype == np.uint8
    np.testing.assert_array_equal(before[_pixel((-0.5, -0.5))], GOAL_OPEN)
    np.testing.assert_array_equal(before[_pixel((0.0, -0.8))], AGENT_COLOURS[1])
    env.step({a: np.zeros(2) for a in env.agents})  # agent_0 sits on goal 0: visited
    env.set_state(positions=[(0.0, 0.8), (0.0, -0.8)], visited=[True, False])
    after = env.render()
    np.testing.assert_array_equal(after[_pixel((0.5, 0.5))], GOAL_DONE)
    np.testing.assert_array_equal(after[_pixel((-0.5, -0.5))], GOAL_OPEN)
    np.testing.assert_array_equal(after[_pixel((0.0, 0.8))], AGENT_COLOURS[0])


def test_render_without_mode_warns_and_returns_none() -> None:
    env = envs.make("CooperativeNavigation-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None


def test_rollout_frames_and_save_gif(tmp_path: Path) -> None:
    env = envs.make("CooperativeCollection-v0", max_cycles=6, render_mode="rgb_array")
    frames = render.rollout_frames(env, seed=1)
    assert len(frames) == 7  # the start and one per step
    calls = []

    def still(obs: dict) -> dict:
        calls.append(sorted(obs))
        return {a: np.zeros(2, dtype=np.float32) for a in obs}

    frames_still = render.rollout_frames(env, still, seed=1, max_steps=3)
    assert len(frames_still) == 4 and calls[0] == ["agent_0", "agent_1", "agent_2"]
    np.testing.assert_array_equal(frames_still[0], frames_still[-1])  # at rest with zero force: nothing moves
    path = render.save_gif(frames, tmp_path / "sub" / "ep.gif", fps=10)
    read = imageio.mimread(path)
    assert len(read) >= 2 and read[0].shape[:2] == (300, 300)
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        render.rollout_frames(envs.make("CooperativeCollection-v0"))
    with pytest.raises(ValueError, match="at least one frame"):
        render.save_gif([], tmp_path / "empty.gif")


def test_gif_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "episode.gif"
    argv = [
        "--env",
        "CooperativeNavigation-v0",
        "--out",
        str(out),
        "--n-agents",
        "2",
        "--max-cycles",
        "5",
        "--static-goals",
    ]
    render.main(argv)
    assert out.stat().st_size > 0 and "6 frames" in capsys.readouterr().out
