"""Training throughput of the team runner and the learners, beside plain SB3 TD3 / SAC.

Prints, in one run (medians of a few repeats, interleaved so that load from other processes hits
every variant alike):

* joint steps/s of the team runner (br-TD3, 3 agents, collection only) on one external PettingZoo
  env of the same sizes and dynamics as SB3's (the team's own cost on one world), on 1 and 64
  batched particle worlds, and on mpe2's ``simple_tag_v3`` (4 agents whose observations differ in
  size: one world), each on one world also with ``acting="batched"`` (one batched forward per group of
  agents with the same layers), beside SB3 TD3 collecting on a single-agent env of the same sizes
  (obs 14, action 2);
* gradient steps/s of one agent at batch 1,024, (64, 64) networks: SB3 TD3, br-TD3 fused (the
  default) and ``fused=False`` (SB3's separate networks), SB3 SAC, br-SAC fused and separate,
  MADDPG fused and separate, each with its ratio to SB3 TD3 and to its own SB3 base, and the fused
  br-TD3, MADDPG and br-SAC with ``precision="bf16"`` beside float32 (emulated, and said so, where the
  CPU lacks AVX-512 BF16 / AMX and the team refuses it);
* the cost of one greedy evaluation episode (100 steps, 3 agents) on one world (beside the same
  through the policies' modules, the path before the actors' plans) and, per episode, on 10 worlds
  played side by side;
* the wall time this implies for one run of the paper's protocol (Tables A1-A3): 1,000,000 joint
  steps, 5,000 gradient steps per agent for 3 agents, 500 greedy evaluation episodes of 100 steps
  (on one world, as the configs evaluate).

Usage: ``python benchmarks/train_throughput.py [--repeats 5]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch as th
from pettingzoo import ParallelEnv
from stable_baselines3 import SAC, TD3
from stable_baselines3.common.noise import NormalActionNoise

import envs
from sb3_br import BRSAC, BRTD3, MADDPG
from sb3_br.common import compute
from sb3_br.common.acting import Plans
from sb3_br.common.evaluation import evaluate_team
from sb3_br.common.measured import add_record_option, interleaved_rates, record_stdout
from sb3_br.common.vec_env import as_team_env

OBS_DIM, ACT_DIM, N_AGENTS, BATCH = 14, 2, 3, 1024
PROTOCOL = {"joint_steps": 1_000_000, "grad_steps_per_agent": 5_000, "eval_episodes": 500}
EPISODE = 100  # steps of an evaluation episode (the protocol's max_cycles)


class SameSizeEnv(gym.Env):
    """A single-agent env with the particle world's sizes and negligible dynamics cost."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(OBS_DIM, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.t += 1
        return np.full(OBS_DIM, 0.01 * self.t, np.float32), -1.0, False, self.t >= 200, {}


class SameSizeParallelEnv(ParallelEnv):
    """A PettingZoo ParallelEnv of ``N_AGENTS`` agents with :class:`SameSizeEnv`'s sizes and dynamics:
    what the team runner's own cost on one external world is measured on (one world, as every
    external env whose observations differ in size gets)."""

    metadata: ClassVar[dict[str, str]] = {"name": "same_size_v0"}

    def __init__(self) -> None:
        self.possible_agents = [f"agent_{i}" for i in range(N_AGENTS)]
        self.agents = list(self.possible_agents)
        self._obs_space = gym.spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self._act_space = gym.spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def observation_space(self, agent: str) -> gym.spaces.Box:
        return self._obs_space

    def action_space(self, agent: str) -> gym.spaces.Box:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(OBS_DIM, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        self.t += 1
        done = self.t >= 200
        obs = {a: np.full(OBS_DIM, 0.01 * self.t, np.float32) for a in self.agents}
        out = (obs, {a: -1.0 for a in self.agents}, {a: False for a in self.agents},
               {a: done for a in self.agents}, {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out


def mpe2_simple_tag() -> ParallelEnv | None:
    """mpe2's ``simple_tag_v3`` (3 adversaries, observations of 16, one good agent, of 14: one world), or
    ``None`` without mpe2."""
    try:
        from mpe2 import simple_tag_v3
    except ImportError:
        return None
    return simple_tag_v3.parallel_env(continuous_actions=True, max_cycles=100)


def median_rate(fn: Callable[[], int], repeats: int) -> float:
    """Median of units/s over ``repeats`` calls of ``fn`` (which returns the units it did)."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        units = fn()
        rates.append(units / (time.perf_counter() - start))
    return statistics.median(rates)


def team_collection(n_envs: int, steps: int, noise: bool = False, env: Any = None,
                    acting: str = "exact") -> Callable[[], int]:
    """``steps`` joint steps (x ``n_envs`` world-steps) of a br-TD3 team acting with its policies, no
    training, on ``env`` (default: ``n_envs`` batched particle worlds), with the team's ``acting``."""
    venv = as_team_env(envs.make_vec("CooperativeCollection-v0", n_envs, n_agents=N_AGENTS) if env is None else env)
    (dim,) = {int(np.prod(space.shape)) for space in venv.action_spaces.values()}  # one size: one noise process
    action_noise = NormalActionNoise(np.zeros(dim), 0.1 * np.ones(dim)) if noise else None
    model = BRTD3("MlpPolicy", venv, seed=0, learning_starts=0, train_freq=10**9, buffer_size=200_000,
                  action_noise=action_noise, acting=acting)

    def run() -> int:
        model.learn(steps * n_envs, log_interval=None)
        return steps * n_envs

    return run


def sb3_collection(steps: int) -> Callable[[], int]:
    """``steps`` env steps of SB3 TD3 collecting on one single-agent env (its own loop), no training."""
    # train_freq=steps with 0 gradient steps: SB3 collects exactly `steps` per learn() call, trains nothing.
    model = TD3("MlpPolicy", SameSizeEnv(), seed=0, learning_starts=0, train_freq=steps, gradient_steps=0,
                buffer_size=200_000, policy_kwargs={"net_arch": [64, 64]})

    def run() -> int:
        model.learn(steps, log_interval=None)
        return steps

    return run


def team_grad_step(team_cls: type, steps: int, **kwargs: object) -> Callable[[], int]:
    """``steps`` gradient steps of agent 0 of a 3-agent team at batch 1,024, buffers filled first."""
    venv = envs.make_vec("CooperativeCollection-v0", 64, n_agents=N_AGENTS)
    model = team_cls("MlpPolicy", venv, seed=0, learning_starts=10**9, buffer_size=200_000, batch_size=BATCH, **kwargs)
    model.learn(64 * 40, log_interval=None)  # fill the buffers, no training
    return lambda: (model.train_agents(steps, agents=["agent_0"]), steps)[1]


def sb3_grad_step(cls: type, steps: int) -> Callable[[], int]:
    """``steps`` gradient steps of plain SB3 TD3/SAC with the same sizes."""
    model = cls("MlpPolicy", SameSizeEnv(), seed=0, learning_starts=10**9, buffer_size=200_000,
                batch_size=BATCH, policy_kwargs={"net_arch": [64, 64]})
    model.learn(2_600, log_interval=None)
    return lambda: (model.train(steps, BATCH), steps)[1]


class PolicyModules(Plans):
    """``predict`` through every agent's SB3 policy modules, as before the actors' plans (the baseline)."""

    def get(self, name: str, learner: Any) -> None:
        return None


def eval_episode_seconds(n_worlds: int, repeats: int, plans: bool = True) -> float:
    """Seconds per greedy evaluation episode of a br-TD3 team (3 agents, 100 steps) on ``n_worlds`` worlds
    (``plans=False``: each action through the policy's modules, the path before the plans)."""
    venv = envs.make_vec("CooperativeCollection-v0", 64, n_agents=N_AGENTS)
    model = BRTD3("MlpPolicy", venv, seed=0, learning_starts=10**9, buffer_size=10_000)
    if not plans:
        model._predict_plans = PolicyModules()  # what predict_normalized reads its plans from
    eval_env = envs.make_vec("CooperativeCollection-v0", n_worlds, n_agents=N_AGENTS, max_cycles=EPISODE)
    episodes = 2 * n_worlds
    rate = median_rate(lambda: (evaluate_team(model, eval_env, n_eval_episodes=episodes, seed=0), episodes)[1], repeats)
    return 1 / rate


def protocol_seconds(collect_rate: float, grad_rate: float, eval_episode: float) -> tuple[float, float, float]:
    """Seconds of one paper run: collection, every agent's gradient steps, evaluation."""
    return (
        PROTOCOL["joint_steps"] / collect_rate,
        N_AGENTS * PROTOCOL["grad_steps_per_agent"] / grad_rate,
        PROTOCOL["eval_episodes"] * eval_episode,
    )


def main() -> None:
    """Measure and print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    add_record_option(parser)
    args = parser.parse_args()
    th.set_num_threads(1)
    with record_stdout(args.record):
        r = args.repeats

        print(f"torch {th.__version__}, {th.get_num_threads()} thread(s); medians of {r} repeats\n")
        runs = {
            "SB3 TD3, 1 single-agent env (baseline)": sb3_collection(1_000),
            "team br-TD3, 1 PettingZoo env, same sizes": team_collection(1, 1_000, noise=True, env=SameSizeParallelEnv()),
            '  the same env, acting="batched"': team_collection(1, 1_000, noise=True, env=SameSizeParallelEnv(),
                                                               acting="batched"),
            "team runner br-TD3, 3 agents, n_envs=1": team_collection(1, 1_000),
            "  the same with Gaussian action noise": team_collection(1, 1_000, noise=True),
            '  with noise, acting="batched"': team_collection(1, 1_000, noise=True, acting="batched"),
            "team runner br-TD3, 3 agents, n_envs=64": team_collection(64, 100),
        }
        tag = mpe2_simple_tag()
        if tag is not None:
            runs["team br-TD3, mpe2 simple_tag_v3 (N=4)"] = team_collection(1, 1_000, noise=True, env=tag)
            runs['  the same, acting="batched"'] = team_collection(1, 1_000, noise=True, env=mpe2_simple_tag(),
                                                                 acting="batched")
        collect = interleaved_rates(runs, r)  # every variant in turn, each repeat: the load hits all alike
        base = next(iter(collect.values()))
        print(f"{'collection (acting + env + storing)':<46}{'joint steps/s':>14}{'x SB3':>8}")
        for name, rate in collect.items():
            print(f"{name:<46}{rate:>14,.0f}{rate / base:>8.2f}")
        if tag is None:
            print("mpe2 is not installed: its row is skipped (pip install mpe2)")
        print("(one world, 3 agents per joint step; the target: the PettingZoo row >= 0.8x SB3 TD3's)")

        # name -> (the SB3 learner it is compared with, one timed unit of its gradient steps)
        variants: dict[str, tuple[str, Callable[[], int]]] = {
            "SB3 TD3 (baseline)": ("SB3 TD3 (baseline)", sb3_grad_step(TD3, 40)),
            "br-TD3 agent (dyadic, N=3), fused": ("SB3 TD3 (baseline)", team_grad_step(BRTD3, 40)),
            "br-TD3 agent, fused=False": ("SB3 TD3 (baseline)", team_grad_step(BRTD3, 40, policy_kwargs={"fused": False})),
            "MADDPG agent (N=3), fused": ("SB3 TD3 (baseline)", team_grad_step(MADDPG, 40)),
            "MADDPG agent, fused=False": ("SB3 TD3 (baseline)", team_grad_step(MADDPG, 40, policy_kwargs={"fused": False})),
            "SB3 SAC": ("SB3 SAC", sb3_grad_step(SAC, 20)),
            "br-SAC agent (dyadic, N=3), fused": ("SB3 SAC", team_grad_step(BRSAC, 20)),
            "br-SAC agent, fused=False": ("SB3 SAC", team_grad_step(BRSAC, 20, policy_kwargs={"fused": False})),
        }
        # precision="bf16" beside each fused float32 row. Where the team refuses it (no
        # AVX-512 BF16 / AMX) the rows still run, autocast emulating bfloat16, and say so.
        bf16_refusal = None
        try:
            compute.check_precision("bf16", "cpu")
        except ValueError as error:
            bf16_refusal = str(error)
            compute.cpu_has_bf16 = lambda: True  # type: ignore[assignment]  # this process only: measure anyway
        tag = " (emulated)" if bf16_refusal else ""
        variants.update({
            f"br-TD3 agent, fused, bf16{tag}": ("SB3 TD3 (baseline)", team_grad_step(BRTD3, 40, precision="bf16")),
            f"MADDPG agent, fused, bf16{tag}": ("SB3 TD3 (baseline)", team_grad_step(MADDPG, 40, precision="bf16")),
            f"br-SAC agent, fused, bf16{tag}": ("SB3 SAC", team_grad_step(BRSAC, 20, precision="bf16")),
        })
        grads = interleaved_rates({name: fn for name, (_, fn) in variants.items()}, r)
        td3 = grads["SB3 TD3 (baseline)"]
        print(f"\n{'gradient steps, batch 1,024, (64, 64)':<46}{'steps/s':>14}{'x TD3':>8}{'x SB3 base':>12}")
        for name, rate in grads.items():
            print(f"{name:<46}{rate:>14,.0f}{rate / td3:>8.2f}{rate / grads[variants[name][0]]:>12.2f}")
        for algo, base in (("br-TD3", "br-TD3 agent (dyadic, N=3), fused"), ("MADDPG", "MADDPG agent (N=3), fused"),
                           ("br-SAC", "br-SAC agent (dyadic, N=3), fused")):
            print(f"  {algo} bf16 / float32: {grads[f'{algo} agent, fused, bf16{tag}'] / grads[base]:.2f}x")
        if bf16_refusal:
            print(f"  bf16 rows emulated: the team refuses precision='bf16' on this CPU ({bf16_refusal})")

        modules = eval_episode_seconds(1, r, plans=False)
        one_world, ten_worlds = eval_episode_seconds(1, r), eval_episode_seconds(10, r)
        print(f"\ngreedy evaluation episode ({EPISODE} steps, br-TD3, 3 agents): {one_world * 1e3:.0f} ms on one world "
              f"({modules * 1e3:.0f} ms through the policies' modules, the path before the actors' plans: "
              f"{modules / one_world:.2f}x), {ten_worlds * 1e3:.0f} ms per episode on 10 worlds side by side")

        print("\nOne run of the paper's protocol (1M joint steps, 3 x 5,000 gradient steps, 500 eval episodes on one world):")
        # br-TD3 explores with Gaussian noise (the configs' setting), br-SAC by sampling its policy.
        one, noisy, many = (collect[k] for k in ("team runner br-TD3, 3 agents, n_envs=1",
                                                 "  the same with Gaussian action noise",
                                                 "team runner br-TD3, 3 agents, n_envs=64"))
        for algo, label, rate, g in (
            ("br-TD3", "n_envs=1", noisy, grads["br-TD3 agent (dyadic, N=3), fused"]),
            ("br-SAC", "n_envs=1", one, grads["br-SAC agent (dyadic, N=3), fused"]),
            ("br-TD3", "n_envs=64", many, grads["br-TD3 agent (dyadic, N=3), fused"]),
            ("br-SAC", "n_envs=64", many, grads["br-SAC agent (dyadic, N=3), fused"]),
        ):
            collect_s, grad_s, eval_s = protocol_seconds(rate, g, one_world)
            total = collect_s + grad_s + eval_s
            batched = total - eval_s + PROTOCOL["eval_episodes"] * ten_worlds
            print(f"  {algo:<7} {label:<10} ~{total:,.0f} s = {total / 3600:.2f} h (collection {collect_s:,.0f} s, "
                  f"gradient steps {grad_s:,.0f} s, evaluation {eval_s:,.0f} s; ~{batched:,.0f} s evaluating on 10 worlds)")


if __name__ == "__main__":
    main()
