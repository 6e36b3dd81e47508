"""``sb3-br export``: a trained team of the log layout as one ONNX actor and one json per robot.

The run and the model file are found as ``sb3-br enjoy`` finds them (latest run unless
``--exp-id``; the final model unless ``--load-best`` or ``--load-checkpoint``); the files are
those of :func:`sb3_br.common.export.export_team`.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

from sb3_br.common.export import DEFAULT_OPSET, export_team
from sb3_br.zoo.config import check_algo
from sb3_br.zoo.enjoy import find_run, model_path
from sb3_br.zoo.utils import ZooError


@dataclass
class ExportOptions:
    """``export`` flags (rl-zoo's names for the run lookup, as ``enjoy``).

    :param algo: registry name (``--algo``)
    :param env: env key of the run (``--env``)
    :param log_folder: the log folder of ``sb3-br train``
    :param exp_id: run number (0: the latest)
    :param load_best: export ``best_model.zip`` instead of the final model
    :param load_checkpoint: export ``rl_model_{N}_steps.zip``
    :param output: folder of the ``{agent}.onnx`` / ``{agent}.json`` files
    :param opset: ONNX opset version
    :param device: torch device to load the model on
    """

    algo: str
    env: str
    log_folder: str = "logs"
    exp_id: int = 0
    load_best: bool = False
    load_checkpoint: int | None = None
    output: str = "deploy"
    opset: int = DEFAULT_OPSET
    device: str = "cpu"


def export_run(opts: ExportOptions) -> dict[str, pathlib.Path]:
    """Export the model of a run; prints one line per agent and returns agent -> ``.onnx`` path."""
    algo_cls = check_algo(opts.algo)
    run = find_run(opts.log_folder, opts.algo, opts.env, opts.exp_id)
    path = model_path(run, opts.env, opts.load_best, opts.load_checkpoint)
    try:
        model = algo_cls.load(path, device=opts.device)
    except ValueError as exc:  # not a team file, a damaged one, another algorithm's: one line, exit 2, as enjoy
        raise ZooError(str(exc)) from None
    try:
        paths = export_team(model, opts.output, opset=opts.opset)
    except (ValueError, ImportError) as exc:  # a bad opset or folder, or onnx not installed: one line
        raise ZooError(str(exc)) from None
    print(f"Exported {path} ({type(model).__name__}, {model.num_timesteps} timesteps) to {opts.output}:")
    for agent, onnx_path in paths.items():
        print(f"  {agent}: {onnx_path} + {onnx_path.with_suffix('.json').name}")
    return paths
