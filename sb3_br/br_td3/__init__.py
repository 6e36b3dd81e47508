"""br-TD3: best-response actor-critic on SB3's TD3."""

from sb3_br.br_td3.br_td3 import BRTD3, BRTD3Learner
from sb3_br.br_td3.policies import BRTD3Policy, MlpPolicy

__all__ = ["BRTD3", "BRTD3Learner", "BRTD3Policy", "MlpPolicy"]
