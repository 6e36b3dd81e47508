"""br-SAC: best-response actor-critic on SB3's SAC."""

from sb3_br.br_sac.br_sac import BRSAC, BRSACLearner
from sb3_br.br_sac.policies import BRSACPolicy, MlpPolicy

__all__ = ["BRSAC", "BRSACLearner", "BRSACPolicy", "MlpPolicy"]
