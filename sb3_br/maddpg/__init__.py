"""MADDPG (Lowe et al., 2017): centralized critics, decentralized deterministic actors."""

from sb3_br.maddpg.maddpg import MADDPG, MADDPGLearner
from sb3_br.maddpg.policies import MADDPGPolicy, MlpPolicy

__all__ = ["MADDPG", "MADDPGLearner", "MADDPGPolicy", "MlpPolicy"]
