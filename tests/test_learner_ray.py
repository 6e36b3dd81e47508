"""Each agent's learner as a Ray actor (``learners="ray"``): the numbers of ``"local"``, and clear errors."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from extras import need
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from team_helpers import TINY, assert_same_parameters, first_obs, make_env, parameters_of

from sb3_br import BRTD3

ray = need("ray", "ray")

# slow: a local Ray (head, GCS, one actor per agent) starts in well over 20 s on 2 cores.
pytestmark = [pytest.mark.usefixtures("one_torch_thread", "local_ray"), pytest.mark.slow]

NOISE = {"action_noise": NormalActionNoise(np.zeros(2), 0.2 * np.ones(2))}


@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    """The local Ray a team starts when none runs (2 CPUs on this machine: one per agent at least), shut down after."""
    if ray.is_initialized():
        ray.shutdown()
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, learners="ray", **TINY)
    assert ray.is_initialized() and ray.cluster_resources()["CPU"] >= 2
    model.close()
    yield
    ray.shutdown()


def _assert_same_team(a, b) -> None:
    for name in a.agent_names:
        assert_same_parameters(parameters_of(a, name), parameters_of(b, name))
        assert a.agents[name]._n_updates == b.agents[name]._n_updates > 0
        buf_a, buf_b = a.replay_buffer[name], b.replay_buffer[name]
        assert buf_a.pos == buf_b.pos > 0
        for field in ("observations", "actions", "rewards", "dones", "timeouts"):
            np.testing.assert_array_equal(getattr(buf_a, field), getattr(buf_b, field))
    obs = first_obs(make_env("single"), seed=2)
    for name, act in a.predict(obs, deterministic=True)[0].items():
        np.testing.assert_array_equal(act, b.predict(obs, deterministic=True)[0][name])


def test_ray_learners_give_the_numbers_of_local_ones(tmp_path):
    local = BRTD3("MlpPolicy", make_env("batched"), seed=4, **TINY, **NOISE)
    actors = BRTD3("MlpPolicy", make_env("batched"), seed=4, learners="ray", **TINY, **NOISE)
    for model in (local, actors):
        model.learn(160)
        model.learn(40, reset_num_timesteps=False)
    _assert_same_team(local, actors)
    actors.save(tmp_path / "team.zip")
    actors.save_replay_buffer(tmp_path / "buffers.pkl")
    actors.close()  # its two actors hold this Ray's two CPUs
    loaded = {}
    for mode in ("local", "ray"):  # both go on from the files the Ray team wrote
        loaded[mode] = BRTD3.load(tmp_path / "team.zip", env=make_env("batched"), learners=mode)
        loaded[mode].load_replay_buffer(tmp_path / "buffers.pkl")
        loaded[mode].learn(40, reset_num_timesteps=False)
    _assert_same_team(loaded["local"], loaded["ray"])
    loaded["ray"].close()


def test_an_unreachable_or_malformed_address_is_one_line():
    for address, message in (("127.0.0.1:1", "ray_address 127.0.0.1:1: cannot reach a Ray cluster there"),
                             ("nohost", "ray_address 'nohost': expected HOST:PORT")):
        with pytest.raises(ValueError, match=message) as info:
            BRTD3("MlpPolicy", make_env("single"), learners="ray", ray_address=address)
        assert "\n" not in str(info.value)


def test_more_agents_than_cpus_is_refused_before_any_actor_waits():
    n_agents = int(ray.cluster_resources()["CPU"]) + 1
    with pytest.raises(ValueError, match=f"each of the {n_agents} learners on one CPU"):
        BRTD3("MlpPolicy", make_env("single", n_agents=n_agents), learners="ray")


class KillActor(BaseCallback):
    """Kill one agent's Ray actor once the team has trained a few rounds."""

    def _on_step(self) -> bool:
        if self.num_timesteps == 40:
            ray.kill(self.model._handles["agent_1"].actor)
        return True


def test_a_dead_actor_is_an_error_naming_its_agent():
    model = BRTD3("MlpPolicy", make_env("single"), seed=0, learners="ray", **TINY)
    with pytest.raises(RuntimeError, match=r"agent 'agent_1' \(Ray actor\) died while the team waited for train\(\)"):
        model.learn(10_000, callback=KillActor())
    assert model.num_timesteps < 100
    model.close()
