"""Agent i's place in its team, made once by the team and handed to its buffer, policy and learner."""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


def _sizes(name: str, values: Any) -> tuple[int, ...]:
    """``values`` as a tuple of positive ints; a one-line ``ValueError`` naming ``name`` otherwise."""
    try:
        sizes = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a sequence of positive integers, one per agent, got {values!r}.") from None
    if not sizes or any(isinstance(d, bool) or not isinstance(d, numbers.Integral) or d < 1 for d in sizes):
        raise ValueError(f"{name} must be a sequence of positive integers, one per agent, got {values!r}.")
    return tuple(int(d) for d in sizes)


@dataclass(frozen=True)
class AgentLayout:
    """Where agent i sits in the team: every agent's action size, its own index, and (for the
    centralized critics) every agent's flat observation size, all in agent order.

    A joint action is the agents' normalized actions concatenated in agent order, so agent i's
    own action is the slice ``own_slice`` of it. Sizes may differ from agent to agent. The layout
    is checked once, here; the objects it is handed to read it and never check it again.

    :param action_dims: action size of every agent, agent order
    :param agent_index: this agent's index i
    :param obs_dims: flat observation size of every agent, agent order (``None`` when the
        learner reads only its own observation)
    """

    action_dims: tuple[int, ...]
    agent_index: int
    obs_dims: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        """Validate and normalise the fields (tuples of Python ints)."""
        set_ = object.__setattr__  # frozen: normalise in place once, here
        set_(self, "action_dims", _sizes("action_dims", self.action_dims))
        n = len(self.action_dims)
        index = self.agent_index
        if isinstance(index, bool) or not isinstance(index, numbers.Integral) or not 0 <= index < n:
            raise ValueError(f"agent_index {index!r} out of range for {n} agents (action_dims={self.action_dims}).")
        set_(self, "agent_index", int(index))
        if self.obs_dims is not None:
            obs_dims = _sizes("obs_dims", self.obs_dims)
            if len(obs_dims) != n:
                raise ValueError(f"obs_dims gives {len(obs_dims)} agents but action_dims {n}: {obs_dims} vs {self.action_dims}.")
            set_(self, "obs_dims", obs_dims)

    @classmethod
    def for_team(cls, action_dims: Sequence[int], obs_dims: Sequence[int] | None = None) -> list[AgentLayout]:
        """The layout of every agent of a team, agent order."""
        return [cls(tuple(action_dims), i, None if obs_dims is None else tuple(obs_dims)) for i in range(len(action_dims))]

    @property
    def n_agents(self) -> int:
        """Number of agents N."""
        return len(self.action_dims)

    @property
    def own_dim(self) -> int:
        """Size of this agent's action ``a_i``."""
        return self.action_dims[self.agent_index]

    @property
    def own_offset(self) -> int:
        """Where ``a_i`` starts in the joint action."""
        return sum(self.action_dims[: self.agent_index])

    @property
    def own_slice(self) -> slice:
        """``a_i`` within the joint action (last axis)."""
        return slice(self.own_offset, self.own_offset + self.own_dim)

    @property
    def other_action_dims(self) -> tuple[int, ...]:
        """Sizes of ``a_j`` for every j != i, agent order (the parts of ``a_-i``)."""
        return self.action_dims[: self.agent_index] + self.action_dims[self.agent_index + 1 :]

    @property
    def joint_dim(self) -> int:
        """Size of the joint action ``a = (a_0 … a_{N-1})``."""
        return sum(self.action_dims)

    @property
    def joint_obs_dim(self) -> int:
        """Size of every agent's flat observation concatenated (a centralized critic's input)."""
        if self.obs_dims is None:
            raise ValueError("This layout has no obs_dims: build it with every agent's flat observation size.")
        return sum(self.obs_dims)
