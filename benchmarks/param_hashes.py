"""Fingerprints of a short fixed-seed run of every algorithm, to show that a refactor changed no number.

For each algorithm (br-TD3 and br-SAC in both best-response forms, MADDPG, MASAC, ITD3, ISAC) a
team is built on 4 batched cooperative-collection worlds of 3 agents with seed 0 and small
settings, learns 400 transitions (about 340 gradient steps per agent), and is then evaluated
greedily for 4 episodes. One line per algorithm gives sha256 digests of

* ``params``: every agent's ``policy.state_dict()`` tensors in key order, and SAC's
  ``log_ent_coef`` (a learner attribute, not a policy parameter);
* ``buffers``: every agent's stored observations, actions, rewards, dones and timeouts;
* ``acts``: the team's greedy actions (``predict``, in the env's bounds) on a batch of observations;
* ``eval``: the per-agent returns, lengths and successes of the greedy evaluation.

Run it before and after a change and compare the outputs: they must be identical on the same
machine (same torch build, one thread)::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/param_hashes.py > /tmp/hashes_before.txt
    ...
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/param_hashes.py | diff /tmp/hashes_before.txt -

``--separate`` builds br-TD3, br-SAC, MADDPG and MASAC with ``policy_kwargs={"fused": False}``
(SB3's separate networks), the path that must reproduce the digests of the code before the fused
networks existed; ``--compare-fused`` instead trains each of them both ways and prints how far
the fused path's parameters are from the separate path's after the run (float summation order).

Only the public API is used (``sb3_br.algos``, ``sb3_br.evaluate_team``, ``envs.make_vec``), so
the script runs unchanged on both sides of a move of modules.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.noise import NormalActionNoise

import envs
from sb3_br import evaluate_team
from sb3_br.algos import get_algo

SMALL = {"learning_starts": 64, "batch_size": 32, "train_freq": 1, "gradient_steps": 1, "buffer_size": 2_000}
RUNS: dict[str, tuple[str, dict[str, Any]]] = {
    # Gaussian exploration for the deterministic actors (MADDPG brings its own default).
    "br_td3-dyadic": ("br_td3", {"br_mode": "dyadic", "noise": 0.1}),
    "br_td3-nature": ("br_td3", {"br_mode": "nature", "noise": 0.1}),
    "br_sac-dyadic": ("br_sac", {"br_mode": "dyadic"}),
    "br_sac-nature": ("br_sac", {"br_mode": "nature"}),
    "maddpg": ("maddpg", {}),
    "masac": ("masac", {}),
    "itd3": ("itd3", {"noise": 0.1}),
    "isac": ("isac", {}),
}
BUFFER_FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
FUSABLE = ("br_td3", "br_sac", "maddpg", "masac")  # the algorithms whose policies take fused=


def _digest(arrays: list[np.ndarray]) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(a)
        h.update(str((a.dtype, a.shape)).encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def train(algo: str, options: dict[str, Any], n_transitions: int, fused: bool | None = None) -> Any:
    """One team trained on the fixed settings (``fused``: the policies' ``fused``, ``None``: the default)."""
    options = dict(options)
    std = options.pop("noise", None)
    if std is not None:
        options["action_noise"] = NormalActionNoise(np.zeros(2), std * np.ones(2))
    if fused is not None and algo in FUSABLE:
        options["policy_kwargs"] = {"fused": fused}
    env = envs.make_vec("CooperativeCollection-v0", n_envs=4, n_agents=3)
    team = get_algo(algo)("MlpPolicy", env, seed=0, **SMALL, **options)
    team.learn(n_transitions)
    return team


def parameter_arrays(team: Any) -> list[np.ndarray]:
    """Every agent's policy tensors (state_dict order) and SAC's ``log_ent_coef``."""
    params = []
    for name in team.agent_names:
        learner = team.agents[name]
        params += [t.detach().cpu().numpy() for t in learner.policy.state_dict().values()]
        if getattr(learner, "log_ent_coef", None) is not None:
            params.append(learner.log_ent_coef.detach().cpu().numpy())
    return params


def fingerprint(algo: str, options: dict[str, Any], n_transitions: int, fused: bool | None = None) -> dict[str, str]:
    """Train one team on the fixed settings and return the digests of its parameters, buffers and evaluation."""
    team = train(algo, options, n_transitions, fused)
    buffers = []
    for name in team.agent_names:
        buffers += [getattr(team.agents[name].replay_buffer, f) for f in BUFFER_FIELDS]
    # A large goal radius, so that goals are reached and the returns tell the teams apart.
    eval_env = envs.make_vec("CooperativeCollection-v0", n_envs=2, n_agents=3, max_cycles=50, goal_radius=0.3)
    actions, _ = team.predict(eval_env.reset(seed=7)[0], deterministic=True)
    result = evaluate_team(team, eval_env, n_eval_episodes=4, seed=123)
    evaluation = [result.episode_rewards, result.episode_lengths, result.successes]
    return {"params": _digest(parameter_arrays(team)), "buffers": _digest(buffers),
            "acts": _digest(list(actions.values())), "eval": _digest(evaluation)}


def in_separate_layout(fused: Any, separate: Any) -> dict[str, th.Tensor]:
    """The fused policy's tensors under the separate policy's ``state_dict`` keys."""
    from sb3_br.common.ensemble import EnsembleBestResponse, EnsembleContinuousCritic, load_into_separate

    state = {}
    for name, module in fused.named_children():
        if isinstance(module, (EnsembleContinuousCritic, EnsembleBestResponse)):
            twin = copy.deepcopy(getattr(separate, name))  # a network only: SAC's actor holds graph tensors
            load_into_separate(twin, module)
            module = twin
        state.update({f"{name}.{key}": value for key, value in module.state_dict().items()})
    return state


def fused_distance(algo: str, options: dict[str, Any], n_transitions: int) -> tuple[float, float]:
    """``max |fused - separate|`` over every parameter of every agent after the same run, and the
    same divided by ``max |separate|``."""
    fused, separate = train(algo, options, n_transitions, True), train(algo, options, n_transitions, False)
    worst, scale = 0.0, 0.0
    for name in fused.agent_names:
        sep = separate.agents[name].policy
        mapped = in_separate_layout(fused.agents[name].policy, sep)
        for key, value in sep.state_dict().items():
            worst = max(worst, float((mapped[key] - value).abs().max()))
            scale = max(scale, float(value.abs().max()))
    return worst, worst / max(scale, 1e-12)


def main() -> None:
    """Print one line of digests per algorithm (or, with ``--compare-fused``, of distances)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--transitions", type=int, default=400, help="transitions each team learns")
    parser.add_argument("--separate", action="store_true", help='policy_kwargs={"fused": False} where it applies')
    parser.add_argument("--compare-fused", action="store_true", help="distance of fused to separate parameters")
    args = parser.parse_args()
    th.set_num_threads(1)
    for label, (algo, options) in RUNS.items():
        if args.compare_fused:
            if algo in FUSABLE:
                worst, relative = fused_distance(algo, options, args.transitions)
                print(f"{label:15s} max |fused - separate| {worst:.3g} (relative {relative:.3g})", flush=True)
            continue
        digests = fingerprint(algo, options, args.transitions, False if args.separate else None)
        print(f"{label:15s} " + " ".join(f"{k} {v}" for k, v in digests.items()), flush=True)


if __name__ == "__main__":
    main()
