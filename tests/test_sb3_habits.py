"""The team keeps SB3's habits: seeding once per model, noise on warm-up actions, the caller's
arguments left alone, the callback before the store, and ``d_ex`` counted once."""

from __future__ import annotations

import pickle
from typing import Any, ClassVar

import numpy as np
import pytest
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from team_helpers import TINY, make_env
from toy_team_env import ToyTeamEnv

from sb3_br import BRSAC, BRTD3, ISAC, ITD3, MADDPG, MASAC, TeamAlgorithm, TeamEvalCallback
from sb3_br.common.utils import DEFAULT_NET_ARCH

pytestmark = pytest.mark.usefixtures("one_torch_thread")
COLLECT = {**TINY, "learning_starts": 10_000}  # learn() only acts and stores


class StartsOfLearn(BaseCallback):
    """Keeps the observations each learn() starts from, and stops after ``stop_at`` calls if given."""

    def __init__(self, starts: list[dict[str, np.ndarray]], stop_at: int | None = None) -> None:
        super().__init__()
        self.starts, self.stop_at = starts, stop_at

    def _on_training_start(self) -> None:
        self.starts.append({name: obs.copy() for name, obs in self.model._last_obs.items()})

    def _on_step(self) -> bool:
        return self.stop_at is None or self.n_calls < self.stop_at


def starts_of(model: Any, n_learns: int, steps: int = 10) -> list[dict[str, np.ndarray]]:
    starts: list[dict[str, np.ndarray]] = []
    for _ in range(n_learns):
        model.learn(steps, callback=StartsOfLearn(starts))
    return starts


def same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("env_kind", ["single", "batched"])
def test_the_env_is_seeded_once_per_model(env_kind, tmp_path):
    model = BRTD3("MlpPolicy", make_env(env_kind), seed=3, **COLLECT)
    first, second = starts_of(model, 2)
    assert not same(first, second)  # the second learn() goes on with the env's stream: new starts
    buf = model.agents["agent_0"].replay_buffer
    assert not np.array_equal(buf.actions[:10], buf.actions[10:20])  # and with the agents' streams
    twin_first, twin_second = starts_of(BRTD3("MlpPolicy", make_env(env_kind), seed=3, **COLLECT), 2)
    assert same(first, twin_first) and same(second, twin_second)  # the same seed, the same numbers
    # As SB3's load (its _setup_model seeds the env it gets): a loaded model starts where the seed says.
    model.save(tmp_path / "m")
    assert same(starts_of(BRTD3.load(tmp_path / "m", env=make_env(env_kind)), 1)[0], first)


def test_warm_up_actions_get_the_action_noise_as_in_sb3():
    noise = NormalActionNoise(np.zeros(2), 0.3 * np.ones(2))
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, action_noise=noise, **COLLECT)
    model.learn(20)
    # SB3's _sample_action: a uniform action, scaled to [-1, 1] (here already), plus noise, clipped;
    # both drawn from the agent's own stream (seed + 0), uniform first.
    stream = np.random.RandomState(0)
    expected = []
    for _ in range(20):
        uniform = stream.uniform(-1.0, 1.0, size=(1, 2)).astype(np.float32)
        expected.append(np.clip(uniform + stream.normal(np.zeros(2), 0.3 * np.ones(2)).astype(np.float32), -1, 1)[0])
    np.testing.assert_array_equal(model.agents["agent_0"].replay_buffer.actions[:20, 0, :2], expected)
    # An Ornstein-Uhlenbeck process advances during warm-up too.
    ou = BRTD3("MlpPolicy", make_env("single"), seed=0, action_noise=OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.3 * np.ones(2)),
               **COLLECT)
    ou.learn(5)
    assert np.abs(ou.agents["agent_0"].action_noise.noise_prev).min() > 0


class PlainSACTeam(TeamAlgorithm):
    """A team of SB3's own SAC with no defaults of its own: its learners get the caller's dicts as they are."""

    learner_class = SAC
    default_learner_kwargs: ClassVar[dict[str, Any]] = {}


def test_the_team_never_changes_what_the_caller_passed():
    kwargs = {
        **TINY,
        "policy_kwargs": {"net_arch": list(DEFAULT_NET_ARCH)},
        "action_noise": OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.2 * np.ones(2)),
        "agent_kwargs": {"agent_1": {"policy_kwargs": {"net_arch": [8]}, "learning_rate": 1e-3}},
    }
    snapshot = pickle.dumps(kwargs)
    for team_cls in (BRTD3, BRSAC, MADDPG, MASAC, ITD3, ISAC, PlainSACTeam):  # one dict, several algorithms
        model = team_cls("MlpPolicy", make_env("single"), seed=0, **kwargs)
        model.learn(30)
        assert pickle.dumps(kwargs) == snapshot, f"{team_cls.__name__} changed the caller's arguments"


def test_load_gives_each_agent_its_own_copy_of_its_keyword_arguments(tmp_path):
    # SB3's load puts its keyword arguments on the learner as they are: each agent gets its own copy.
    PlainSACTeam("MlpPolicy", make_env("single"), seed=0, **TINY).save(tmp_path / "m")
    noise = OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.2 * np.ones(2))
    loaded = PlainSACTeam.load(tmp_path / "m", env=make_env("single"), action_noise=noise)
    loaded.learn(30, reset_num_timesteps=False)
    assert not noise.noise_prev.any(), "the caller's noise process was stepped"
    first, second = (learner.action_noise for learner in loaded.agents.values())
    assert first is not second and first is not noise and first.noise_prev.any()


@pytest.mark.parametrize("env_kind", ["single", "batched"])
def test_a_callback_that_stops_sees_the_step_before_it_is_stored(env_kind):
    model = BRTD3("MlpPolicy", make_env(env_kind), seed=0, **COLLECT)
    model.learn(1000, callback=StartsOfLearn([], stop_at=5))
    assert model.num_timesteps == 5 * model.n_envs
    assert model.agents["agent_0"].replay_buffer.pos == 4  # SB3 stores after on_step: the 5th is not kept


def test_d_ex_is_counted_once_when_evaluate_runs_after_learn():
    # Every episode succeeds (a radius no agent leaves); the last step of learn() ends one.
    env = ToyTeamEnv(max_cycles=4, success_radius=10.0)
    model = BRTD3("MlpPolicy", env, seed=0, **TINY)
    callback = TeamEvalCallback(ToyTeamEnv(max_cycles=4, success_radius=10.0), n_eval_episodes=1, eval_freq=10**6,
                                verbose=0)
    model.learn(12, callback=callback)
    assert callback.n_evaluations == 0 and model.n_success_episodes == 3
    callback.evaluate()  # the tuning fallback: a run too short for its evaluation period
    assert callback.evaluations()["d_ex"].tolist() == [3]
    assert callback.n_exploration_successes == 3
