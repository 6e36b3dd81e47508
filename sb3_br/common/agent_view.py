"""Glue between one SB3 learner and the team: its view of the env, its logger, its exploration actions, its storage."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from sb3_br.common.layout import AgentLayout
from sb3_br.common.noise import clip_unit, draw_noise
from sb3_br.common.vec_env import TeamStep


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
    team's truncation flags are handed over that way; a buffer with ``add_row``
    (:class:`~sb3_br.common.br.buffers.JointReplayBuffer`) takes them as they are, with the same cells.
    """
    add_row = getattr(buffer, "add_row", None)
    if add_row is not None:
        add_row(obs, next_obs, action, reward, np.asarray(terminated, dtype=bool), np.asarray(truncated, dtype=bool))
        return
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


class PendingRows:
    """Agent i's transitions from the worlds where it acted, gathered into whole buffer rows.

    An SB3 buffer takes one row of B transitions per ``add`` (one per world) and samples its
    cells uniformly, so an agent that is out of some worlds' episodes (it finished early) cannot
    leave their cells empty. Its transitions wait here, in the order they came, and go to the
    buffer B at a time: nothing is stored for an agent that is out, and at most B - 1
    transitions wait. While the agent acts in every world and none waits, each step's row goes
    through as it came (the same buffer as without this class). A cell's column is then no
    longer its world, which uniform sampling does not see; SB3's ``optimize_memory_usage``
    (the next observation read from the next row) would, and the team refuses it here.

    :param n_envs: number of worlds B (cells per buffer row)
    """

    def __init__(self, n_envs: int) -> None:
        self.n_envs = n_envs
        self._waiting: list[tuple[np.ndarray, ...]] = []

    def __len__(self) -> int:
        return len(self._waiting)

    def rows(self, fields: tuple[np.ndarray, ...], acted: np.ndarray) -> list[tuple[np.ndarray, ...]]:
        """The whole rows ready after this step's transitions where ``acted``.

        :param fields: this step's arrays, each (B, ...) (observation, next observation, action, ...)
        :param acted: (B,) the worlds where the agent acted
        :return: rows to add, each a tuple of (B, ...) arrays in the order of ``fields``
        """
        if not self._waiting and acted.all():
            return [fields]
        self._waiting.extend(tuple(f[b] for f in fields) for b in np.flatnonzero(acted))
        ready = []
        while len(self._waiting) >= self.n_envs:
            cells, self._waiting = self._waiting[: self.n_envs], self._waiting[self.n_envs :]
            ready.append(tuple(np.stack(column) for column in zip(*cells)))
        return ready


class RowSink(Protocol):
    """Where an agent's buffer rows go: its learner's buffer (``"local"``) or its worker (:mod:`~sb3_br.common.remote`)."""

    def store(self, row: tuple[np.ndarray, ...]) -> None:
        """Store one row ``(obs, next_obs, joint_action, joint_reward, terminated, truncated)``."""


def store_row(learner: OffPolicyAlgorithm, layout: AgentLayout, row: tuple[np.ndarray, ...]) -> None:
    """Put one row of an agent's transitions in its own buffer: what it may see, nothing more.

    A learner with ``store_team_transition`` (the br-AC family) stores ``(s_i, a, r, ...)``; any
    other stores what an independent learner may see (:func:`store_own_transition`).

    :param row: ``(obs, next_obs, joint_action, joint_reward, terminated, truncated)``, each (B, ...)
    """
    store = getattr(learner, "store_team_transition", None)
    if store is not None:
        store(*row)
    else:
        store_own_transition(learner, layout, *row)


def store_step(
    sinks: Mapping[str, RowSink],
    layouts: Mapping[str, AgentLayout],
    pending: Mapping[str, PendingRows],
    obs: dict[str, np.ndarray],
    step: TeamStep,
) -> None:
    """Hand each agent's transition of one joint step to its learner (:func:`store_row` stores it),
    only from the worlds where it acted, with its own termination and truncation flags.

    :param sinks: agent -> where its rows go (the team's learner handles)
    """
    for name, sink in sinks.items():
        i = layouts[name].agent_index
        fields = (obs[name], step.next_observations[name], step.joint_action, step.joint_reward,
                  step.agent_terminated[:, i], step.agent_truncated[:, i])
        for row in pending[name].rows(fields, step.active[:, i]):
            sink.store(row)


def sample_action(learner: OffPolicyAlgorithm, obs: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Exploration action of one agent for every world, normalized to [-1, 1] (SB3's ``_sample_action``).

    Every draw comes from the agent's own streams (``learner.team_rng``). The policy is called
    directly: SB3's ``predict`` walks every module to set eval mode on each call, which here cost
    more than the forward. The policies' action space is the normalized box, so SB3's scaling is
    the identity; as in SB3 the action noise is added to warm-up and policy actions alike, then
    clipped to [-1, 1]. An agent out of every world's episode (``active``, (B,)) is not asked.
    """
    dim = int(np.prod(learner.action_space.shape))  # type: ignore[union-attr]
    if not active.any():
        return np.zeros((len(obs), dim), dtype=np.float32)
    rng = learner.team_rng  # type: ignore[attr-defined]
    if learner.num_timesteps < learner.learning_starts and not (learner.use_sde and learner.use_sde_at_warmup):
        action = rng.np_random.uniform(-1.0, 1.0, size=(len(obs), dim)).astype(np.float32)
    else:
        with rng.scope(numpy=False), th.no_grad():
            action = learner.policy._predict(th.as_tensor(obs, device=learner.device), deterministic=False)
        action = action.cpu().numpy().astype(np.float32).reshape(len(obs), dim)
    if learner.action_noise is not None:
        action = clip_unit(action + draw_noise(learner.action_noise, rng))
    return action


def check_agents_may_leave(
    team: str, lockstep: bool, learners: Mapping[str, OffPolicyAlgorithm], step: TeamStep
) -> None:
    """Refuse an agent out of its world's episode where its buffers cannot skip it (one-line ``ValueError``).

    :param team: the team's class name, for the message
    :param lockstep: the team reads every agent's buffer at the same row (the centralized family)
    """
    name = list(learners)[int(np.flatnonzero(~step.active.all(axis=0))[0])]
    if lockstep:
        raise ValueError(
            f"Agent {name!r} left the episode before the others, but {team}'s centralized critics "
            "read every agent's transition at the same buffer row; use an env where all agents finish together."
        )
    for agent, learner in learners.items():
        # The learner's flag, not its buffer's: with workers the buffer lives in another process.
        if step.active.shape[0] > 1 and getattr(learner, "optimize_memory_usage", False):
            raise ValueError(
                f"Agent {name!r} left the episode before the others; agent {agent!r}'s buffer uses "
                "optimize_memory_usage=True, which reads the next observation from the next row (use False)."
            )
