"""One file per team: every agent's SB3 zip inside one zip, written atomically.

Layout of ``model.zip``::

    team.json          class, agents, format version (readable with ``unzip -p``)
    team.pkl           the team's own attributes (spaces, kwargs, counters), cloudpickled
    agents/{name}.zip  each learner's own SB3 save (parameters, optimizers, hyperparameters)

A write goes to a temporary file beside the target and is moved over it with ``os.replace``: an
interrupted save leaves the previous file intact, so a crash mid-run never breaks a checkpoint.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import pickle
import zipfile
from collections import deque
from typing import IO, TYPE_CHECKING, Any

import cloudpickle

from sb3_br.common.agent_view import AgentSpaceEnv
from sb3_br.common.utils import atomic_write
from sb3_br.common.vec_env import MultiAgentVecEnv, as_team_env

if TYPE_CHECKING:
    from sb3_br.common.team import TeamAlgorithm

FORMAT_VERSION = 1
# Team attributes that are rebuilt, not saved: the env, the learners (saved one by one), the logger.
_NOT_SAVED = ("env", "agents", "_logger", "_last_obs", "ep_info_buffer")


def _zip_path(path: str | os.PathLike) -> pathlib.Path:
    path = pathlib.Path(path)
    return path if path.suffix == ".zip" else path.with_name(path.name + ".zip")


def check_env_matches(team: TeamAlgorithm, env: MultiAgentVecEnv) -> None:
    """Refuse an env whose agents or spaces differ from the team's, saying which."""
    if list(env.agents) != list(team.agent_names):
        raise ValueError(f"The env's agents {env.agents} differ from the model's agents {team.agent_names}.")
    for name in team.agent_names:
        for kind, mine, theirs in (
            ("observation", team.observation_spaces[name], env.observation_spaces[name]),
            ("action", team.env_action_spaces[name], env.env_action_spaces[name]),
        ):
            if mine != theirs:
                raise ValueError(f"Agent {name!r}: the env's {kind} space {theirs} differs from the model's {mine}.")


def save_team(team: TeamAlgorithm, path: str | os.PathLike) -> pathlib.Path:
    """Write ``team`` to ``path`` (``.zip`` appended if missing), atomically."""
    state = {k: v for k, v in team.__dict__.items() if k not in _NOT_SAVED}
    meta = {"format_version": FORMAT_VERSION, "class": type(team).__name__, "agents": team.agent_names}
    agent_files = {}
    for name, learner in team.agents.items():
        buf = io.BytesIO()
        learner.save(buf)
        agent_files[name] = buf.getvalue()

    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("team.json", json.dumps(meta, indent=2))
            zf.writestr("team.pkl", cloudpickle.dumps(state))
            for name, data in agent_files.items():
                zf.writestr(f"agents/{name}.zip", data)

    return atomic_write(_zip_path(path), write)


def load_team(
    cls: type[TeamAlgorithm], path: str | os.PathLike, env: Any = None, device: str = "auto", **kwargs: Any
) -> TeamAlgorithm:
    """Load a team written by :func:`save_team`, checking ``env`` against it when given."""
    path = pathlib.Path(path)
    if not path.exists():
        path = _zip_path(path)
    if not path.exists():
        raise FileNotFoundError(f"No saved team at {path}.")
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("team.json"))
        if meta["class"] != cls.__name__:
            raise ValueError(f"{path} holds a {meta['class']} team; load it with {meta['class']}.load, not {cls.__name__}.")
        state = cloudpickle.loads(zf.read("team.pkl"))
        team = cls.__new__(cls)
        team.__dict__.update(state)
        team.__dict__.update(env=None, agents={}, _logger=None, _last_obs=None)
        team.device = device
        team.ep_info_buffer = deque(maxlen=team.stats_window_size)
        if env is not None:
            team_env = as_team_env(env)
            check_env_matches(team, team_env)
            team._set_spaces_from(team_env)
        for name in team.agent_names:
            space_env = None
            if team.env is not None:
                space_env = AgentSpaceEnv(team.observation_spaces[name], team.action_spaces[name], team.n_envs, name)
            learner = team.learner_class.load(
                io.BytesIO(zf.read(f"agents/{name}.zip")), env=space_env, device=device, **kwargs
            )
            team.agents[name] = learner
    team.set_logger(team.logger)
    team._eval_mode()
    return team


def save_replay_buffers(team: TeamAlgorithm, path: str | os.PathLike) -> pathlib.Path:
    """Write every agent's replay buffer into one zip of pickles, atomically."""
    buffers = {name: pickle.dumps(learner.replay_buffer) for name, learner in team.agents.items()}

    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("agents.json", json.dumps(list(buffers)))
            for name, data in buffers.items():
                zf.writestr(f"buffers/{name}.pkl", data)

    return atomic_write(path, write)


def load_replay_buffers(team: TeamAlgorithm, path: str | os.PathLike) -> None:
    """Load the buffers written by :func:`save_replay_buffers` into the matching agents."""
    with zipfile.ZipFile(path) as zf:
        names = json.loads(zf.read("agents.json"))
        if names != team.agent_names:
            raise ValueError(f"{path} holds buffers of agents {names}, but the model's agents are {team.agent_names}.")
        for name in names:
            buffer = pickle.loads(zf.read(f"buffers/{name}.pkl"))
            learner = team.agents[name]
            if buffer.n_envs != learner.n_envs:
                raise ValueError(
                    f"Agent {name!r}: the saved buffer holds {buffer.n_envs} worlds, the learner runs {learner.n_envs}."
                )
            buffer.device = learner.device
            learner.replay_buffer = buffer
