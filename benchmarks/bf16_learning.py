"""Does ``precision="bf16"`` learn as float32 does? The easy learning runs, 3 seeds each way, side by side.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bf16_learning.py [--algos br_td3 br_sac] [--seeds 0 1 2] [--record FILE]

Each run is the learning tests' (:func:`sb3_br.presets.easy_learning_run`: the easy world, 50 greedy
evaluation episodes on seed 123) with the team's ``precision`` float32 or bf16, seeds and precisions
interleaved. Printed per algorithm: every run's success rate, mean reward and wall time, and whether
the bf16 runs' mean lies within the float32 runs' seed-to-seed spread (their min-max). Not a CI test
(minutes per run). On a CPU without AVX-512 BF16 / AMX the team refuses bf16; this script then runs
it anyway, autocast emulating bfloat16 (the same rounding, no speed-up), and says so.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch as th

from sb3_br.common import compute
from sb3_br.common.measured import add_record_option, record_stdout
from sb3_br.presets import EASY_EVAL_EPISODES, EASY_LEARNING_RUNS, easy_learning_run


def main() -> None:
    """Run every (algorithm, seed, precision) and print the comparison."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algos", nargs="+", default=["br_td3", "br_sac"], choices=sorted(EASY_LEARNING_RUNS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    add_record_option(parser)
    args = parser.parse_args()
    th.set_num_threads(1)
    with record_stdout(args.record):
        try:
            compute.check_precision("bf16", "cpu")
            emulated = ""
        except ValueError as error:
            compute.cpu_has_bf16 = lambda: True  # type: ignore[assignment]  # this process only
            emulated = f" (emulated: {error})"
        print(f"bf16 on this CPU{emulated or ': native'}; {EASY_EVAL_EPISODES} greedy episodes per run")
        print(f"{'algorithm':<9} {'precision':<9} {'seed':>4} {'success':>8} {'reward':>8} {'wall s':>7}")
        for algo in args.algos:
            results: dict[str, list[tuple[float, float]]] = {"float32": [], "bf16": []}
            for seed in args.seeds:
                for precision in results:
                    start = time.perf_counter()
                    trained, _ = easy_learning_run(algo, seed=seed, precision=precision)
                    wall = time.perf_counter() - start
                    results[precision].append((trained.success_rate, trained.mean_reward))
                    print(f"{algo:<9} {precision:<9} {seed:>4} {trained.success_rate:>8.0%} "
                          f"{trained.mean_reward:>8.2f} {wall:>7.0f}", flush=True)
            for k, what in ((0, "success"), (1, "reward")):
                f32 = [r[k] for r in results["float32"]]
                b16 = statistics.mean(r[k] for r in results["bf16"])
                inside = min(f32) <= b16 <= max(f32)
                print(f"  {algo} {what}: float32 mean {statistics.mean(f32):.3g} (seeds {min(f32):.3g} to "
                      f"{max(f32):.3g}), bf16 mean {b16:.3g}: {'within' if inside else 'OUTSIDE'} the float32 spread")


if __name__ == "__main__":
    main()
