"""Exploration noise of a team's learners: an algorithm's default, one process per world, each
agent's draws from its own random stream, and the clip of a noisy action back into [-1, 1]."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, VectorizedActionNoise

from sb3_br.common.rng import AgentRNG


@dataclass(frozen=True)
class GaussianNoise:
    """A default ``action_noise``: ``N(0, std²)`` on each dimension of the learner's own
    normalized action, built once the action's size is known (:func:`with_defaults`).

    :param std: standard deviation on the normalized action
    """

    std: float

    def build(self, action_space: spaces.Box) -> NormalActionNoise:
        """The noise process for ``action_space``."""
        dim = int(np.prod(action_space.shape))
        return NormalActionNoise(np.zeros(dim), self.std * np.ones(dim))


def noise_per_world(noise: ActionNoise | None, n_envs: int) -> ActionNoise | None:
    """One independent noise process per world (a loaded model may have run another number)."""
    if isinstance(noise, VectorizedActionNoise):
        if noise.n_envs == n_envs:
            return noise
        noise = noise.base_noise
    if noise is None or n_envs == 1:
        return noise
    return VectorizedActionNoise(noise, n_envs)


def draw_noise(noise: ActionNoise, rng: AgentRNG) -> np.ndarray:
    """One draw of SB3 action noise from the agent's numpy stream.

    SB3's Gaussian noise draws ``np.random.normal(mu, sigma)``; drawing the same from the
    agent's ``RandomState`` gives the same numbers without swapping the global state (0.2 ms per
    agent per step). Other noise processes run as written, inside the swapped stream.
    """
    if type(noise) is NormalActionNoise:
        return _normal(rng.np_random, noise)
    if isinstance(noise, VectorizedActionNoise) and all(type(n) is NormalActionNoise for n in noise.noises):
        return np.stack([_normal(rng.np_random, n) for n in noise.noises])
    with rng:
        return noise()


def _normal(random: np.random.RandomState, noise: NormalActionNoise) -> np.ndarray:
    """``random.normal(μ, σ)`` as SB3 draws it, computed as ``μ + σ · standard_normal``: numpy's legacy
    normal is ``loc + scale * gauss`` of the same gauss stream, so the numbers are the same
    (``tests/test_acting.py`` checks), at a fifth of the cost of broadcasting array arguments."""
    mu, sigma = noise._mu, noise._sigma
    shape = np.shape(mu)
    if np.shape(sigma) != shape:  # SB3's arrays have one shape; broadcasting (10 us a call) only where they differ
        shape = np.broadcast_shapes(shape, np.shape(sigma))
    return (mu + sigma * random.standard_normal(shape)).astype(noise._dtype)


def clip_unit(action: np.ndarray) -> np.ndarray:
    """``np.clip(action, -1.0, 1.0)`` in place, as two ufuncs (``np.clip``'s dispatch costs more than
    the clipping of a few numbers; the values are the same, NaN included)."""
    return np.minimum(np.maximum(action, -1.0, out=action), 1.0, out=action)


def reset_finished(noise: ActionNoise | None, worlds: np.ndarray) -> None:
    """Reset the noise of the worlds whose episode just ended (SB3 resets a process at its episode's end)."""
    if isinstance(noise, VectorizedActionNoise):
        noise.reset(worlds.tolist())
    elif noise is not None:
        noise.reset()
