"""A small deterministic PettingZoo team env for the tests: agents of different sizes, agents that leave.

Agent k steers a point ``x_k`` of ``action_dims[k]`` numbers in [-1, 1] (``x_k += 0.2 a_k``) and is
rewarded ``-|x_k|`` (distance to the origin). Its observation is ``obs_dims[k]`` numbers:
``x_k``, the step count over ``max_cycles``, its own index, zeros up to the size. Agent k
terminates at step ``leave_at[k]`` (plus a draw in ``[0, leave_jitter]`` per episode: a true
terminal state) and leaves ``env.agents`` as the PettingZoo parallel API prescribes; agents that
stay are truncated at ``max_cycles``. ``infos[agent]["success"]``: ``|x_k| < success_radius``.
Everything but the start points and the jitter (drawn from ``reset(seed=...)``) is a fixed
function of the actions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv


class ToyTeamEnv(ParallelEnv):
    """Deterministic team env (see the module docstring).

    :param obs_dims: observation size of every agent (each at least its action size + 2)
    :param action_dims: action size of every agent
    :param leave_at: step at which each agent terminates (``None``: it stays until ``max_cycles``)
    :param max_cycles: steps after which the remaining agents are truncated
    :param action_low: lower action bound of every agent (upper: ``-action_low`` or 1 when 0)
    :param leave_jitter: each episode, every leaving agent leaves up to this many steps later
    :param success_radius: the ``success`` info's radius around the origin
    """

    metadata: ClassVar[dict[str, Any]] = {"name": "toy_team_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        obs_dims: Sequence[int] = (4, 4),
        action_dims: Sequence[int] = (2, 2),
        leave_at: Sequence[int | None] | None = None,
        max_cycles: int = 8,
        action_low: float = -1.0,
        leave_jitter: int = 0,
        success_radius: float = 0.3,
    ) -> None:
        if len(obs_dims) != len(action_dims):
            raise ValueError(f"obs_dims {obs_dims} and action_dims {action_dims} give different numbers of agents.")
        if any(o < a + 2 for o, a in zip(obs_dims, action_dims)):
            raise ValueError(f"every obs_dims entry must be at least its action size + 2, got {obs_dims} for {action_dims}.")
        self.possible_agents = [f"agent_{k}" for k in range(len(obs_dims))]
        self.agents: list[str] = []
        self.obs_dims = [int(d) for d in obs_dims]
        self.action_dims = [int(d) for d in action_dims]
        self.leave_at = list(leave_at) if leave_at is not None else [None] * len(obs_dims)
        self.max_cycles = int(max_cycles)
        self.leave_jitter = int(leave_jitter)
        self.success_radius = float(success_radius)
        self._leave_at: list[int | None] = list(self.leave_at)
        self.render_mode = None
        high = 1.0 if action_low == 0.0 else -action_low
        self._obs_spaces = {
            a: spaces.Box(-np.inf, np.inf, shape=(d,), dtype=np.float32) for a, d in zip(self.possible_agents, self.obs_dims)
        }
        self._act_spaces = {
            a: spaces.Box(action_low, high, shape=(d,), dtype=np.float32) for a, d in zip(self.possible_agents, self.action_dims)
        }
        self._low, self._high = float(action_low), float(high)
        self._rng = np.random.default_rng()
        self._x: dict[str, np.ndarray] = {}
        self._t = 0

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space."""
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space."""
        return self._act_spaces[agent]

    def _observe(self, agent: str) -> np.ndarray:
        k = self.possible_agents.index(agent)
        obs = np.zeros(self.obs_dims[k], dtype=np.float32)
        d = self.action_dims[k]
        obs[:d] = self._x[agent]
        obs[d] = self._t / self.max_cycles
        obs[d + 1] = k
        return obs

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        """Start points uniform in [-1, 1] from the seeded generator; every agent back in."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._t = 0
        self._x = {a: self._rng.uniform(-1.0, 1.0, d).astype(np.float32) for a, d in zip(self.agents, self.action_dims)}
        jitter = self._rng.integers(0, self.leave_jitter + 1, size=len(self.agents))
        self._leave_at = [None if t is None else int(t + j) for t, j in zip(self.leave_at, jitter)]
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Move the agents still in, reward them, and remove those that are done from ``agents``."""
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise ValueError(f"actions for agents not in the episode: {unknown} (in: {self.agents}).")
        self._t += 1
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for a in self.agents:
            k = self.possible_agents.index(a)
            # The action in [-1, 1] whatever the env's bounds, so [0, 1] envs move the same.
            act = 2.0 * (np.asarray(actions[a], dtype=np.float32) - self._low) / (self._high - self._low) - 1.0
            self._x[a] = np.clip(self._x[a] + 0.2 * act, -1.0, 1.0).astype(np.float32)
            obs[a] = self._observe(a)
            rewards[a] = -float(np.linalg.norm(self._x[a]))
            leave = self._leave_at[k]
            terms[a] = leave is not None and self._t >= leave
            truncs[a] = not terms[a] and self._t >= self.max_cycles
            infos[a] = {"success": bool(np.linalg.norm(self._x[a]) < self.success_radius)}
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def render(self) -> Any:
        """Nothing to render."""
        return None

    def close(self) -> None:
        """Nothing to close."""
