"""Glue between one SB3 learner and the team: its view of the env, its logger, its storage."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from sb3_br.common.layout import AgentLayout


class AgentSpaceEnv(VecEnv):
    """What an agent's SB3 learner holds as its env: its spaces and the number of worlds.

    A learner in a team never steps an env itself (the team runner does, for every agent at
    once), but SB3 needs an env at construction to read the spaces and ``n_envs``. Calling
    ``reset`` or ``step`` on it is a bug and says so.
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, num_envs: int, agent: str) -> None:
        self.agent = agent
        super().__init__(num_envs, observation_space, action_space)

    def _driven_by_team(self) -> RuntimeError:
        return RuntimeError(
            f"The learner of {self.agent!r} is driven by its team: call the team's learn(), not the agent's."
        )

    def reset(self) -> Any:
        raise self._driven_by_team()

    def step_async(self, actions: np.ndarray) -> None:
        raise self._driven_by_team()

    def step_wait(self) -> Any:
        raise self._driven_by_team()

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":  # asked by VecEnv's own __init__
            return [None] * self.num_envs
        raise self._driven_by_team()

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise self._driven_by_team()

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        raise self._driven_by_team()

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * self.num_envs


class PrefixedLogger(Logger):
    """A view of the team's logger that files an agent's keys under its name.

    ``train/actor_loss`` recorded by ``agent_0`` lands as ``train/agent_0/actor_loss``, so every
    agent's losses sit side by side under ``train/`` in stdout, CSV and TensorBoard.
    """

    def __init__(self, team_logger: Logger, agent: str) -> None:
        super().__init__(team_logger.dir, team_logger.output_formats)
        self.team_logger = team_logger
        self.agent = agent

    def _key(self, key: str) -> str:
        group, sep, rest = key.partition("/")
        return f"{group}/{self.agent}/{rest}" if sep else f"{self.agent}/{key}"

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        """Record ``value`` under the agent-prefixed key in the team's logger."""
        self.team_logger.record(self._key(key), value, exclude)

    def record_mean(self, key: str, value: float | None, exclude: str | tuple[str, ...] | None = None) -> None:
        """Record a running mean under the agent-prefixed key in the team's logger."""
        self.team_logger.record_mean(self._key(key), value, exclude)

    def dump(self, step: int = 0) -> None:
        """Dump the team's logger (agents share one)."""
        self.team_logger.dump(step)


def add_transition(
    buffer: ReplayBuffer,
    obs: np.ndarray,
    next_obs: np.ndarray,
    action: np.ndarray,
    reward: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> None:
    """Add one batch to an SB3 buffer, a time-limit cut marked as a timeout, not a terminal state.

    SB3 bootstraps through time limits only when ``info["TimeLimit.truncated"]`` is set, so the
    team's truncation flags are handed over that way.
    """
    infos = [{"TimeLimit.truncated": bool(t)} for t in truncated]
    buffer.add(obs, next_obs, action, reward, terminated | truncated, infos)


def store_own_transition(
    learner: OffPolicyAlgorithm,
    layout: AgentLayout,
    obs: np.ndarray,
    next_obs: np.ndarray,
    joint_action: np.ndarray,
    joint_reward: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> None:
    """Store what an independent learner may see: own obs, own action, own reward (ITD3, ISAC)."""
    assert learner.replay_buffer is not None
    add_transition(learner.replay_buffer, obs, next_obs, joint_action[:, layout.own_slice],
                   joint_reward[:, layout.agent_index], terminated, truncated)
