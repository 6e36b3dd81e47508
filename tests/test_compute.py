"""The team's ``threads`` and ``precision`` (sb3_br/common/compute.py): which settings keep the numbers,
that bf16 runs its gradient steps under autocast with float32 state, and the one-line refusals."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import torch as th

import envs
from sb3_br.algos import get_algo
from sb3_br.common import compute

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SMALL = {"learning_starts": 32, "batch_size": 64, "train_freq": 1, "gradient_steps": 1, "buffer_size": 1_000,
         "policy_kwargs": {"net_arch": [16, 16]}}


def _train(algo: str, steps: int = 120, **kwargs: object) -> tuple[str, object]:
    team = get_algo(algo)("MlpPolicy", envs.make_vec("CooperativeCollection-v0", 4, n_agents=3), seed=0,
                          **SMALL, **kwargs)
    team.learn(steps)
    team.close()
    h = hashlib.sha256()
    for name in team.agent_names:
        for value in team.agents[name].policy.state_dict().values():
            h.update(value.numpy().tobytes())
    return h.hexdigest(), team


@pytest.mark.parametrize("algo", ["br_td3", "br_sac", "maddpg", "itd3"])
def test_one_thread_is_the_default_run_bit_for_bit(algo):
    """threads=1 promises the numbers of a run that never set threads (one torch thread here)."""
    default, _ = _train(algo)
    one, team = _train(algo, threads=1)
    assert one == default
    assert th.get_num_threads() == 1 and team.threads == 1


@pytest.mark.slow  # three worker processes
def test_process_learners_with_threads_are_the_local_run_bit_for_bit():
    """learners='process' gives each worker one thread (auto on 2 cores with 3 agents): the local numbers."""
    local, _ = _train("br_td3", steps=80)
    process, _ = _train("br_td3", steps=80, learners="process", threads=1)
    assert process == local


def test_threads_are_set_around_rounds_and_restored(monkeypatch):
    seen: list[int] = []
    team = get_algo("br_td3")("MlpPolicy", envs.make_vec("CooperativeCollection-v0", 2, n_agents=3), seed=0,
                              threads=3, **SMALL)
    learner = team.agents["agent_0"]
    train = type(learner).train

    def spy(self, *args, **kwargs):
        seen.append(th.get_num_threads())
        return train(self, *args, **kwargs)

    monkeypatch.setattr(type(learner), "train", spy)
    acting: list[int] = []
    team.learn(80, callback=lambda *_: acting.append(th.get_num_threads()) or True)
    assert seen and set(seen) == {3}  # every round with the team's threads
    assert set(acting) == {1}  # acting and callbacks with one
    assert th.get_num_threads() == 1  # the process's own setting afterwards



def test_auto_counts_the_cores_other_processes_leave_idle(monkeypatch):
    cores = compute.usable_cores()
    monkeypatch.setattr(compute.os, "getloadavg", lambda: (1.0, 1.0, 1.0))  # this run alone
    assert compute.round_threads("auto") == cores
    assert compute.round_threads("auto", n_workers=3) == max(1, cores // 3)
    monkeypatch.setattr(compute.os, "getloadavg", lambda: (cores + 3.0, 0.0, 0.0))  # every core busy elsewhere
    assert compute.round_threads("auto") == 1
    assert compute.round_threads(4) == 4 and compute.round_threads(None) is None


@pytest.mark.parametrize("bad", [0, -1, 1.5, "two", True])
def test_threads_refused_in_one_line(bad):
    with pytest.raises(ValueError, match=r"^threads must be None \(torch's own setting\), 'auto' or an integer >= 1"):
        get_algo("br_td3")("MlpPolicy", envs.make_vec("CooperativeCollection-v0", 1, n_agents=3), threads=bad)


def test_precision_refused_in_one_line(monkeypatch):
    env = envs.make_vec("CooperativeCollection-v0", 1, n_agents=3)
    with pytest.raises(ValueError, match=r"^precision must be one of \('float32', 'bf16'\), got 'fp16'\.$"):
        get_algo("br_td3")("MlpPolicy", env, precision="fp16")
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: False)
    with pytest.raises(ValueError, match=r"^precision='bf16' needs a CPU with AVX-512 BF16 or AMX .*\(use 'float32'\)\.$"):
        get_algo("br_td3")("MlpPolicy", env, precision="bf16")


def test_cpu_has_bf16_reads_the_cpu_flags():
    with open("/proc/cpuinfo") as f:
        flags = next((line.split(":", 1)[1].split() for line in f if line.startswith("flags")), [])
    assert compute.cpu_has_bf16() == any(flag in flags for flag in compute.BF16_CPU_FLAGS)


@pytest.mark.parametrize("algo", ["br_td3", "br_sac", "maddpg", "masac", "itd3", "isac"])
def test_bf16_trains_under_autocast_with_float32_state(algo, monkeypatch, tmp_path):
    """bf16 (allowed here whatever this CPU has: autocast runs anywhere, only slower without BF16 units)
    changes the numbers of the gradient steps, never the dtype of a parameter or an optimizer state."""
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: True)
    # 60 transitions (28 gradient steps per agent): enough for bf16's rounding to show, and emulated
    # bf16 is slow on a CPU without BF16 units.
    float32, _ = _train(algo, steps=60)
    bf16, team = _train(algo, steps=60, precision="bf16")
    assert bf16 != float32
    for learner in team.agents.values():
        for value in learner.policy.state_dict().values():
            assert value.dtype == th.float32
        for net in (learner.policy.actor, learner.policy.critic):
            for state in net.optimizer.state.values():
                assert all(v.dtype == th.float32 for v in state.values() if th.is_tensor(v) and v.numel() > 1)
    assert not th.is_autocast_enabled("cpu")  # only inside the rounds
    # Acting stays float32 and the team saves and loads with its precision.
    obs = {name: np.zeros((1, 14), np.float32) for name in team.agent_names}
    assert all(a.dtype == np.float32 for a in team.predict(obs, deterministic=True)[0].values())
    team.save(tmp_path / "team.zip")
    assert type(team).load(tmp_path / "team.zip").precision == "bf16"
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: False)
    with pytest.raises(ValueError, match=r"^precision='bf16' needs a CPU"):
        type(team).load(tmp_path / "team.zip")


@pytest.mark.slow  # three worker processes
def test_bf16_reaches_the_worker_processes(monkeypatch):
    """learners='process': the workers' rounds run in bf16 too (the local bf16 numbers)."""
    monkeypatch.setattr(compute, "cpu_has_bf16", lambda: True)
    local, _ = _train("br_td3", steps=80, precision="bf16")
    process, _ = _train("br_td3", steps=80, precision="bf16", learners="process")
    assert process == local


def test_train_threads_flag_takes_auto():
    import argparse

    from sb3_br.zoo.cli import _threads

    assert _threads("auto") == "auto" and _threads("3") == 3
    with pytest.raises(argparse.ArgumentTypeError, match="expected an integer or 'auto', got 'many'"):
        _threads("many")
