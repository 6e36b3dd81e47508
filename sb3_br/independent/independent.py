"""ITD3 and ISAC (beyond the paper, ``docs/algorithms.md``): plain SB3 TD3 / SAC per agent, nothing shared.

Each agent is an unmodified SB3 learner: its buffer holds ``(s_i, a_i, r_i, done, s_i')`` (the
team stores it with :func:`~sb3_br.common.agent_view.store_own_transition`) and its ``train()`` is
SB3's own. They show what the best-response model and the native critic of br-AC add.
"""

from __future__ import annotations

from typing import Any, ClassVar

from stable_baselines3 import SAC, TD3

from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.utils import DEFAULT_NET_ARCH


class IndependentTeam(TeamAlgorithm):
    """A team of plain SB3 learners (base of :class:`ITD3` and :class:`ISAC`).

    For parity with the br-AC learners every network defaults to (64, 64) hidden layers (Table A3)
    instead of SB3's own default; a ``policy_kwargs`` without ``net_arch`` keeps that default.
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm`.
    """

    default_learner_kwargs: ClassVar[dict[str, Any]] = {"policy_kwargs": {"net_arch": DEFAULT_NET_ARCH}}


class ITD3(IndependentTeam):
    """Independent TD3: one plain SB3 ``TD3`` per agent, own observation, own action, own reward.

    >>> model = ITD3("MlpPolicy", env, seed=0)
    >>> model.learn(100_000)

    SB3's TD3 defaults apply (no exploration noise unless ``action_noise`` is given, as for br-TD3).
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``TD3``.
    """

    learner_class = TD3


class ISAC(IndependentTeam):
    """Independent SAC: one plain SB3 ``SAC`` per agent, own observation, own action, own reward.

    >>> model = ISAC("MlpPolicy", env, seed=0)
    >>> model.learn(100_000)

    The entropy coefficient is learned from α0 = 0.2 (``ent_coef="auto_0.2"``), as for br-SAC.
    Other arguments: see :class:`~sb3_br.common.team.TeamAlgorithm` and SB3's ``SAC``.
    """

    learner_class = SAC
    default_learner_kwargs: ClassVar[dict[str, Any]] = {**IndependentTeam.default_learner_kwargs, "ent_coef": "auto_0.2"}
