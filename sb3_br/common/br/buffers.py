"""Replay buffer of a br-AC agent: its own observation with the joint action and joint reward."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize


class JointReplayBuffer(ReplayBuffer):
    """Agent i's buffer ``D_i`` of ``(s_i, a, r, done, timeout, s_i')`` (SPEC §1).

    ``actions`` hold the joint action (normalized, agent order, width ``sum(action_dims)``) and
    ``rewards`` the joint reward (width N). Samples come back as SB3's ``ReplayBufferSamples``
    with ``actions`` of shape (batch, sum_j d_j) and ``rewards`` of shape (batch, N).

    :param buffer_size: max number of transitions (split over ``n_envs`` as SB3 does)
    :param observation_space: the agent's own observation space
    :param action_space: the agent's own (normalized) action space; kept for reference
    :param action_dims: action dimension of every agent, in agent order
    :param agent_index: this agent's position in the agent order
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        *,
        action_dims: Sequence[int],
        agent_index: int,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("JointReplayBuffer does not support optimize_memory_usage=True.")
        self.action_dims = [int(d) for d in action_dims]
        self.agent_index = int(agent_index)
        self.n_agents = len(self.action_dims)
        if not 0 <= self.agent_index < self.n_agents:
            raise ValueError(f"agent_index {agent_index} out of range for {self.n_agents} agents.")
        self.own_action_space = action_space
        joint_space = spaces.Box(-1.0, 1.0, shape=(sum(self.action_dims),), dtype=np.float32)
        super().__init__(
            buffer_size, observation_space, joint_space, device, n_envs, False, handle_timeout_termination
        )
        self.rewards = np.zeros((self.buffer_size, self.n_envs, self.n_agents), dtype=np.float32)

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one batch: ``action`` (n_envs, sum d) joint, ``reward`` (n_envs, N) joint."""
        reward = np.asarray(reward, dtype=np.float32).reshape(self.n_envs, self.n_agents)
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env),
            # A time-limit cut is not a terminal state: bootstrap through it.
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self.rewards[batch_inds, env_indices, :],
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))
