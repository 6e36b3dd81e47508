"""Training frames/s of the on-policy baselines beside the off-policy teams and SB3's own PPO, in one run.

A frame is one transition of one world, as every team counts ``num_timesteps`` (a joint step of B worlds
is B frames); for SB3's PPO on a single-agent env it is one env step. Printed per setting, each row's
``learn()`` with the zoo's settings of that entry (``zoo_configs/{algo}.yml``: rollouts of 125 steps per
world, 20 epochs for PPO; an update round every 8 frames with 4 gradient steps for the off-policy
teams), timed after a warm-up (past the off-policy ``learning_starts`` and a first rollout), medians of
a few interleaved repeats, and the ratio to SB3's PPO on a single-agent gymnasium env of the same sizes
(one agent's observation and action, the same number of envs, the same PPO settings). The settings:
``VmasNavigation-v0`` (3 agents) on 10 worlds and ``Collection3-v0`` (3 agents) on its entry's 8.

A frame of a team carries N agents' data: IPPO and MAPPO train N PPOs per frame (one over N times the
rows with ``share_parameters``), so N times SB3 PPO's work per frame is their par.

Usage: ``OMP_NUM_THREADS=1 python benchmarks/onpolicy_throughput.py [--repeats 3] [--rollouts 2]``
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_br.common.measured import add_record_option, interleaved_rates, record_stdout
from sb3_br.zoo.config import load_run_config, make_envs, make_model

SETTINGS = {"VmasNavigation-v0": 10, "Collection3-v0": 8}  # env key -> worlds
ROWS = {  # row label -> (zoo algorithm, extra -params)
    "IPPO": ("ippo", {}),
    "IPPO, share_parameters=True": ("ippo", {"share_parameters": True}),
    "MAPPO": ("mappo", {}),
    "SB3 PPO + SuperSuit (copies)": ("ppo_supersuit", {}),
    "ITD3": ("itd3", {}),
    "MADDPG": ("maddpg", {}),
}
PPO_KEYS = ("learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef")


class SameSizeEnv(gym.Env):
    """A single-agent env with one agent's sizes and negligible dynamics cost (what SB3's PPO runs on)."""

    def __init__(self, obs_dim: int, act_dim: int, episode: int) -> None:
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        self.episode, self.t = episode, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        obs = np.full(self.observation_space.shape, 0.01 * self.t, np.float32)
        return obs, -1.0, False, self.t >= self.episode, {}


def timed(learn: Callable[[int], Any], frames: int, warmup: int) -> Callable[[], int]:
    """A timed call of ``frames`` frames after one untimed ``warmup``-frame call."""
    learn(warmup)
    return lambda: (learn(frames), frames)[1]


def team_run(env_key: str, algo: str, extra: dict[str, Any], n_envs: int, rollouts: int) -> Callable[[], int]:
    """``learn()`` of the zoo's ``algo`` entry for ``env_key`` on ``n_envs`` worlds, continuing one model."""
    cfg = load_run_config(algo, env_key, hyperparams=extra)
    cfg.hyperparams["n_envs"] = n_envs
    train_env, _, _ = make_envs(cfg, seed=0)
    model = make_model(cfg, train_env, seed=0, verbose=0, device="cpu")
    ppo = load_run_config("ippo", env_key).hyperparams
    frames = rollouts * int(ppo["n_steps"]) * n_envs  # the same frames for every row of a setting
    warmup = max(int(cfg.hyperparams.get("learning_starts", 0)), int(ppo["n_steps"]) * n_envs)
    return timed(lambda n: model.learn(n, reset_num_timesteps=False, log_interval=None), frames, warmup)


def sb3_run(env_key: str, n_envs: int, rollouts: int) -> Callable[[], int]:
    """SB3's PPO on ``n_envs`` single-agent envs of one agent's sizes, with the IPPO entry's PPO settings."""
    cfg = load_run_config("ippo", env_key)
    train_env, _, _ = make_envs(cfg, seed=0)
    name = train_env.possible_agents[0]
    obs_dim = int(np.prod(train_env.observation_space(name).shape))
    act_dim = int(np.prod(train_env.action_space(name).shape))
    episode = int(cfg.env_kwargs.get("max_cycles", 100))
    venv = DummyVecEnv([lambda: SameSizeEnv(obs_dim, act_dim, episode)] * n_envs)
    kwargs = {k: cfg.hyperparams[k] for k in PPO_KEYS}
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [64, 64]}, **kwargs)
    frames = rollouts * int(kwargs["n_steps"]) * n_envs
    return timed(lambda n: model.learn(n, reset_num_timesteps=False, log_interval=None), frames, frames)


def main() -> None:
    """Measure and print one table per setting."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rollouts", type=int, default=2, help="PPO rollouts per timed call (frames of every row)")
    add_record_option(parser)
    args = parser.parse_args()
    th.set_num_threads(1)
    with record_stdout(args.record):
        print(f"torch {th.__version__}, {th.get_num_threads()} thread(s); medians of {args.repeats} repeats, "
              f"{args.rollouts} PPO rollout(s) of frames per timed call")
        for env_key, n_envs in SETTINGS.items():
            try:
                runs = {f"SB3 PPO, {n_envs} single-agent envs (baseline)": sb3_run(env_key, n_envs, args.rollouts)}
                for label, (algo, extra) in ROWS.items():
                    runs[label] = team_run(env_key, algo, extra, n_envs, args.rollouts)
            except ImportError as exc:  # VMAS is an extra
                print(f"\n{env_key}: skipped ({exc})")
                continue
            rates = interleaved_rates(runs, args.repeats, warmup=False)
            base = next(iter(rates.values()))
            print(f"\n{env_key + f', 3 agents, {n_envs} worlds':<44}{'frames/s':>9}{'x SB3 PPO':>11}")
            for label, rate in rates.items():
                print(f"{label:<44}{rate:>9,.0f}{rate / base:>11.2f}")


if __name__ == "__main__":
    main()
