"""Teams and opponents of a br-AC agent (the paper's §6.1; ``docs/algorithms.md``, "Competitive and
mixed teams").

A team's ``teams`` mapping (agent -> team name) gives every learner the team name of every agent,
in agent order. From it, :class:`AgentRoles` says what each other agent j is to agent i: a
teammate (its best response maximizes agent i's task critic, as in the cooperative br-AC), or an
opponent, which with ``opponents="zero_sum"`` minimizes agent i's task critic and with
``"general_sum"`` maximizes agent i's critic of agent j's own reward. The helpers here turn those
roles into per-head gradient scales of the best-response update.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch as th
from torch import nn

from sb3_br.common.ensemble import EnsembleBestResponse
from sb3_br.common.layout import AgentLayout

OPPONENT_MODES = ("zero_sum", "general_sum")
TEAMMATE = "teammate"


def check_teams(teams: Any, agent_names: Sequence[str]) -> tuple[str, ...] | None:
    """The team name of every agent, agent order, from ``teams`` (agent -> team name); ``None`` without one.

    A one-line ``ValueError`` when ``teams`` is not a mapping, misses or invents agents, or holds a
    name that is not a string (or an integer, as a YAML file may write it).

    :param teams: the team's ``teams`` argument
    :param agent_names: the env's agents, agent order
    """
    if teams is None:
        return None
    if not isinstance(teams, Mapping):
        raise ValueError(f"teams must map every agent to a team name, got {teams!r}.")
    missing = [name for name in agent_names if name not in teams]
    unknown = sorted(str(name) for name in teams if name not in agent_names)
    if missing or unknown:
        raise ValueError(
            f"teams must name every agent of the env once: missing {missing}, unknown {unknown}; "
            f"the env's agents are {list(agent_names)}."
        )
    labels = []
    for name in agent_names:
        label = teams[name]
        if isinstance(label, bool) or not isinstance(label, (str, numbers.Integral)) or label == "":
            raise ValueError(f"teams[{name!r}] must be a team name (a non-empty string), got {label!r}.")
        labels.append(str(label))
    return tuple(labels)


def check_opponents(opponents: Any) -> str:
    """``opponents`` when it is one of :data:`OPPONENT_MODES`, a one-line ``ValueError`` otherwise."""
    if not isinstance(opponents, str) or opponents not in OPPONENT_MODES:
        raise ValueError(f"opponents must be one of {OPPONENT_MODES}, got {opponents!r}.")
    return opponents


def check_consensus(value: Any) -> float:
    """``br_consensus`` as a float when it is a finite number >= 0, a one-line ``ValueError`` otherwise."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and 0 <= float(value) < float("inf")
    if not ok:
        raise ValueError(f"br_consensus must be a finite number >= 0, got {value!r}.")
    return float(value)


@dataclass(frozen=True)
class AgentRoles:
    """What every other agent is to agent i, made from the team names (``agent_teams``) once per learner.

    :param agent_index: i
    :param team: the agents of i's own team, i included, agent order (Eq. 14's mean runs over them)
    :param others: every j != i, agent order (the order of the dyadic best-response heads, Eq. 18)
    :param roles: per entry of ``others``: ``"teammate"``, ``"zero_sum"`` or ``"general_sum"``
    """

    agent_index: int
    team: tuple[int, ...]
    others: tuple[int, ...]
    roles: tuple[str, ...]

    @classmethod
    def of(cls, agent_teams: Sequence[str] | None, agent_index: int, n_agents: int, opponents: str) -> AgentRoles:
        """The roles from the team name of every agent (``None``: one team) and the ``opponents`` mode."""
        labels = tuple(agent_teams) if agent_teams is not None else ("",) * n_agents
        if len(labels) != n_agents:
            raise ValueError(f"agent_teams names {len(labels)} agents, the team has {n_agents}: {labels}.")
        mine = labels[agent_index]
        team = tuple(k for k in range(n_agents) if labels[k] == mine)
        others = tuple(k for k in range(n_agents) if k != agent_index)
        roles = tuple(TEAMMATE if labels[j] == mine else opponents for j in others)
        return cls(agent_index, team, others, roles)

    @property
    def one_team(self) -> bool:
        """Every other agent is a teammate: the cooperative br-AC of the paper."""
        return all(role == TEAMMATE for role in self.roles)

    @property
    def cost_team(self) -> tuple[int, ...] | None:
        """The agents Eq. 14's mean runs over: ``None`` (all, as printed) with one team, i's team otherwise."""
        return None if self.one_team else self.team

    @property
    def general_sum(self) -> tuple[int, ...]:
        """The general-sum opponents j, agent order: one critic ``Q_j^(i)`` each."""
        return tuple(j for j, role in zip(self.others, self.roles) if role == "general_sum")

    @property
    def task_critic_signs(self) -> tuple[float, ...]:
        """Per head: the sign of ``Q_int,1``'s gradient in its objective (+1 a teammate maximizes it, -1 a
        zero-sum opponent minimizes it, 0 a general-sum opponent follows its own critic instead)."""
        return tuple({TEAMMATE: 1.0, "zero_sum": -1.0, "general_sum": 0.0}[role] for role in self.roles)


def other_columns(layout: AgentLayout, j: int) -> slice:
    """Where agent j's action sits in agent i's ``a_-i`` (the best response's output), agent order."""
    if j == layout.agent_index or not 0 <= j < layout.n_agents:
        raise ValueError(f"Agent {j} is not one of agent {layout.agent_index}'s others ({layout.n_agents} agents).")
    start = sum(layout.action_dims[k] for k in range(j) if k != layout.agent_index)
    return slice(start, start + layout.action_dims[j])


def column_scales(layout: AgentLayout, head_scales: Sequence[float], device: th.device) -> th.Tensor:
    """One scale per column of ``a_-i``, (1, sum_{j != i} d_j): each head's scale over its columns."""
    scales = [s for s, d in zip(head_scales, layout.other_action_dims) for _ in range(d)]
    return th.tensor([scales], dtype=th.float32, device=device)


class _ScaleGradient(th.autograd.Function):
    """Identity forward; the backward multiplies the incoming gradient by ``scale`` (per column)."""

    @staticmethod
    def forward(ctx: Any, x: th.Tensor, scale: th.Tensor) -> th.Tensor:
        ctx.save_for_backward(scale)
        return x.clone()

    @staticmethod
    def backward(ctx: Any, grad: th.Tensor) -> tuple[th.Tensor, None]:
        (scale,) = ctx.saved_tensors
        return grad * scale, None


def scale_gradient(x: th.Tensor, scale: th.Tensor) -> th.Tensor:
    """``x`` unchanged, whose gradient is multiplied by ``scale`` on the way back (broadcast over rows).

    With scales in {+1, -1, 0} this is exact: per head of a best response, the gradient of its
    objective (maximize, minimize, or not this critic) from one critic forward.
    """
    return _ScaleGradient.apply(x, scale)


def scale_head_gradients(br: nn.Module, scales: Sequence[float]) -> None:
    """Multiply the gradient of each dyadic best-response head's parameters by its scale, in place.

    Used by br-TD3's one-backward step with zero-sum opponents (scales +1 and -1, exact in floats):
    the actor loss's gradient w.r.t. head j is the teammate objective's, and a zero-sum head's is its
    negative. Fused heads share one tensor per layer (member k: slice k); separate heads are networks.

    :param br: the best response (``EnsembleBestResponse`` or ``BestResponse(mode="dyadic")``)
    :param scales: one per head, agent order
    """
    if isinstance(br, EnsembleBestResponse):
        for layer in br.heads.linears:
            for k, scale in enumerate(scales):
                if scale != 1.0:
                    for param in (layer.weight, layer.bias):
                        if param.grad is not None:
                            param.grad[k].mul_(scale)
        return
    heads = getattr(br, "heads", None)
    if not isinstance(heads, nn.ModuleList) or len(heads) != len(scales):
        raise ValueError(f"scale_head_gradients needs {len(scales)} dyadic heads, got {type(br).__name__}.")
    for head, scale in zip(heads, scales):
        if scale != 1.0:
            for param in head.parameters():
                if param.grad is not None:
                    param.grad.mul_(scale)
