"""Shared best-response predictions (the paper's §6.2, Eq. 20; ``docs/algorithms.md``, "Shared
best-response predictions"): the one place where a br-AC agent's training reads something from
another agent.

With ``br_consensus=λ > 0``, agent i's best-response loss for agent j adds λ times the mean
squared distance between its prediction of ``a_j`` and its teammates' predictions of ``a_j`` at
the same joint transitions (the deterministic analogue of Eq. 20's KL term). Everything that
crosses between agents is a :class:`SharedPredictions`, built in one place,
:func:`shared_predictions` (the team's ``BRTeam._shared_predictions``):

- from agent i: the rows ``(slots, worlds)`` of its batch in its own buffer. The team stores every
  joint step in every agent's buffer at the same row, so a row names the same joint transition in
  every buffer;
- from each teammate k (k != i, k != j): its best response's prediction of ``a_j`` at those rows,
  ``π_br^(k)(s_k, π_k(s_k))`` from its *own* stored ``s_k`` and its current (deterministic) actor,
  detached: ``(batch, d_j)`` numbers, no observation, reward, parameter or gradient.

Every buffer stays private: agent i never sees ``s_k``, agent k never sees agent i's batch but for
its row numbers.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th


@dataclass(frozen=True)
class SharedPredictions:
    """What agent i receives from its teammates for one best-response step.

    :param agent: agent i's name
    :param predictions: other agent index j -> the teammates' predictions of ``a_j`` at agent i's rows,
        ``(K_j, batch, d_j)``, one slice per teammate in ``peers[j]``'s order (only the j some
        teammate other than i and j predicts)
    :param peers: other agent index j -> the names of the teammates whose predictions those are
    """

    agent: str
    predictions: dict[int, th.Tensor]
    peers: dict[int, tuple[str, ...]]


def consensus_peers(teams: Sequence[str], agent_index: int, j: int) -> tuple[int, ...]:
    """The agents whose predictions of agent j agent i is drawn towards: its teammates other than i and j.

    Opponents share nothing: their best responses answer another task critic than agent i's.

    :param teams: every agent's team name, agent order (one team: the same name for all)
    """
    mine = teams[agent_index]
    return tuple(k for k, label in enumerate(teams) if k not in (agent_index, j) and label == mine)


def consensus_distance(own: th.Tensor, peers: th.Tensor) -> th.Tensor:
    """Mean over teammates and batch of ``||own - peer||²``: own ``(batch, d_j)``, peers ``(K, batch, d_j)``.

    For Gaussians of one fixed variance σ² around the two predictions, ``KL = ||μ - μ'||² / (2σ²)``:
    the squared distance is Eq. 20's ``D_KL`` up to that constant, which λ absorbs.
    """
    return (own.unsqueeze(0) - peers).pow(2).sum(dim=-1).mean()


def _check_rows(agent: str, peer: str, own_buffer: Any, peer_buffer: Any, slots: np.ndarray,
                worlds: np.ndarray) -> None:
    """Refuse rows that are not the same joint transitions in both buffers (one-line ``RuntimeError``).

    Every agent stores the same joint action at a row, so the stored joint actions tell; they are no
    private data (both agents hold them), and nothing of this check reaches either agent.
    """
    same_fill = (own_buffer.pos, own_buffer.full) == (peer_buffer.pos, peer_buffer.full)
    if not same_fill or not np.array_equal(own_buffer.actions[slots, worlds], peer_buffer.actions[slots, worlds]):
        raise RuntimeError(
            f"br_consensus: {agent!r} and {peer!r} hold different joint transitions at the same buffer rows "
            "(did an agent leave an episode early?); shared predictions need every agent to store every joint step."
        )


def shared_predictions(learners: Mapping[str, Any], agent_names: Sequence[str], agent: str, slots: np.ndarray,
                       worlds: np.ndarray) -> SharedPredictions:
    """THE seam of ``br_consensus``: agent ``agent``'s teammates' predictions of each other agent j at
    agent i's batch rows, each from the teammate's own buffer and networks (module docstring).

    :param learners: agent -> its br-AC learner (in this process: ``learners="local"``)
    :param agent_names: agent order
    :param agent: agent i, whose best-response step asks
    :param slots: buffer slots of agent i's batch
    :param worlds: the worlds of those slots
    """
    me = learners[agent]
    i = list(agent_names).index(agent)
    teams = me.agent_teams if me.agent_teams is not None else ("",) * len(agent_names)
    computed: dict[int, dict[int, th.Tensor]] = {}
    predictions, peers = {}, {}
    for j in me.roles.others:
        ks = consensus_peers(teams, i, j)
        if not ks:
            continue
        for k in ks:
            if k not in computed:
                peer = learners[agent_names[k]]
                _check_rows(agent, agent_names[k], me.replay_buffer, peer.replay_buffer, slots, worlds)
                computed[k] = peer.predictions_at(slots, worlds)
        predictions[j] = th.stack([computed[k][j] for k in ks])
        peers[j] = tuple(agent_names[k] for k in ks)
    return SharedPredictions(agent, predictions, peers)
