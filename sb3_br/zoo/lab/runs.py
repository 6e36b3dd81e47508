"""One cell of a grid: what it trains (:class:`RunSpec`), its training (:func:`run_one`) and its record.

A cell is a column (an algorithm with fixed hyperparameters, :class:`Column`), a setting and a
seed. It trains with its config into its run folder (the train layout: models and buffers, never
committed); the run is finished when its ``done.json`` exists, written atomically after the model
and the evaluations (an interrupted run leaves none and starts again). As soon as it finishes, its
*record* goes into the records folder::

    {records}/{setting}/{label}/seed_{seed}.evaluations.npz   copy of the run's evaluations.npz
    {records}/{setting}/{label}/seed_{seed}.json              RunSummary + the run's settings, written last

A record (or a run folder) made with other settings is a one-line error, never silently mixed
in. :mod:`sb3_br.zoo.lab.grid` runs every cell of a grid (``sb3-br reproduce``, ``sb3-br study``),
on local processes or as Ray tasks (:mod:`sb3_br.zoo.lab.ray_backend`), through :func:`run_one`.
"""

from __future__ import annotations

import json
import pathlib
import shutil
from dataclasses import dataclass, field
from typing import Any

from sb3_br.algos import ALGOS
from sb3_br.common.provenance import provenance
from sb3_br.zoo.config import RunConfig
from sb3_br.zoo.environments import default_episode_length
from sb3_br.zoo.exp_manager import DEFAULT_EVAL_FREQ, ExperimentManager, TrainOptions
from sb3_br.zoo.lab.run_summary import RunSummary, collect_run, summary_path
from sb3_br.zoo.utils import ZooError, write_text

DONE_FILE = "done.json"


@dataclass(frozen=True)
class Column:
    """One column of Table 1: a registered algorithm with fixed hyperparameters."""

    label: str
    algo: str
    title: str
    params: dict[str, Any] = field(default_factory=dict)


COLUMNS = {
    c.label: c
    for c in (
        Column("maddpg", "maddpg", "MADDPG"),
        Column("masac", "masac", "MASAC"),
        Column("br_td3-d", "br_td3", "br-TD3-d", {"br_mode": "dyadic"}),
        Column("br_td3-n", "br_td3", "br-TD3-n", {"br_mode": "nature"}),
        Column("br_sac-d", "br_sac", "br-SAC-d", {"br_mode": "dyadic"}),
        Column("br_sac-n", "br_sac", "br-SAC-n", {"br_mode": "nature"}),
        Column("itd3", "itd3", "ITD3"),
        Column("isac", "isac", "ISAC"),
        Column("ippo", "ippo", "IPPO"),
        Column("mappo", "mappo", "MAPPO"),
        Column("ppo_supersuit", "ppo_supersuit", "SB3 PPO + SuperSuit"),
    )
}


def resolve_column(label: str) -> Column:
    """A Table 1 label (``br_td3-d``, ...) or any registered algorithm name; ``ZooError`` otherwise."""
    column = COLUMNS.get(label) or (Column(label, label, label) if label in ALGOS else None)
    if column is None:
        raise ZooError(f"unknown algorithm {label!r}; known: {', '.join([*COLUMNS, *sorted(set(ALGOS) - set(COLUMNS))])}")
    if column.algo not in ALGOS:
        raise ZooError(f"algorithm {column.algo!r} (column {label}) is not registered; "
                       f"registered: {', '.join(sorted(ALGOS))}")
    return column



# The best-response options whose Python defaults are the paper's method (docs/algorithms.md,
# "Anchored best response"). A study row that means the paper's method names these values, whatever the
# zoo's entries default to; a run that names them is the run that left them out, and the records made
# before they were named keep matching.
PAPER_BR_OPTIONS: dict[str, Any] = {"br_anchor": 0, "br_leader_gradient": True, "br_target": "br", "br_search": 0,
                                     "leader_search": 0}


def without_paper_br_options(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """``hyperparams`` without the keys of :data:`PAPER_BR_OPTIONS` that hold the paper's value."""
    def paper_valued(key: str, value: Any) -> bool:
        paper = PAPER_BR_OPTIONS[key]
        # Types first: True == 1 and False == 0 in Python, and neither is the paper's value of another key.
        same_kind = type(value) is type(paper) or (type(paper) is int and type(value) is float)
        return same_kind and value == paper
    return {k: v for k, v in hyperparams.items() if not (k in PAPER_BR_OPTIONS and paper_valued(k, v))}



@dataclass
class RunSpec:
    """One cell of the grid: column, setting, seed, its run folder, its full settings and its records folder.

    :param fingerprint: the numerics fingerprint of the machine that trains the cell, where the process
        that hands it out has it (the grid's parent, for its worker processes on the same machine);
        ``None``: the training process computes its own (:func:`~sb3_br.common.provenance.numerics_fingerprint`)
    """

    column: Column
    setting: str
    seed: int
    path: pathlib.Path
    cfg: RunConfig
    records: pathlib.Path
    command: str = "reproduce"
    fingerprint: str | None = None

    @property
    def name(self) -> str:
        """``label setting seed s`` for progress lines."""
        return f"{self.column.label} {self.setting} seed {self.seed}"

    @property
    def record_path(self) -> pathlib.Path:
        """The cell's record: ``{records}/{setting}/{label}/seed_{seed}.json``."""
        return summary_path(self.records, self.setting, self.column.label, self.seed)

    def settings(self) -> dict[str, Any]:
        """What must match for a finished run to count (stored in its ``done.json``): the hyperparameters
        less the best-response options at the paper's values (:func:`without_paper_br_options`)."""
        return {"label": self.column.label, "algo": self.cfg.algo, "env_key": self.cfg.env_key, "seed": self.seed,
                "hyperparams": without_paper_br_options(self.cfg.hyperparams)}

    def stored_settings(self) -> dict[str, Any]:
        """:meth:`settings` as a JSON file holds them (tuples as lists): what a stored record is compared with."""
        return json.loads(json.dumps(self.settings()))


def require_evaluations(cfg: RunConfig, name: str) -> None:
    """Refuse a run that would end without an evaluation: its record needs at least one.

    :param name: the cell, for the message
    """
    every = int(cfg.hyperparams.get("eval_every_episodes", 0))
    max_cycles = int(cfg.env_kwargs.get("max_cycles", default_episode_length(cfg.env_id)))
    episodes = cfg.n_timesteps // max(max_cycles, 1)
    if every > 0 and episodes < every:
        raise ZooError(f"{name}: {cfg.n_timesteps} timesteps give about {episodes} exploration episodes, fewer than "
                       f"eval_every_episodes={every}: the run would have no evaluation (raise the budget)")
    if every <= 0 and cfg.n_timesteps < DEFAULT_EVAL_FREQ:
        raise ZooError(f"{name}: {cfg.n_timesteps} timesteps, fewer than one evaluation period ({DEFAULT_EVAL_FREQ}): "
                       "the run would have no evaluation (set eval_every_episodes)")


def _differences(stored: Any, wanted: Any, prefix: str = "") -> list[str]:
    """The dotted keys where two settings mappings differ (for the one-line mismatch error)."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        return [d for k in sorted(set(stored) | set(wanted), key=str)
                for d in _differences(stored.get(k), wanted.get(k), f"{prefix}{k}.")]
    return [] if stored == wanted else [prefix.rstrip(".")]


def _check_settings(stored: Any, spec: RunSpec, where: pathlib.Path, hint: str) -> None:
    wanted = spec.stored_settings()
    if stored != wanted:
        keys = _differences(stored, wanted) or ["settings"]
        shown = ", ".join(keys[:4]) + (f" and {len(keys) - 4} more" if len(keys) > 4 else "")
        raise ZooError(f"{where} was made with other settings than this call's ({shown} differ); {hint}")


@dataclass(frozen=True)
class Record:
    """A finished cell's record: its summary file and what it holds."""

    path: pathlib.Path
    summary: RunSummary

    @property
    def evaluations(self) -> pathlib.Path | None:
        """The record's copy of the run's ``evaluations.npz``."""
        return self.summary.evaluations_path(self.path)


def read_record(spec: RunSpec) -> Record | None:
    """The cell's record, or ``None`` when it has none; a ``ZooError`` when it was made with other settings."""
    path = spec.record_path
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        summary = RunSummary.from_dict(data, source=str(path))
    except ValueError as exc:  # json's errors are ValueErrors too
        raise ZooError(f"{path}: not a run record: {exc}") from None
    _check_settings(data.get("settings"), spec, path, "use another --records folder or the same settings")
    record = Record(path, summary)
    if record.evaluations is None or not record.evaluations.is_file():
        raise ZooError(f"{path}: its evaluations file {summary.evaluations} is missing; restore it or delete the record")
    return record


def read_done(spec: RunSpec) -> dict[str, Any] | None:
    """The run folder's completion mark, or ``None`` when it has not finished; refuses other settings."""
    path = spec.path / DONE_FILE
    if not path.is_file():
        return None
    done = json.loads(path.read_text())
    _check_settings(done.get("settings"), spec, path, "use another -f folder or the same settings")
    return done


def write_record(spec: RunSpec) -> Record:
    """Record the finished run folder of ``spec`` (npz copy first, summary last, both atomic)."""
    try:
        path = collect_run(spec.path, spec.records, spec.setting, spec.column.label, spec.seed,
                           settings=spec.stored_settings())
    except ValueError as exc:
        raise ZooError(f"{spec.name}: cannot record the run: {exc}") from None
    return Record(path, RunSummary.from_json(path))


def run_one(spec: RunSpec, device: str = "auto", single_thread: bool = False) -> Record:
    """Train one cell into its run folder, mark it finished (``done.json``, with the
    :func:`~sb3_br.common.provenance.provenance` of the process that trained it) and write its record right away."""
    if single_thread:
        import torch as th

        th.set_num_threads(1)  # the grid's processes already fill the cores
    if spec.path.exists():
        shutil.rmtree(spec.path)  # an interrupted run: start it again from scratch
    opts = TrainOptions(seed=spec.seed, save_path=str(spec.path), verbose=0, device=device)
    command = f"sb3-br {spec.command} (run {spec.name})"
    result = ExperimentManager(spec.cfg, opts, args_record={spec.command: spec.name}, command=command).run()
    n_evals = 0 if result.eval_callback is None else result.eval_callback.n_evaluations
    done = {"settings": spec.settings(), "d_ex": result.d_ex, "d_ev": result.d_ev, "n_evaluations": n_evals,
            "num_timesteps": int(result.model.num_timesteps), "wall_time_s": round(result.wall_time_s, 2)}
    if result.diagnostics:  # br-AC's training diagnostics at the end of the run, per agent
        done["diagnostics"] = result.diagnostics
    done["provenance"] = provenance(spec.fingerprint)  # where the numbers were made, whoever records them later
    write_text(spec.path / DONE_FILE, json.dumps(done, indent=2, sort_keys=True))
    return write_record(spec)
