"""Joint steps per second: mpe2 simple_spread vs the project's particle world, single and batched, and VMAS.

    .venv/bin/python benchmarks/env_throughput.py [--seconds 0.5] [--repeats 5] [--device cpu|cuda]

A joint step is one step of one world (all N = 3 agents act); a batched call of B worlds counts B.
Each row times random actions in [-1, 1] (mpe2: [0, 1], its continuous action space), episode
resets included (mpe2 at its default max_cycles = 25, ours at 200, VMAS at 100), and reports the
median of ``--repeats`` timed windows. The VMAS rows (``vmas:navigation``, N = 3, extra ``[vmas]``)
step through the adapter (``envs.make_vec("vmas:navigation", ...)``: numpy in and out, as the team
sees it) on ``--device`` (CUDA by default where torch sees a GPU), each call of B worlds one torch step.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

import envs
from sb3_br.common.measured import add_record_option, record_stdout

StepFn = Callable[[], int]  # runs one call, returns the world-steps it made


def _mpe2_stepper(rng: np.random.Generator) -> StepFn:
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=3, continuous_actions=True)
    env.reset(seed=0)
    dim = env.action_space(env.possible_agents[0]).shape

    def step() -> int:
        if not env.agents:
            env.reset()
        env.step({a: rng.random(dim, dtype=np.float32) for a in env.agents})
        return 1

    return step


def _single_stepper(rng: np.random.Generator) -> StepFn:
    env = envs.make("CooperativeCollection-v0", n_agents=3)
    env.reset(seed=0)

    def step() -> int:
        if not env.agents:
            env.reset()
        env.step({a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents})
        return 1

    return step


def _vec_stepper(rng: np.random.Generator, n_envs: int) -> StepFn:
    env = envs.make_vec("CooperativeCollection-v0", n_envs=n_envs, n_agents=3)
    env.reset(seed=0)
    # Pre-drawn action batches, cycled: drawing 3·B·2 numbers is the policy's cost, not the env's.
    pool = [{a: rng.uniform(-1.0, 1.0, (n_envs, 2)).astype(np.float32) for a in env.agents} for _ in range(16)]
    k = 0

    def step() -> int:
        nonlocal k
        env.step(pool[k % 16])
        k += 1
        return n_envs

    return step


def _vmas_stepper(rng: np.random.Generator, n_envs: int, device: str) -> StepFn:
    env = envs.make_vec("vmas:navigation", n_envs=n_envs, n_agents=3, seed=0, device=device, max_steps=100)
    env.reset(seed=0)
    pool = [{a: rng.uniform(-1.0, 1.0, (n_envs, 2)).astype(np.float32) for a in env.possible_agents} for _ in range(16)]
    k = 0

    def step() -> int:
        nonlocal k
        env.step(pool[k % 16])
        k += 1
        return n_envs

    return step


def _default_device() -> str:
    import torch

    return "cuda" if torch.cuda.is_available() else "cpu"


def measure(step: StepFn, seconds: float, repeats: int) -> float:
    """Median over ``repeats`` windows of ``seconds`` each of world-steps per second."""
    for _ in range(20):  # warm-up: first calls allocate and fill caches
        step()
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            for _ in range(10):
                n += step()
        rates.append(n / elapsed)
    return statistics.median(rates)


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=0.5, help="length of one timed window")
    parser.add_argument("--repeats", type=int, default=5, help="timed windows per row (median reported)")
    parser.add_argument("--device", default=None, help="VMAS's device (default: cuda where available, else cpu)")
    parser.add_argument("--vmas-envs", type=int, nargs="+", default=[1, 16, 64, 256, 1024],
                        help="batch sizes of the VMAS rows")  # fmt: skip
    add_record_option(parser)
    args = parser.parse_args()
    with record_stdout(args.record):
        rng = np.random.default_rng(0)
        rows: list[tuple[str, float]] = []
        try:
            rows.append(
                ("mpe2 simple_spread_v3 (N=3, continuous)", measure(_mpe2_stepper(rng), args.seconds, args.repeats))
            )
        except ImportError:
            print("mpe2 is not installed: its row is skipped (pip install mpe2)")
        rows.append(("envs parallel_env (N=3)", measure(_single_stepper(rng), args.seconds, args.repeats)))
        for n_envs in (1, 16, 64, 256):
            rows.append((f"envs make_vec n_envs={n_envs}", measure(_vec_stepper(rng, n_envs), args.seconds, args.repeats)))
        try:
            device = args.device or _default_device()
            for n_envs in args.vmas_envs:
                rate = measure(_vmas_stepper(rng, n_envs, device), args.seconds, args.repeats)
                rows.append((f"vmas:navigation n_envs={n_envs} ({device})", rate))
        except ImportError:
            print('vmas is not installed: its rows are skipped (pip install "sb3-br[vmas]")')
        base = rows[0][1] if rows[0][0].startswith("mpe2") else None
        print(f"{'env':<42} {'joint steps/s':>14} {'x mpe2':>8}")
        for name, rate in rows:
            ratio = f"{rate / base:8.1f}" if base else f"{'-':>8}"
            print(f"{name:<42} {rate:14,.0f} {ratio}")


if __name__ == "__main__":
    main()
