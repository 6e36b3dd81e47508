"""The game diagnostics (data, critic, head, leader) against closed forms and hand counts, on tiny runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.noise import NormalActionNoise

import envs
from sb3_br import BRTD3, IPPO, ITD3, MADDPG
from sb3_br.common.callbacks import TeamEvalCallback
from sb3_br.common.game_diagnostics import KEYS, GameDiagnostics, failure_stage

SMALL = {"learning_starts": 64, "batch_size": 32, "train_freq": 1, "gradient_steps": 1, "buffer_size": 1_000,
         "action_noise": NormalActionNoise(np.zeros(1), 0.1 * np.ones(1))}


def game(n: int = 8):
    return envs.make_vec("DifferentialGame-v0", n)


def test_true_best_response_and_reward_by_hand():
    env = game()
    diag = GameDiagnostics(env.payoff, env.action_scale)
    # At a_i = 5 the narrow hill pays 10 with the other at 5; at -5 the wide hill pays 0 with the other at -5;
    # at 0: wide 0 - 25/3.75 = -6.67 beats narrow 10 - 25 = -15.
    np.testing.assert_array_equal(diag.best_response(np.array([5.0, -5.0, 0.0]), 1), [[5.0], [-5.0], [-5.0]])
    np.testing.assert_allclose(diag.true_reward(np.array([[5.0, 5.0], [-5.0, -5.0], [5.0, -5.0]])),
                               [10.0, 0.0, -100.0 / 3.75])


def _arrays(**last):
    """One evaluation's game_* row for two agents, the global peak everywhere unless overridden."""
    row = {"game_joint_action": [5.0, 5.0], "game_data_global": [0.05, 0.05], "game_q_global": [9.0, 9.0],
           "game_q_local": [0.0, 0.0], "game_head_global": [10.0, 10.0], "game_head_error": [0.0, 0.0],
           "game_leader_value": [10.0, 10.0]}
    row.update(last)
    return {k: np.asarray([v], dtype=np.float64) for k, v in row.items()}


@pytest.mark.parametrize(("last", "stage"), [
    ({}, "none"),
    ({"game_joint_action": [-5.0, -5.0], "game_data_global": [0.001, 0.05], "game_q_global": [-1.0, 9.0]}, "data"),
    ({"game_joint_action": [-5.0, -5.0], "game_q_global": [9.0, -1.0]}, "critic"),
    # Scarce data but a critic that holds the peak: the data did not fail.
    ({"game_joint_action": [-5.0, -5.0], "game_data_global": [0.001, 0.001], "game_head_global": [-20.0, 10.0]}, "head"),
    ({"game_joint_action": [-5.0, -5.0], "game_head_global": [-20.0, 10.0]}, "head"),
    ({"game_joint_action": [-5.0, -5.0], "game_head_global": [np.nan, np.nan]}, "leader"),
    ({"game_joint_action": [-5.0, -5.0]}, "leader"),
    # The team reached the basin: whatever the diagnostics say, nothing failed.
    ({"game_joint_action": [4.5, 5.2], "game_data_global": [0.0, 0.0]}, "none"),
])
def test_failure_stage_is_the_first_part_that_fails(last, stage):
    assert failure_stage(_arrays(**last), game().payoff) == stage


def test_failure_stage_needs_every_key():
    arrays = _arrays()
    del arrays["game_q_local"]
    with pytest.raises(ValueError, match="game_q_local"):
        failure_stage(arrays, game().payoff)


@pytest.mark.parametrize("team_cls", [BRTD3, ITD3, MADDPG])
def test_measures_on_a_tiny_run_match_hand_counts(team_cls):
    env = game()
    team = team_cls("MlpPolicy", env, seed=0, **SMALL)
    diag = GameDiagnostics(env.payoff, env.action_scale)
    callback = TeamEvalCallback(game(2), callback_after_eval=diag, n_eval_episodes=2, eval_freq=10, verbose=0)
    team.learn(200, callback=callback)
    arrays = diag.evaluation_arrays()
    assert set(arrays) == set(KEYS) and all(v.shape == (callback.n_evaluations, 2) for v in arrays.values())
    last = diag.measure()  # the buffers have grown since the last evaluation: measure them as they are now
    # Data: the share of buffer rows in the global basin, counted here from agent 0's rows.
    learners = [team.agents[name] for name in team.agent_names]
    size = learners[0].replay_buffer.pos
    if team_cls is BRTD3:
        joint = learners[0].replay_buffer.actions[:size].reshape(-1, 2)
    else:
        joint = np.concatenate([lr.replay_buffer.actions[:size] for lr in learners], axis=-1).reshape(-1, 2)
    share = env.payoff.in_global_basin(env.payoff.evaluate(10.0 * joint.astype(np.float64), axes=(-1,))[2]).mean()
    assert last["game_data_global"][0] == pytest.approx(share)
    # The greedy joint action: each learner's deterministic action at the constant observation, times 10.
    with th.no_grad():
        greedy = [float(lr.policy._predict(th.zeros(1, 1), deterministic=True)) * 10 for lr in learners]
    np.testing.assert_allclose(last["game_joint_action"], greedy, rtol=1e-5)
    # The critic at the peaks is agent 0's own critic read there.
    critic = learners[0].critic
    with th.no_grad():
        if team_cls is ITD3:
            q = critic.q1_forward(th.zeros(1, 1), th.full((1, 1), 0.5))
        else:
            q = critic.q1_forward(th.zeros(1, 2 if team_cls is MADDPG else 1), th.full((1, 2), 0.5))
    assert last["game_q_global"][0] == pytest.approx(float(q), rel=1e-5)
    head_defined = np.isfinite(last["game_head_global"]).all()
    assert head_defined == (team_cls is BRTD3)
    assert np.isfinite(last["game_leader_value"]).all() and (last["game_leader_value"] <= 10.0 + 1e-9).all()


def test_the_arrays_reach_evaluations_npz(tmp_path):
    env = game()
    team = ITD3("MlpPolicy", env, seed=0, **SMALL)
    diag = GameDiagnostics.for_env(env)
    assert diag is not None and GameDiagnostics.for_env(envs.make_vec("CooperativeCollection-v0", 2)) is None
    callback = TeamEvalCallback(game(2), callback_after_eval=diag, n_eval_episodes=2, eval_freq=10,
                                log_path=tmp_path, verbose=0)
    team.learn(160, callback=callback)
    with np.load(tmp_path / "evaluations.npz") as data:
        assert data["game_joint_action"].shape == (callback.n_evaluations, 2)
        assert len(data["timesteps"]) == callback.n_evaluations


def test_an_on_policy_team_records_its_greedy_joint_action_only(tmp_path):
    env = game()
    team = IPPO("MlpPolicy", env, seed=0, n_steps=8, batch_size=32, n_epochs=1)
    diag = GameDiagnostics.for_env(env, actions_only=True)
    callback = TeamEvalCallback(game(2), callback_after_eval=diag, n_eval_episodes=2, eval_freq=4,
                                log_path=tmp_path, verbose=0)
    team.learn(256, callback=callback)
    with np.load(tmp_path / "evaluations.npz") as data:
        assert [k for k in data.files if k.startswith("game_")] == ["game_joint_action"]
        joint = data["game_joint_action"]
    assert joint.shape == (callback.n_evaluations, 2) and callback.n_evaluations >= 2
    np.testing.assert_array_equal(joint, diag.evaluation_arrays()["game_joint_action"])
    # Measured now (the policy has trained since the last evaluation): each agent's own PPO, deterministic at
    # the constant observation, clipped to the box, times 10.
    with th.no_grad():
        greedy = [float(th.clamp(team.agents[name].policy._predict(th.zeros(1, 1), deterministic=True), -1, 1)) * 10
                  for name in team.agent_names]
    np.testing.assert_allclose(diag.greedy_actions()["game_joint_action"], greedy, rtol=1e-5)
    # Training moved the policy between the evaluations, so the rows are measured, not copied.
    assert not np.allclose(joint[0], joint[-1])
