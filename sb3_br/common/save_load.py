"""The files of a team, read and written (as SB3's ``save_util``): building the team is the team's.

Layout of ``model.zip``::

    team.json          class, agents, format version (readable with ``unzip -p``)
    team.pkl           the team's own attributes (spaces, kwargs, counters), cloudpickled
    agents/{name}.zip  each learner's own SB3 save (parameters, optimizers, hyperparameters)

and of a replay-buffer file: ``agents.json`` (the agent order) and ``buffers/{name}.pkl``.

Every write goes to a temporary file beside the target and is moved over it with ``os.replace``
(:func:`~sb3_br.common.utils.atomic_write`): an interrupted save leaves the previous file intact,
so a crash mid-run never breaks a checkpoint.
"""

from __future__ import annotations

import json
import os
import pathlib
import pickle
import zipfile
from dataclasses import dataclass
from typing import IO, Any

import cloudpickle

from sb3_br.common.utils import atomic_write

FORMAT_VERSION = 1


@dataclass
class TeamFile:
    """What :func:`load_team_zip` reads back.

    :param path: the file read
    :param meta: ``team.json``: ``format_version``, ``class`` (the team class name), ``agents``
    :param state: the team's saved attributes
    :param agent_files: agent -> the bytes of its learner's SB3 zip
    """

    path: pathlib.Path
    meta: dict[str, Any]
    state: dict[str, Any]
    agent_files: dict[str, bytes]


def zip_path(path: str | os.PathLike) -> pathlib.Path:
    """``path`` with ``.zip`` appended when it has another suffix or none (SB3's convention)."""
    path = pathlib.Path(path)
    return path if path.suffix == ".zip" else path.with_name(path.name + ".zip")


def save_team_zip(
    path: str | os.PathLike, class_name: str, state: dict[str, Any], agent_files: dict[str, bytes]
) -> pathlib.Path:
    """Write a team's file atomically (``.zip`` appended if missing) and return its path.

    :param class_name: the team class, checked on load
    :param state: the team's attributes to restore, cloudpickled
    :param agent_files: agent -> its learner's SB3 zip, in agent order
    """
    meta = {"format_version": FORMAT_VERSION, "class": class_name, "agents": list(agent_files)}

    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("team.json", json.dumps(meta, indent=2))
            zf.writestr("team.pkl", cloudpickle.dumps(state))
            for name, data in agent_files.items():
                zf.writestr(f"agents/{name}.zip", data)

    return atomic_write(zip_path(path), write)


def load_team_zip(path: str | os.PathLike) -> TeamFile:
    """Read a file written by :func:`save_team_zip` (``path`` with or without ``.zip``)."""
    path = pathlib.Path(path)
    if not path.exists():
        path = zip_path(path)
    if not path.exists():
        raise FileNotFoundError(f"No saved team at {path}.")
    with zipfile.ZipFile(path) as zf:
        meta = json.loads(zf.read("team.json"))
        state = cloudpickle.loads(zf.read("team.pkl"))
        agent_files = {name: zf.read(f"agents/{name}.zip") for name in meta["agents"]}
    return TeamFile(path, meta, state, agent_files)


def save_buffers_zip(path: str | os.PathLike, buffers: dict[str, Any]) -> pathlib.Path:
    """Write agent -> replay buffer (agent order kept) into one zip of pickles, atomically."""
    pickles = {name: pickle.dumps(buffer) for name, buffer in buffers.items()}

    def write(f: IO[bytes]) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("agents.json", json.dumps(list(pickles)))
            for name, data in pickles.items():
                zf.writestr(f"buffers/{name}.pkl", data)

    return atomic_write(path, write)


def load_buffers_zip(path: str | os.PathLike) -> dict[str, Any]:
    """Read the buffers written by :func:`save_buffers_zip`: agent -> buffer, in the saved order."""
    with zipfile.ZipFile(path) as zf:
        names = json.loads(zf.read("agents.json"))
        return {name: pickle.loads(zf.read(f"buffers/{name}.pkl")) for name in names}
