"""Gradient phase of one paper run with the learners in the team's process (``local``) and each in a
worker process of its own (``process``), in one run.

The team is the protocol's br-TD3-d on ``CooperativeCollection-v0`` (the zoo config: 3 agents,
batch 1,024, (64, 64) networks). Both teams are built with the same seed and collect the same
transitions without training; then each runs the run's gradient phase -- the protocol's 5,000
gradient steps per agent scaled by ``--budget``, in rounds of 5 steps for every agent, as every 5th
episode asks -- through the team's ``train_agents``. ``local`` trains the three agents one after
another; ``process`` sends the three rounds at once and waits for them. The phases alternate
``--repeats`` times (so that the machine's drift hits both alike) and the medians are printed with
their ratio. Every process runs one torch thread; on 2 cores the ratio can reach 2 (3 agents
share the cores instead of queueing on one). At the end the two teams' actors are checked to be
bit-identical.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/learner_processes.py              # budget 0.1
    OMP_NUM_THREADS=1 taskset -c 0,1 .venv/bin/python benchmarks/learner_processes.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch as th

import envs
from sb3_br.common.team import TeamAlgorithm
from sb3_br.zoo.config import load_run_config

ENV_KEY = "CooperativeCollection-v0"
PROTOCOL_STEPS = 5_000  # gradient steps per agent in one run of the protocol (1e6 / 200 / 5 rounds x 5 steps)
ROUND = 5


def build(mode: str, n_collect: int, n_envs: int, seed: int) -> TeamAlgorithm:
    """The protocol's br-TD3-d team with ``learners=mode``, its buffers filled with ``n_collect`` transitions."""
    cfg = load_run_config("br_td3", ENV_KEY, hyperparams={"br_mode": "dyadic"})
    env = envs.make_vec(cfg.env_id, n_envs, **cfg.env_kwargs)
    team_env_agents = [f"agent_{i}" for i in range(cfg.env_kwargs["n_agents"])]
    policy, kwargs = cfg.model_kwargs([2] * len(team_env_agents), team_env_agents)
    kwargs["learning_starts"] = n_collect + 1  # collect only: the gradient phase is timed on its own
    team = cfg.algo_class(policy, env, seed=seed, learners=mode, **kwargs)
    team.learn(n_collect)
    team.train_agents(ROUND)  # the first round also carries every collected row to the workers: not timed
    return team


def cpu_seconds(team: TeamAlgorithm) -> list[float]:
    """CPU seconds used so far by the processes that train: this one (``local``) or each worker (Linux's /proc)."""
    pids = [getattr(handle, "pid", None) for handle in team._handles.values()]
    if None in pids:
        return [time.process_time()]
    ticks = os.sysconf("SC_CLK_TCK")
    used = []
    for pid in pids:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        used.append((int(fields[11]) + int(fields[12])) / ticks)  # utime + stime
    return used


def gradient_phase(team: TeamAlgorithm, n_rounds: int) -> tuple[float, list[float]]:
    """Wall seconds for ``n_rounds`` rounds of :data:`ROUND` gradient steps of every agent, and the
    CPU seconds each training process spent on them."""
    cpu = cpu_seconds(team)
    start = time.perf_counter()
    for _ in range(n_rounds):
        team.train_agents(ROUND)
    wall = time.perf_counter() - start
    return wall, [after - before for before, after in zip(cpu, cpu_seconds(team))]


def main() -> None:
    """Build both teams, time their gradient phases alternately, print the medians and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=0.1, help="fraction of the protocol's 5,000 steps per agent")
    parser.add_argument("--repeats", type=int, default=3, help="gradient phases of each mode (medians are printed)")
    parser.add_argument("--collect", type=int, default=8_192, help="transitions in each agent's buffer")
    parser.add_argument("--n-envs", type=int, default=8, help="worlds that collect them")
    args = parser.parse_args()
    th.set_num_threads(1)
    n_rounds = max(1, round(PROTOCOL_STEPS * args.budget / ROUND))
    teams = {mode: build(mode, args.collect, args.n_envs, seed=0) for mode in ("local", "process")}
    phases: dict[str, list[float]] = {mode: [] for mode in teams}
    cpus: dict[str, list[list[float]]] = {mode: [] for mode in teams}
    for _ in range(args.repeats):
        for mode, team in teams.items():
            wall, cpu = gradient_phase(team, n_rounds)
            phases[mode].append(wall)
            cpus[mode].append(cpu)
            print(f"  {mode:<7} {wall:6.2f} s wall, CPU s per training process: "
                  f"{' '.join(f'{c:.2f}' for c in cpu)}", flush=True)
    same = all(
        all(th.equal(a, b) for a, b in zip(teams["local"].agents[name].policy.actor.state_dict().values(),
                                           teams["process"].agents[name].policy.actor.state_dict().values()))
        for name in teams["local"].agent_names
    )
    for team in teams.values():
        team.close()
    local, process = (statistics.median(phases[mode]) for mode in ("local", "process"))
    n_agents = teams["local"].n_agents
    steps = n_rounds * ROUND
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"\nGradient phase of one br-TD3-d protocol run at budget {args.budget:g}: {n_agents} agents x {steps:,} "
          f"steps (batch 1,024) in rounds of {ROUND}, {cores} cores, 1 torch thread per process, torch "
          f"{th.__version__}, median of {args.repeats}:")
    print(f"  local   (one process, agents in turn)      {local:7.2f} s  ({1e3 * local / n_rounds:6.1f} ms per round)")
    print(f"  process (one worker per agent, in parallel) {process:7.2f} s  ({1e3 * process / n_rounds:6.1f} ms per round)")
    print(f"  speed-up local / process: {local / process:.2f}x; actors bit-identical: {same}")
    # What the phase needs of the machine, whatever else runs on it: with the workers' CPU seconds
    # on `cores` free cores the phase takes at least max(sum / cores, largest worker).
    local_cpu = statistics.median(sum(c) for c in cpus["local"])
    work = [statistics.median(c[i] for c in cpus["process"]) for i in range(n_agents)]
    bound = max(sum(work) / max(cores or 1, 1), max(work))
    print(f"  CPU seconds: local {local_cpu:.2f} in one process; process {sum(work):.2f} over {n_agents} workers "
          f"(largest {max(work):.2f}): on {cores} free cores at best {bound:.2f} s, {local_cpu / bound:.2f}x local's CPU")


if __name__ == "__main__":
    main()
