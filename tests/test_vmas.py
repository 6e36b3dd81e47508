"""VMAS worlds as batched team envs (envs/vmas_env.py): protocol, bounds, seeding, errors.

Few worlds and few steps: a VMAS step costs a few milliseconds whatever the batch on the CPU.
"""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("vmas", reason="needs the 'vmas' extra: pip install 'sb3-br[vmas]'")

import torch
from extras import need
from vmas_scenarios import TwoPushers

import envs
from envs.vmas_env import SUCCESS, VmasVecEnv
from envs.vmas_parallel import VmasParallelEnv
from sb3_br.common.vec_env import MultiAgentVecEnv


def zeros(env: VmasVecEnv) -> dict[str, np.ndarray]:
    return {a: np.zeros((env.num_envs, *env.action_space(a).shape), np.float32) for a in env.possible_agents}


def test_make_vec_navigation_reset_and_step() -> None:
    vec = envs.make_vec("vmas:navigation", n_envs=3, n_agents=3, seed=0, max_steps=10)
    assert isinstance(vec, VmasVecEnv) and vec.num_envs == 3 and vec.possible_agents == ["agent_0", "agent_1", "agent_2"]
    obs, infos = vec.reset(seed=1)
    dim = vec.observation_space("agent_0").shape[0]
    assert obs["agent_2"].shape == (3, dim) and obs["agent_2"].dtype == np.float32
    assert infos["agent_0"]["success"].tolist() == [False] * 3
    obs, rewards, terms, truncs, infos = vec.step(zeros(vec))
    assert rewards["agent_1"].shape == (3,) and rewards["agent_1"].dtype == np.float32
    assert terms["agent_0"].dtype == bool and truncs["agent_0"].shape == (3,)
    assert {"terminal_observation", "success", "pos_rew", "agent_collisions"} <= set(infos["agent_0"])
    np.testing.assert_array_equal(infos["agent_0"]["terminal_observation"], obs["agent_0"])  # nobody finished
    assert infos["agent_0"]["terminal_observation"] is not obs["agent_0"]
    assert SUCCESS.keys() == {"navigation", "balance", "transport", "give_way"}


def test_truncation_and_auto_reset_keep_the_final_observation() -> None:
    # Two envs from one seed draw the same: one resets itself, the other is reset by hand.
    auto = envs.make_vec("vmas:navigation", n_envs=2, n_agents=2, seed=5, max_steps=3)
    manual = envs.make_vec("vmas:navigation", n_envs=2, n_agents=2, seed=5, max_steps=3, auto_reset=False)
    auto.reset(seed=7)
    manual.reset(seed=7)
    push = {a: np.full((2, 2), 0.5, np.float32) for a in auto.possible_agents}
    for step in range(3):
        obs, _, terms, truncs, infos = auto.step(push)
        ended, *_ = manual.step(push)
        assert not terms["agent_0"].any() and truncs["agent_0"].all() == (step == 2)
    for agent in auto.possible_agents:
        np.testing.assert_array_equal(infos[agent]["terminal_observation"], ended[agent])  # the true last observation
        assert not np.allclose(obs[agent], ended[agent])  # a new episode began
    restarted, _ = manual.reset()
    for agent in auto.possible_agents:
        np.testing.assert_array_equal(obs[agent], restarted[agent])


def test_termination_resets_only_the_finished_world() -> None:
    vec = VmasVecEnv(TwoPushers(), 3, seed=0, max_steps=100)
    vec.reset(seed=0)
    push = zeros(vec)
    push["agent_0"][0] = [0.5, 0.0]  # only world 0 moves towards x = 0.3
    for _ in range(30):
        obs, _, terms, truncs, infos = vec.step(push)
        if terms["agent_0"].any():
            break
    assert terms["agent_1"].tolist() == [True, False, False] and not truncs["agent_0"].any()
    assert infos["agent_0"]["success"].tolist() == [True, False, False]  # the scenario's own flag, kept
    final = infos["agent_0"]["terminal_observation"]
    assert final[0, 0] > 0.3 and abs(obs["agent_0"][0, 0]) <= 0.1  # world 0: ended past the line, restarted near 0
    np.testing.assert_array_equal(obs["agent_0"][1:], final[1:])  # the others go on
    team = MultiAgentVecEnv(VmasVecEnv(TwoPushers(), 2, seed=0))
    team.reset(seed=0)
    step = team.step({"agent_0": np.array([[1.0, 0.0], [0.0, 0.0]]), "agent_1": np.zeros((2, 2))})
    assert step.success.dtype == bool and step.joint_reward.shape == (2, 2)


def test_heterogeneous_observations_and_per_agent_bounds() -> None:
    vec = VmasVecEnv(TwoPushers(), 2, seed=0)
    assert vec.observation_space("agent_0").shape == (4,) and vec.observation_space("agent_1").shape == (6,)
    np.testing.assert_array_equal(vec.action_space("agent_0").high, [0.5, 0.5])  # VMAS's u_range, per agent
    np.testing.assert_array_equal(vec.action_space("agent_1").low, [-2.0, -2.0])
    team = MultiAgentVecEnv(vec)
    assert team.action_space("agent_1").high.tolist() == [1.0, 1.0]  # learners act in [-1, 1]
    obs = team.reset(seed=0)
    assert obs["agent_0"].shape == (2, 4) and obs["agent_1"].shape == (2, 6)
    team.step({"agent_0": np.array([[1.0, -1.0], [0.0, 0.5]]), "agent_1": np.array([[1.0, -1.0], [-1.0, 0.0]])})
    u0 = vec.scenario.world.agents[0].action.u.numpy()
    u1 = vec.scenario.world.agents[1].action.u.numpy()
    np.testing.assert_allclose(u0, [[0.5, -0.5], [0.0, 0.25]])  # the team's mapping to [-u_range, u_range]
    np.testing.assert_allclose(u1, [[2.0, -2.0], [-2.0, 0.0]])


def test_seeding_is_reproducible_and_the_stream_is_the_envs_own() -> None:
    def rollout(seed: int, meddle: bool = False) -> list[np.ndarray]:
        vec = envs.make_vec("vmas:navigation", n_envs=2, n_agents=2, seed=seed, max_steps=4)
        obs, _ = vec.reset(seed=seed)
        out = [obs["agent_0"]]
        for _ in range(9):  # two automatic resets
            if meddle:  # another VMAS env and the global generators draw in between
                envs.make_vec("vmas:navigation", n_envs=2, n_agents=2, seed=99).reset()
                torch.rand(10)
                np.random.rand(10)
            obs, *_ = vec.step(zeros(vec))
            out.append(obs["agent_0"])
        return out

    first, again, meddled, other = rollout(3), rollout(3), rollout(3, meddle=True), rollout(4)
    for a, b, c in zip(first, again, meddled):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    assert not np.allclose(first[0], other[0])
    state = torch.random.get_rng_state()
    envs.make_vec("vmas:navigation", n_envs=2, n_agents=2, seed=1).reset(seed=2)
    assert torch.equal(state, torch.random.get_rng_state())  # the learners' generator is untouched


def test_one_seed_per_world() -> None:
    vec = envs.make_vec("vmas:navigation", n_envs=3, n_agents=2, seed=0)
    obs, _ = vec.reset(seed=[10, 11, 12])
    alone = envs.make_vec("vmas:navigation", n_envs=1, n_agents=2, seed=0)
    single, _ = alone.reset(seed=[11])
    np.testing.assert_array_equal(obs["agent_1"][1], single["agent_1"][0])  # world 1 from seed 11 alone
    with pytest.raises(ValueError, match=r"one seed per world \(3\), got 2"):
        vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="non-negative integer"):
        vec.reset(seed=-1)


def test_parallel_env_of_one_world() -> None:
    env = envs.make("vmas:navigation", n_agents=2, max_steps=3)
    assert isinstance(env, VmasParallelEnv) and env.max_cycles == 3
    obs, _ = env.reset(seed=0)
    assert obs["agent_0"].shape == env.observation_space("agent_0").shape
    for _ in range(3):
        obs, rewards, _, truncs, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert env.agents == [] and truncs == {"agent_0": True, "agent_1": True}
    assert isinstance(rewards["agent_0"], float) and isinstance(infos["agent_0"]["success"], bool)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({a: np.zeros(2) for a in env.possible_agents})
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    from pettingzoo.test import parallel_api_test

    parallel_api_test(envs.make("vmas:navigation", n_agents=2), num_cycles=12)  # sets max_cycles = 12


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda: envs.make_vec("vmas:navigatoin", 2), r"unknown VMAS scenario 'navigatoin'; did you mean 'navigation'"),
        (lambda: envs.make_vec("vmas:navigation", 2, continuous_actions=False), r"continuous actions"),
        (lambda: envs.make_vec("vmas:navigation", 2, n_agents=0), r"n_agents must be a positive integer"),
        (lambda: envs.make_vec("vmas:navigation", 2, lidar_rnage=0.3), r"lidar_rnage.*not used by the scenario"),
        (lambda: envs.make_vec("vmas:give_way", 2, n_agents=3), r"'give_way'.*n_agents"),
        (lambda: envs.make_vec("vmas:navigation", 2, max_steps=0), r"max_steps must be a positive integer"),
        (lambda: envs.make_vec("vmas:navigation", 2, dict_spaces=True), r"set by the adapter"),
        (lambda: envs.make_vec("vmas:navigation", 0), r"n_envs \(num_envs\) must be a positive integer"),
    ],
)
def test_clear_errors(call, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        call()


def test_bad_actions_name_the_agent() -> None:
    vec = VmasVecEnv(TwoPushers(), 2, seed=0)
    with pytest.raises(RuntimeError, match="before reset"):
        vec.step(zeros(vec))
    vec.reset(seed=0)
    bad = zeros(vec)
    bad["agent_0"][1, 0] = 0.6  # beyond u_range 0.5
    with pytest.raises(ValueError, match=r"action of agent_0 is outside its bounds"):
        vec.step(bad)
    with pytest.raises(ValueError, match=r"action of agent_1 must have shape \(2, 2\)"):
        vec.step({**zeros(vec), "agent_1": np.zeros(2)})
    with pytest.raises(ValueError, match=r"missing \['agent_1'\]"):
        vec.step({"agent_0": np.zeros((2, 2))})


def test_missing_vmas_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "vmas", None)  # import vmas fails
    with pytest.raises(ImportError, match=r'pip install "sb3-br\[vmas\]"'):
        envs.make_vec("vmas:navigation", 2)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_device_passes_through() -> None:
    from sb3_br import BRTD3

    vec = envs.make_vec("vmas:navigation", n_envs=16, n_agents=3, seed=0, device="cuda", max_steps=20)
    assert vec.scenario.world.agents[0].state.pos.device.type == "cuda"
    obs, _ = vec.reset(seed=0)
    assert isinstance(obs["agent_0"], np.ndarray)  # numpy at the boundary
    model = BRTD3("MlpPolicy", vec, seed=0, device="cuda", learning_starts=64, batch_size=32, train_freq=4)
    model.learn(320)
    assert next(model.agents["agent_0"].actor.parameters()).device.type == "cuda"


def test_pyglet_draws_in_a_process_that_imported_sphinx() -> None:
    """pyglet takes a process with ``sphinx`` imported for its own doc build and gives abstract display
    classes (every VMAS frame then fails): the adapter imports it with Sphinx out of sight, and sets a
    pyglet that already took the doc mode back. Each case in a fresh interpreter (pyglet's choice is
    made once per process)."""
    probe = ("import sys, sphinx.application{pre}\n"
             "from envs.vmas_env import import_pyglet_for_rendering\n"
             "import_pyglet_for_rendering()\n"
             "import pyglet.canvas, pyglet.canvas.base\n"
             "assert 'sphinx' in sys.modules\n"
             "print(pyglet.canvas.Display is not pyglet.canvas.base.Display)\n")
    need("sphinx", "docs")
    root = pathlib.Path(__file__).resolve().parents[1]
    for pre in ("", "; import pyglet"):  # pyglet not yet imported; imported after Sphinx (doc mode)
        done = subprocess.run([sys.executable, "-c", probe.format(pre=pre)], capture_output=True, text=True,
                              timeout=120, cwd=root)
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == "True", (pre, done.stdout)
    # A pyglet whose window module loaded in doc mode cannot be set back: one line that says why.
    done = subprocess.run([sys.executable, "-c", probe.format(pre="; import pyglet.window")], capture_output=True,
                          text=True, timeout=120, cwd=root)
    assert done.returncode != 0 and "pyglet was imported after Sphinx" in done.stderr.strip().splitlines()[-1]
