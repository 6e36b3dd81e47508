"""sb3-br: decentralized best-response actor-critic in the Stable-Baselines3 style.

``BRTD3`` and ``BRSAC`` are teams of per-agent SB3 learners (br-AC, SPEC §2).
"""

from sb3_br.br_sac import BRSAC
from sb3_br.br_td3 import BRTD3
from sb3_br.common.team import TeamAlgorithm
from sb3_br.common.vec_env import MultiAgentVecEnv

__version__ = "0.1.0"

__all__ = ["BRSAC", "BRTD3", "MultiAgentVecEnv", "TeamAlgorithm", "__version__"]
