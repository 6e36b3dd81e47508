"""Robot side of a per-robot deployment: run one agent's exported actor with onnxruntime alone.

:func:`sb3_br.common.export.export_team` writes ``{agent}.onnx`` and ``{agent}.json`` for every
agent of a team. This module needs only ``numpy`` and ``onnxruntime`` (no torch, nothing else of
sb3-br): a robot may copy this one file beside its own two files and load them with
:func:`load_robot`. Acting stays decentralized as in training: the actor reads the robot's own
observation only (``docs/algorithms.md``).
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any

import numpy as np

# The format of ``{agent}.json``; a reader refuses a file of another format or a newer version.
FORMAT = "sb3-br-actor"
FORMAT_VERSION = 1


def decode_bounds(values: Any) -> np.ndarray:
    """Bounds from ``{agent}.json``: nested lists of numbers, ``"inf"`` and ``"-inf"`` for infinite ones."""
    return np.asarray(values, dtype=object).astype(np.float64)


def read_spec(path: str | os.PathLike) -> dict[str, Any]:
    """The parsed ``{agent}.json``; a one-line ``ValueError`` if it is no sb3-br actor description.

    :param path: the agent's json file
    """
    path = pathlib.Path(path)
    try:
        spec = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read the actor description {path}: {exc}") from None
    if not isinstance(spec, dict) or spec.get("format") != FORMAT:
        raise ValueError(f"{path} is not an sb3-br actor description (format {FORMAT!r}).")
    if int(spec.get("format_version", 0)) > FORMAT_VERSION:
        raise ValueError(f"{path} has format version {spec['format_version']}; this reader knows up to {FORMAT_VERSION}.")
    return spec


class RobotPolicy:
    """One agent's greedy actor: own observation in, action in the env's bounds out.

    The network and the mapping from [-1, 1] to the env's bounds are both inside the ONNX graph;
    this class checks the input, adds and removes the batch dimension and casts the dtypes.

    :param spec: the parsed ``{agent}.json``
    :param onnx_path: the agent's ``.onnx`` file
    :param providers: onnxruntime execution providers (default: CPU)
    """

    def __init__(self, spec: dict[str, Any], onnx_path: str | os.PathLike, providers: list[str] | None = None) -> None:
        import onnxruntime as ort

        self.spec = spec
        self.agent = str(spec["agent"])
        self.observation_shape = tuple(spec["observation_space"]["shape"])
        self.action_shape = tuple(spec["action_space"]["shape"])
        self.action_dtype = np.dtype(spec["action_space"]["dtype"])
        self.action_low = decode_bounds(spec["action_space"]["low"])
        self.action_high = decode_bounds(spec["action_space"]["high"])
        self._input = spec["onnx"]["input"]
        self._output = spec["onnx"]["output"]
        options = ort.SessionOptions()
        # A robot runs one small network per control step: one thread avoids a pool's wake-up cost.
        options.intra_op_num_threads = 1
        options.inter_op_num_threads = 1
        self.session = ort.InferenceSession(
            str(onnx_path), sess_options=options, providers=providers or ["CPUExecutionProvider"]
        )

    def __call__(self, observation: Any) -> np.ndarray:
        """Action for one observation ``obs_shape`` or a batch ``(n, *obs_shape)``.

        :param observation: the robot's own observation(s)
        :return: action ``action_shape`` or ``(n, *action_shape)``, in the env's bounds
        """
        obs = np.asarray(observation, dtype=np.float32)
        n = len(self.observation_shape)
        if obs.ndim not in (n, n + 1) or obs.shape[obs.ndim - n :] != self.observation_shape:
            raise ValueError(
                f"Observation of {self.agent!r} has shape {obs.shape}, expected {self.observation_shape} "
                f"or (n, *{self.observation_shape})."
            )
        single = obs.ndim == n
        batch = obs.reshape(1, *self.observation_shape) if single else obs
        (action,) = self.session.run([self._output], {self._input: np.ascontiguousarray(batch)})
        action = action.reshape(len(batch), *self.action_shape).astype(self.action_dtype)
        return action[0] if single else action

    def __repr__(self) -> str:
        return f"RobotPolicy(agent={self.agent!r}, obs {self.observation_shape} -> action {self.action_shape})"


def load_robot(path: str | os.PathLike, providers: list[str] | None = None) -> RobotPolicy:
    """Load one agent's exported actor from its ``{agent}.json`` (the ``.onnx`` file it names sits beside it).

    >>> act = load_robot("deploy/agent_0.json")
    >>> action = act(observation)          # numpy in, numpy out, no torch

    :param path: the agent's json file written by ``export_team`` / ``sb3-br export``
    :param providers: onnxruntime execution providers (default: CPU)
    :return: a callable observation -> action
    """
    path = pathlib.Path(path)
    spec = read_spec(path)
    onnx_path = path.parent / spec["onnx"]["file"]
    if not onnx_path.is_file():
        raise ValueError(f"{path} names {spec['onnx']['file']}, which is not beside it ({onnx_path} not found).")
    return RobotPolicy(spec, onnx_path, providers)
