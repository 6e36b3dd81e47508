"""MASAC: centralized twin critics, decentralized squashed Gaussian actors, learned entropy."""

from sb3_br.masac.masac import MASAC, MASACLearner
from sb3_br.masac.policies import MASACPolicy, MlpPolicy

__all__ = ["MASAC", "MASACLearner", "MASACPolicy", "MlpPolicy"]
