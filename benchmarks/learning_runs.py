"""The learning tests' runs, printed: each algorithm's greedy success and reward beside a random team's.

    .venv/bin/python benchmarks/learning_runs.py [--algos br_td3 br_sac maddpg itd3] [--record FILE]

The same runs as ``tests/test_learning.py`` (:func:`sb3_br.presets.easy_learning_run`: the easy
world, seed 0, 50 greedy evaluation episodes on seed 123), one after another with one torch thread.
The test asserts a margin over the random team; this prints the numbers the README quotes.
"""

from __future__ import annotations

import argparse
import time

import torch as th

from sb3_br.common.measured import add_record_option, record_stdout
from sb3_br.presets import EASY_EVAL_EPISODES, EASY_LEARNING_RUNS, easy_learning_run


def main() -> None:
    """Run each algorithm's learning run and print one row per algorithm."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=sorted(EASY_LEARNING_RUNS), choices=sorted(EASY_LEARNING_RUNS))
    add_record_option(parser)
    args = parser.parse_args()
    th.set_num_threads(1)
    with record_stdout(args.record):
        print(f"{'algorithm':<9} {'transitions':>11} {'success':>8} {'random':>7} {'reward':>8} {'random':>8} {'wall s':>7}"
              f"   ({EASY_EVAL_EPISODES} greedy episodes each, seed 0)")
        for algo in args.algos:
            start = time.perf_counter()
            trained, random_team = easy_learning_run(algo, seed=0)
            wall = time.perf_counter() - start
            print(f"{algo:<9} {EASY_LEARNING_RUNS[algo][0]:>11,} {trained.success_rate:>8.0%} {random_team.success_rate:>7.0%} "
                  f"{trained.mean_reward:>8.2f} {random_team.mean_reward:>8.2f} {wall:>7.0f}", flush=True)


if __name__ == "__main__":
    main()
