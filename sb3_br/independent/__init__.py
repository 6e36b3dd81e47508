"""Independent learners: ITD3 and ISAC, plain SB3 TD3 / SAC per agent."""

from sb3_br.independent.independent import ISAC, ITD3, IndependentTeam

__all__ = ["ISAC", "ITD3", "IndependentTeam"]
