"""Learners on fixed batches and state comparisons shared by the teams (§6.1) and shared-prediction
(§6.2) tests."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_br.common.agent_view import AgentSpaceEnv
from sb3_br.common.br.policies import OpponentCritics
from sb3_br.common.ensemble import EnsembleBestResponse, EnsembleContinuousCritic, load_into_separate
from sb3_br.common.layout import AgentLayout

OBS_DIM, BATCH = 6, 32
ACTION_DIMS = (2, 3, 2)  # agent 1 acts in 3 dimensions: the dyadic heads have different sizes


def make_learner(cls: type, fused: bool = True, agent_index: int = 0, action_dims: tuple[int, ...] = ACTION_DIMS,
                 **kwargs: Any) -> Any:
    """Agent ``agent_index`` of a team of ``len(action_dims)`` agents, seed 0, a silent logger."""
    obs_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    own = spaces.Box(-1.0, 1.0, (action_dims[agent_index],), np.float32)
    env = AgentSpaceEnv(obs_space, own, 1, f"agent_{agent_index}")
    policy_kwargs = {"fused": fused, "net_arch": [16, 16]}
    learner = cls("MlpPolicy", env, layout=AgentLayout(action_dims, agent_index), seed=0, learning_starts=0,
                  batch_size=BATCH, policy_kwargs=policy_kwargs, **kwargs)
    learner.set_logger(configure(None, []))
    return learner


def fixed_batch(seed: int = 1, action_dims: tuple[int, ...] = ACTION_DIMS) -> ReplayBufferSamples:
    """A batch of (s_i, a, r, d, s_i'), the same for every learner it is fed to."""
    gen = th.Generator().manual_seed(seed)
    return ReplayBufferSamples(
        observations=th.randn(BATCH, OBS_DIM, generator=gen),
        actions=th.rand(BATCH, sum(action_dims), generator=gen) * 2 - 1,
        next_observations=th.randn(BATCH, OBS_DIM, generator=gen),
        dones=(th.rand(BATCH, 1, generator=gen) < 0.2).float(),
        rewards=th.randn(BATCH, len(action_dims), generator=gen),
    )


def feed(learner: Any, batches: list[ReplayBufferSamples]) -> None:
    """The learner's buffer hands out ``batches`` in turn instead of sampling."""
    queue = list(batches)
    learner.replay_buffer.sample = lambda batch_size, env=None: queue.pop(0)
    # Without their rows (None), stored next actions are unknown: the targets fall back (next_others).
    learner.replay_buffer.sample_indexed = lambda batch_size, env=None: (queue.pop(0), None)


def train_on(learner: Any, batches: list[ReplayBufferSamples], seed: int = 7) -> dict[str, float]:
    """``len(batches)`` gradient steps, torch's global generator seeded first; the logged losses."""
    feed(learner, batches)
    th.manual_seed(seed)
    learner.train(gradient_steps=len(batches), batch_size=BATCH)
    return {k: v for k, v in learner.logger.name_to_value.items() if k != "train/n_updates"}


def _separate(module: Any, like: Any) -> Any:
    """``module``'s numbers in the layout of the separate-network ``like``."""
    if isinstance(module, (EnsembleContinuousCritic, EnsembleBestResponse)):
        copied = copy.deepcopy(like)
        load_into_separate(copied, module)
        return copied
    return module


def separate_state(policy: Any, like: Any) -> dict[str, th.Tensor]:
    """A fused ``policy``'s state in the layout of the separate-network policy ``like`` (the
    general-sum opponents' critics member by member)."""
    state = {}
    for name, module in policy.named_children():
        if isinstance(module, OpponentCritics):
            for k, member in enumerate(module):
                state.update({f"{name}.{k}.{key}": value
                              for key, value in _separate(member, getattr(like, name)[k]).state_dict().items()})
            continue
        state.update({f"{name}.{key}": value for key, value in _separate(module, getattr(like, name)).state_dict().items()})
    return state


def assert_same_state(fused_policy: Any, separate_policy: Any, atol: float = 1e-5) -> None:
    """The fused policy's numbers equal the separate one's (float tolerance; ``atol=0``: exactly)."""
    mapped, expected = separate_state(fused_policy, separate_policy), separate_policy.state_dict()
    assert mapped.keys() == expected.keys()
    for key in expected:
        th.testing.assert_close(mapped[key], expected[key], atol=atol, rtol=0 if atol == 0 else 1e-5,
                                msg=lambda m, k=key: f"{k}: {m}")


def assert_equal_parameters(a: Any, b: Any) -> None:
    """Bit-identical policies (every tensor of the state dict)."""
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for key in sa:
        assert th.equal(sa[key], sb[key]), key


class ConstantTwins(th.nn.Module):
    """Stand-in critic returning fixed twin values, recording the actions it was asked about."""

    def __init__(self, *values: float) -> None:
        super().__init__()
        self.values = values
        self.seen: list[th.Tensor] = []

    def forward(self, obs: th.Tensor, action: th.Tensor) -> tuple[th.Tensor, ...]:
        self.seen.append(action.clone())
        return tuple(th.full((obs.shape[0], 1), v) for v in self.values)


def capture_actor_gradient(learner: Any) -> list[dict[str, Any]]:
    """Record, at every actor optimizer step, the actor's gradient and the networks it was taken
    with (critics after their step, the best response before its own)."""
    records: list[dict] = []
    step = learner.actor.optimizer.step

    def recording_step(*args, **kwargs):
        records.append({"grads": [p.grad.clone() for p in learner.actor.parameters()],
                        "policy": copy.deepcopy(learner.policy)})
        return step(*args, **kwargs)

    learner.actor.optimizer.step = recording_step
    return records
