"""Replay buffer of a br-AC agent: its own observation with the joint action and joint reward."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from sb3_br.common.layout import AgentLayout


class JointReplayBuffer(ReplayBuffer):
    """Agent i's buffer ``D_i`` of ``(s_i, a, r, done, timeout, s_i')`` (the paper's §4).

    ``actions`` hold the joint action (normalized, agent order, width ``layout.joint_dim``) and
    ``rewards`` the joint reward (width N). Samples come back as SB3's ``ReplayBufferSamples``
    with ``actions`` of shape (batch, sum_j d_j) and ``rewards`` of shape (batch, N).

    :param buffer_size: max number of transitions (split over ``n_envs`` as SB3 does)
    :param observation_space: the agent's own observation space
    :param action_space: the agent's own (normalized) action space; the stored actions are the
        joint ones (``layout``)
    :param layout: the agent's place in the team (every agent's action size, its index)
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
        layout: AgentLayout,
    ) -> None:
        if optimize_memory_usage:
            raise ValueError("JointReplayBuffer does not support optimize_memory_usage=True.")
        self.layout = layout
        joint_space = spaces.Box(-1.0, 1.0, shape=(layout.joint_dim,), dtype=np.float32)
        super().__init__(
            buffer_size, observation_space, joint_space, device, n_envs, False, handle_timeout_termination
        )
        self.rewards = np.zeros((self.buffer_size, self.n_envs, layout.n_agents), dtype=np.float32)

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
        reward = np.asarray(reward, dtype=np.float32).reshape(self.n_envs, self.layout.n_agents)
        super().add(obs, next_obs, action, reward, done, infos)

    def add_row(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray,
                terminated: np.ndarray, truncated: np.ndarray) -> None:
        """:meth:`add` of one row with the team's flags (``truncated``: SB3's ``TimeLimit.truncated``),
        without building an info dict per world: the same values in the same cells as SB3's ``add``
        (each slot's assignment copies, as its ``np.array`` copies did)."""
        pos = self.pos
        self.observations[pos] = obs
        self.next_observations[pos] = next_obs
        self.actions[pos] = np.asarray(action).reshape(self.n_envs, self.action_dim)
        self.rewards[pos] = np.asarray(reward, dtype=np.float32).reshape(self.n_envs, self.layout.n_agents)
        self.dones[pos] = terminated | truncated
        if self.handle_timeout_termination:
            self.timeouts[pos] = truncated
        self.pos = pos + 1
        if self.pos == self.buffer_size:
            self.full = True
            self.pos = 0

    def sample_indexed(
        self, batch_size: int, env: VecNormalize | None = None
    ) -> tuple[ReplayBufferSamples, tuple[np.ndarray, np.ndarray]]:
        """``sample`` with the rows it drew, ``(samples, (slots, worlds))``: the very draws of SB3's
        ``sample`` (slots, then worlds, from the global generator), so the batch is the same.

        The rows are what ``br_consensus`` hands the team (``docs/algorithms.md``, "Shared
        best-response predictions"): the same joint transitions in every agent's buffer.
        """
        upper_bound = self.buffer_size if self.full else self.pos
        batch_inds = np.random.randint(0, upper_bound, size=batch_size)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        return self._samples_at(batch_inds, env_indices, env), (batch_inds, env_indices)

    def next_joint_actions(self, slots: np.ndarray, worlds: np.ndarray) -> tuple[th.Tensor, th.Tensor]:
        """The joint action that followed each cell ``(slots, worlds)`` in its world, and where it is known.

        The cell's successor is the next row of the same column when that row has been written
        (not the newest row, not the oldest one a full buffer overwrites next), the cell did not
        end its episode (``dones``: terminated or cut by a time limit), and the next row's
        observation is this cell's next observation (a row that agents leaving early packed from
        other worlds, ``agent_view.PendingRows``, starts elsewhere). Returns ``(actions (batch,
        sum d), valid (batch, 1) bool)``; the actions where ``valid`` is False are meaningless.
        """
        slots, worlds = np.asarray(slots), np.asarray(worlds)
        following = (slots + 1) % self.buffer_size
        written = following != self.pos if self.full else following < self.pos
        # One row per cell whatever the observation's shape (a flat one is already a row).
        following_obs = self.observations[following, worlds].reshape(len(slots), -1)
        continues = np.all(following_obs == self.next_observations[slots, worlds].reshape(len(slots), -1), axis=1)
        valid = written & (self.dones[slots, worlds] == 0) & continues
        return (self.to_torch(self.actions[following, worlds]),
                th.as_tensor(valid.reshape(-1, 1), device=self.device))

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        return self._samples_at(batch_inds, env_indices, env)

    def _samples_at(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env: VecNormalize | None = None
    ) -> ReplayBufferSamples:
        """The samples at rows ``(batch_inds, env_indices)``."""
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[batch_inds, env_indices, :], env),
            # A time-limit cut is not a terminal state: bootstrap through it.
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1),
            self.rewards[batch_inds, env_indices, :],
        )
        # Every array above is a fresh copy (fancy indexing): the tensors may share its memory.
        return ReplayBufferSamples(*(self.to_torch(array, copy=False) for array in data))
