"""Policies of MASAC: SB3's SACPolicy with a centralized critic (see :class:`CentralizedCriticMixin`)."""

from __future__ import annotations

from stable_baselines3.sac.policies import SACPolicy

from sb3_br.common.centralized.policies import CentralizedCriticMixin


class MASACPolicy(CentralizedCriticMixin, SACPolicy):
    """MASAC policy of agent i: squashed Gaussian actor ``π_i(·|s_i)`` on its own observation,
    twin critics ``Q_i,k(s_0 … s_{N-1}, a_0 … a_{N-1})`` on every observation and the joint
    action, and their targets.

    Extra keyword argument ``layout`` (the agent's place in the team, with every agent's
    observation size; the algorithm fills it in); everything else is ``SACPolicy``'s (the
    learner's defaults: (64, 64) hidden layers).
    """


MlpPolicy = MASACPolicy
