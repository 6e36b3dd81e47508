"""Per-agent random streams: isolated from the globals and from each other, same numbers either path."""

from __future__ import annotations

import numpy as np
import torch as th
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise

from sb3_br.common.noise import draw_noise as _draw_noise
from sb3_br.common.rng import AgentRNG


def test_stream_leaves_global_generators_untouched():
    np.random.seed(5)
    th.manual_seed(5)
    expected_np, expected_th = np.random.rand(3), th.rand(3)
    np.random.seed(5)
    th.manual_seed(5)
    rng = AgentRNG(1)
    with rng:
        np.random.rand(10)
        th.rand(10)
    with rng.scope(numpy=False):
        th.rand(10)
    np.testing.assert_array_equal(np.random.rand(3), expected_np)
    assert th.equal(th.rand(3), expected_th)


def test_stream_continues_across_entries_like_one_generator():
    rng = AgentRNG(7)
    with rng:
        first = np.random.rand(2)
    with rng:
        second = np.random.rand(2)
    np.testing.assert_array_equal(np.concatenate([first, second]), np.random.RandomState(7).rand(4))
    # Direct draws from np_random and draws inside the context continue the same stream.
    rng = AgentRNG(7)
    direct = rng.np_random.rand(2)
    with rng:
        inside = np.random.rand(2)
    np.testing.assert_array_equal(np.concatenate([direct, inside]), np.random.RandomState(7).rand(4))


def test_gaussian_noise_fast_path_draws_what_sb3_would():
    base = NormalActionNoise(np.zeros(2), 0.3 * np.ones(2))
    for noise in (base, VectorizedActionNoise(base, 4)):
        fast, swapped = AgentRNG(11), AgentRNG(11)
        for _ in range(3):
            a = _draw_noise(noise, fast)
            with swapped:
                b = noise()
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype


def test_other_noise_runs_inside_the_agent_stream():
    noise_a = OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.2 * np.ones(2))
    noise_b = OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.2 * np.ones(2))
    rng_a = AgentRNG(3)
    a = [_draw_noise(noise_a, rng_a) for _ in range(2)]
    rng_b = AgentRNG(3)
    np.random.rand(100)  # the global stream moving on does not matter
    b = [_draw_noise(noise_b, rng_b) for _ in range(2)]
    np.testing.assert_array_equal(np.stack(a), np.stack(b))
