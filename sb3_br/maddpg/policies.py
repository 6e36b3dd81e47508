"""Policies of MADDPG: SB3's TD3Policy with a centralized critic (see :class:`CentralizedCriticMixin`)."""

from __future__ import annotations

from stable_baselines3.td3.policies import TD3Policy

from sb3_br.common.centralized.policies import CentralizedCriticMixin


class MADDPGPolicy(CentralizedCriticMixin, TD3Policy):
    """MADDPG policy of agent i: deterministic tanh actor ``μ_i(s_i)`` on its own observation,
    critic ``Q_i(s_0 … s_{N-1}, a_0 … a_{N-1})`` on every observation and the joint action, and
    their targets.

    Extra keyword argument ``layout`` (the agent's place in the team, with every agent's
    observation size; the algorithm fills it in); everything else is ``TD3Policy``'s. MADDPG's
    defaults (``MADDPGLearner.default_kwargs``) give it one critic, as Lowe et al. (2017), and
    (64, 64) hidden layers; ``n_critics=2`` gives clipped double-Q as in TD3.
    """


MlpPolicy = MADDPGPolicy
