"""``sb3-br enjoy``: replay a trained team from the log layout, print each episode, optionally a GIF.

The episodes run in the evaluation env of the run (``env_kwargs.yml``: the evaluation kwargs, so
100-step episodes on the paper's protocol, with the run's own static goal layout), greedy unless
``--stochastic``. There is no screen here: results are printed, and ``--gif PATH`` saves the frames.
"""

from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from sb3_br.zoo.config import check_algo
from sb3_br.zoo.environments import episode_limit, make_env
from sb3_br.zoo.schema import validate_env_kwargs
from sb3_br.zoo.utils import ZooError, get_latest_run_id


@dataclass
class EnjoyOptions:
    """``enjoy`` flags (rl-zoo's names)."""

    algo: str
    env: str
    log_folder: str = "logs"
    exp_id: int = 0
    load_best: bool = False
    load_checkpoint: int | None = None
    n_timesteps: int = 1000
    gif: str | None = None
    stochastic: bool = False
    seed: int = 0
    env_kwargs: dict[str, Any] | None = None
    device: str = "auto"


def find_run(log_folder: str, algo: str, env_key: str, exp_id: int = 0) -> pathlib.Path:
    """``{log_folder}/{algo}/{env_key}_{exp_id}``, the latest run when ``exp_id`` is 0."""
    log_path = os.path.join(log_folder, algo)
    if exp_id == 0:
        exp_id = get_latest_run_id(log_path, env_key)
        if exp_id == 0:
            raise ZooError(f"no run of {algo} on {env_key} under {log_path}")
    run = pathlib.Path(log_path, f"{env_key}_{exp_id}")
    if not run.is_dir():
        raise ZooError(f"run folder {run} not found")
    return run


def model_path(run: pathlib.Path, env_key: str, load_best: bool, load_checkpoint: int | None) -> pathlib.Path:
    """The model file to load: the final model, ``best_model.zip`` or a checkpoint."""
    if load_checkpoint is not None:
        path = run / f"rl_model_{load_checkpoint}_steps.zip"
    elif load_best:
        path = run / "best_model.zip"
    else:
        path = run / f"{env_key}.zip"
    if not path.is_file():
        raise ZooError(f"model file {path} not found")
    return path


def run_env_kwargs(run: pathlib.Path, env_key: str) -> tuple[str, dict[str, Any]]:
    """The env id and evaluation kwargs the run recorded in ``{env_key}/env_kwargs.yml``."""
    path = run / env_key / "env_kwargs.yml"
    if not path.is_file():
        raise ZooError(f"{path} not found: the run folder is incomplete")
    data = yaml.safe_load(path.read_text())
    return str(data["env_id"]), dict(data.get("eval") or data.get("train") or {})


def enjoy(opts: EnjoyOptions) -> list[dict[str, Any]]:
    """Play ``opts.n_timesteps`` steps with the saved team; print and return one dict per episode."""
    algo_cls = check_algo(opts.algo)
    run = find_run(opts.log_folder, opts.algo, opts.env, opts.exp_id)
    path = model_path(run, opts.env, opts.load_best, opts.load_checkpoint)
    env_id, kwargs = run_env_kwargs(run, opts.env)
    if opts.env_kwargs:
        validate_env_kwargs(opts.env_kwargs, "--env-kwargs", env_id)
        kwargs.update(opts.env_kwargs)
    if opts.n_timesteps < 1:
        raise ZooError(f"-n/--n-timesteps must be at least 1, got {opts.n_timesteps}")
    try:  # the same builder as train's (particle worlds and mpe2:<name>)
        env = make_env(env_id, render_mode="rgb_array" if opts.gif else None, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ZooError(f"cannot build {env_id} with {run / opts.env / 'env_kwargs.yml'}: {exc}") from None
    try:
        model = algo_cls.load(path, device=opts.device)
    except ValueError as exc:  # not a team file, a damaged one, another algorithm's: one line, exit 2
        raise ZooError(str(exc)) from None
    shown = {k: v for k, v in kwargs.items() if k != "goals"}  # the layout itself is long and not telling
    print(f"Loaded {path} ({env_id}, {shown}{', static goal layout of the run' if 'goals' in kwargs else ''})")

    frames: list[np.ndarray] = []
    episodes: list[dict[str, Any]] = []
    obs, _ = env.reset(seed=opts.seed)
    if opts.gif:
        frames.append(env.render())
    returns = dict.fromkeys(env.possible_agents, 0.0)
    length = 0
    last = dict(obs)  # an agent that left the episode early keeps its last observation (it is not asked to act)
    for _ in range(opts.n_timesteps):
        last.update(obs)
        actions, _ = model.predict(last, deterministic=not opts.stochastic)
        obs, rewards, terms, truncs, infos = env.step({agent: actions[agent] for agent in env.agents})
        if opts.gif:
            frames.append(env.render())
        length += 1
        for agent, r in rewards.items():
            returns[agent] += float(r)
        if any(terms.values()) or any(truncs.values()):
            success = bool(next(iter(infos.values())).get("success", False))
            episode = {"episode": len(episodes) + 1, "length": length, "success": success, "returns": dict(returns),
                       "reward_per_step": float(np.mean(list(returns.values()))) / length}
            episodes.append(episode)
            per_agent = ", ".join(f"{a} {r:.1f}" for a, r in returns.items())
            print(f"Episode {episode['episode']}: length {length}, success {success}, "
                  f"return {per_agent}, reward/step {episode['reward_per_step']:.3f}")
            obs, _ = env.reset()
            last = dict(obs)
            returns = dict.fromkeys(env.possible_agents, 0.0)
            length = 0
    if episodes:
        rate = np.mean([e["success"] for e in episodes])
        mean_rps = np.mean([e["reward_per_step"] for e in episodes])
        print(f"{len(episodes)} episodes: success rate {rate:.0%}, mean reward/step {mean_rps:.3f}")
    else:
        print(f"No episode finished within {opts.n_timesteps} steps (episode length {episode_limit(env)}).")
    if opts.gif:
        from envs.render import save_gif

        fps = float(env.metadata.get("render_fps", 25))
        tmp = pathlib.Path(opts.gif).with_name(f".{pathlib.Path(opts.gif).name}.tmp.gif")
        save_gif(frames, tmp, fps=fps)
        os.replace(tmp, opts.gif)  # atomic: a reader never sees half a GIF
        print(f"Saved {len(frames)} frames to {opts.gif}")
    env.close()
    return episodes
