"""Policies of br-SAC: SB3's SACPolicy plus the br-AC networks (see :class:`BRPolicyMixin`)."""

from __future__ import annotations

from stable_baselines3.sac.policies import SACPolicy

from sb3_br.common.br.policies import BRPolicyMixin


class BRSACPolicy(BRPolicyMixin, SACPolicy):
    """br-SAC policy of agent i: squashed Gaussian actor ``π_i``, task critic ``Q_int`` over the joint
    action, native cost critic ``Q_nat`` over ``a_i``, best response ``π_br``, and their targets.

    Extra keyword arguments: ``layout`` (the agent's place in the team, which the algorithm fills
    in), ``br_mode`` (``"dyadic"``, Eq. 18, or ``"nature"``, Eq. 17), ``br_net_arch`` (default:
    the critics'). Everything else is ``SACPolicy``'s (the learner's defaults: (64, 64) hidden
    layers, Table A3).
    """


MlpPolicy = BRSACPolicy
