"""sb3-br: decentralized best-response actor-critic in the Stable-Baselines3 style."""

__version__ = "0.1.0"
