"""``sb3-br reproduce``: the paper's grid (algorithms x {random, static goals} x seeds, SPEC §5).

Each run trains with its algorithm's config (``zoo_configs/{algo}.yml``, entry
``CooperativeCollection-v0`` or ``CooperativeCollectionStatic-v0``), ``n_timesteps`` scaled by
``--budget``, into ``{out}/runs/{label}/{env_key}/seed_{seed}/`` (the train layout). A run is
finished when its ``done.json`` exists; that file is written atomically after the model and the
evaluations, so a second call skips finished runs and restarts the rest from scratch (an
interrupted run leaves no ``done.json``). Runs made with other settings in the same folder are an
error, never silently mixed. At the end ``table1.md`` (Table 1's shape, the paper's numbers beside
the measured ones) and ``figure3.png`` are written from every finished run of the grid.
"""

from __future__ import annotations

import json
import pathlib
import shutil
import sys
import time
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_br.algos import ALGOS
from sb3_br.zoo.config import RunConfig, load_run_config
from sb3_br.zoo.exp_manager import ExperimentManager, TrainOptions
from sb3_br.zoo.plots import figure3, load_evaluations, team_reward_curve
from sb3_br.zoo.utils import ZooError, write_text
from sb3_br.zoo.workers import worker_pool

GOAL_SETTINGS = {"random": "CooperativeCollection-v0", "static": "CooperativeCollectionStatic-v0"}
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
    )
}
TABLE1_COLUMNS = ["maddpg", "masac", "br_td3-d", "br_td3-n", "br_sac-d", "br_sac-n"]

# Table 1 of the paper: r(2) mean ± std, d_ev, d_ex, each over 8 runs.
PAPER_TABLE1: dict[str, dict[str, tuple[tuple[float, float], int, int]]] = {
    "random": {
        "MADDPG": ((-2.94, 0.40), 3, 86), "MASAC": ((-2.96, 0.23), 0, 62),
        "br-TD3-d": ((-2.54, 0.48), 35, 1121), "br-TD3-n": ((-2.57, 0.47), 31, 901),
        "br-SAC-d": ((-2.60, 0.43), 12, 256), "br-SAC-n": ((-2.64, 0.43), 10, 246),
    },
    "static": {
        "MADDPG": ((-2.97, 0.50), 7, 289), "MASAC": ((-2.87, 0.30), 0, 68),
        "br-TD3-d": ((-2.42, 0.51), 50, 1391), "br-TD3-n": ((-2.44, 0.52), 52, 1284),
        "br-SAC-d": ((-2.50, 0.52), 31, 554), "br-SAC-n": ((-2.51, 0.53), 41, 481),
    },
}  # fmt: skip


def resolve_column(label: str) -> Column:
    """A Table 1 label (``br_td3-d``, ...) or any registered algorithm name; ``ZooError`` otherwise."""
    column = COLUMNS.get(label) or (Column(label, label, label) if label in ALGOS else None)
    if column is None:
        raise ZooError(f"unknown algorithm {label!r}; known: {', '.join([*COLUMNS, *sorted(set(ALGOS) - set(COLUMNS))])}")
    if column.algo not in ALGOS:
        raise ZooError(f"algorithm {column.algo!r} (column {label}) is not registered; "
                       f"registered: {', '.join(sorted(ALGOS))}")
    return column


@dataclass
class ReproduceOptions:
    """``reproduce`` flags."""

    out: str = "reproduction"
    algos: list[str] = field(default_factory=lambda: list(TABLE1_COLUMNS))
    seeds: list[int] = field(default_factory=lambda: list(range(8)))
    goals: list[str] = field(default_factory=lambda: list(GOAL_SETTINGS))
    budget: float = 1.0
    n_jobs: int = 1
    n_envs: int | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    device: str = "auto"


@dataclass
class RunSpec:
    """One cell of the grid: column, goal setting, seed, its folder and its full settings."""

    column: Column
    setting: str
    seed: int
    path: pathlib.Path
    cfg: RunConfig

    @property
    def name(self) -> str:
        """``label setting seed s`` for progress lines."""
        return f"{self.column.label} {self.setting} seed {self.seed}"

    def settings(self) -> dict[str, Any]:
        """What must match for a finished run to count (stored in its ``done.json``)."""
        return {"label": self.column.label, "algo": self.cfg.algo, "env_key": self.cfg.env_key, "seed": self.seed,
                "hyperparams": self.cfg.hyperparams}


def plan(opts: ReproduceOptions) -> list[RunSpec]:
    """Validate everything and list the grid's runs (nothing is written)."""
    if not opts.budget > 0:
        raise ZooError(f"--budget must be positive, got {opts.budget}")
    if opts.n_jobs < 1:
        raise ZooError(f"--n-jobs must be at least 1, got {opts.n_jobs}")
    if not opts.seeds:
        raise ZooError("--seeds: give at least one seed")
    unknown = [g for g in opts.goals if g not in GOAL_SETTINGS]
    if unknown:
        raise ZooError(f"--goals: unknown setting {unknown[0]!r}; known: {', '.join(GOAL_SETTINGS)}")
    if "static_goals" in opts.env_kwargs:
        raise ZooError("--env-kwargs: static_goals is set by the goal setting (--goals), not here")
    specs = []
    for label in dict.fromkeys(opts.algos):
        column = resolve_column(label)
        for setting in opts.goals:
            env_key = GOAL_SETTINGS[setting]
            # The column's own settings (its br_mode) win over -params: a column is what its title says.
            cfg = load_run_config(column.algo, env_key, hyperparams={**opts.hyperparams, **column.params},
                                  env_kwargs=opts.env_kwargs, eval_env_kwargs=opts.eval_env_kwargs)
            cfg.hyperparams["n_timesteps"] = max(1, round(cfg.n_timesteps * opts.budget))
            if opts.n_envs is not None:
                cfg.hyperparams["n_envs"] = opts.n_envs
            for seed in dict.fromkeys(opts.seeds):
                path = pathlib.Path(opts.out, "runs", label, env_key, f"seed_{seed}")
                specs.append(RunSpec(column, setting, seed, path, cfg))
    return specs


def read_done(spec: RunSpec) -> dict[str, Any] | None:
    """The run's completion record, or ``None`` when it has not finished; refuses other settings."""
    path = spec.path / DONE_FILE
    if not path.is_file():
        return None
    record = json.loads(path.read_text())
    if record.get("settings") != json.loads(json.dumps(spec.settings())):
        raise ZooError(f"{path} was made with other settings than this call's (budget, -params, --env-kwargs?); "
                       "use another -f folder or the same flags")
    return record


def run_one(spec: RunSpec, device: str = "auto", single_thread: bool = False) -> dict[str, Any]:
    """Train one run of the grid into its folder and mark it finished (``done.json``, atomically)."""
    if single_thread:
        import torch as th

        th.set_num_threads(1)  # the grid's processes already fill the cores
    if spec.path.exists():
        shutil.rmtree(spec.path)  # an interrupted run: start it again from scratch
    opts = TrainOptions(seed=spec.seed, save_path=str(spec.path), verbose=0, device=device)
    command = f"sb3-br reproduce (run {spec.name})"
    result = ExperimentManager(spec.cfg, opts, args_record={"reproduce": spec.name}, command=command).run()
    n_evals = 0 if result.eval_callback is None else result.eval_callback.n_evaluations
    record = {"settings": spec.settings(), "d_ex": result.d_ex, "d_ev": result.d_ev, "n_evaluations": n_evals,
              "num_timesteps": int(result.model.num_timesteps), "wall_time_s": round(result.wall_time_s, 2)}
    write_text(spec.path / DONE_FILE, json.dumps(record, indent=2, sort_keys=True))
    return record


def reproduce(opts: ReproduceOptions) -> tuple[pathlib.Path, pathlib.Path]:
    """Run the grid's unfinished runs (``--n-jobs`` processes), then write ``table1.md`` and ``figure3.png``."""
    from tqdm.auto import tqdm

    specs = plan(opts)
    records: dict[int, dict[str, Any]] = {}
    for i, spec in enumerate(specs):
        done = read_done(spec)
        if done is not None:
            records[i] = done
    pending = [i for i in range(len(specs)) if i not in records]
    cfg0 = specs[0].cfg
    print(f"reproduce: {len(specs)} runs ({len(records)} finished, skipped; {len(pending)} to run on "
          f"{min(opts.n_jobs, max(len(pending), 1))} process(es)), {cfg0.n_timesteps} timesteps each "
          f"(budget {opts.budget:g}), output {opts.out}")
    _warn_without_evaluations(cfg0)
    # The bar only where someone watches; a log file gets the one line per run below.
    bar = tqdm(total=len(specs), initial=len(records), desc="reproduce", unit="run", disable=not sys.stderr.isatty())
    start = time.time()

    def finished(i: int, record: dict[str, Any]) -> None:
        records[i] = record
        bar.update(1)
        bar.write(f"[{len(records)}/{len(specs)}] {specs[i].name}: d_ev {record['d_ev']}, d_ex {record['d_ex']}, "
                  f"{record['n_evaluations']} evaluations, {record['wall_time_s']:.1f} s")

    try:
        if opts.n_jobs == 1 or len(pending) <= 1:
            for i in pending:
                finished(i, run_one(specs[i], opts.device))
        else:
            # Spawned workers that end with this process (SIGTERM or kill -9): no run trains on unwatched.
            with worker_pool(min(opts.n_jobs, len(pending))) as pool:
                futures = {pool.submit(run_one, specs[i], opts.device, True): i for i in pending}
                while futures:
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for future in done:
                        finished(futures.pop(future), future.result())
    finally:
        bar.close()
    print(f"reproduce: grid finished in {time.time() - start:.1f} s")
    table = write_text(pathlib.Path(opts.out, "table1.md"), table1(specs, records, opts))
    notes = figure3(_figure_panels(specs, records), pathlib.Path(opts.out, "figure3.png"))
    for note in notes:
        print(f"figure3: {note}")
    print(f"Wrote {table} and {pathlib.Path(opts.out, 'figure3.png')}")
    return table, pathlib.Path(opts.out, "figure3.png")


def _warn_without_evaluations(cfg: RunConfig) -> None:
    every = int(cfg.hyperparams.get("eval_every_episodes", 0))
    max_cycles = int(cfg.env_kwargs.get("max_cycles", 200))
    episodes = cfg.n_timesteps // max(max_cycles, 1)
    if every > 0 and episodes < every:
        print(f"reproduce: warning: {cfg.n_timesteps} timesteps give about {episodes} exploration episodes, fewer "
              f"than eval_every_episodes={every}: the runs will have no evaluation")


def _run_rewards(spec: RunSpec, agent: int) -> tuple[np.ndarray, np.ndarray]:
    """(reward per step of ``agent`` in each evaluation episode, team reward curve) of a finished run."""
    path = spec.path / "evaluations.npz"
    if not path.is_file():
        return np.zeros(0), np.zeros(0)
    ev = load_evaluations(path)
    results, lengths = np.asarray(ev["results"], dtype=np.float64), np.asarray(ev["ep_lengths"], dtype=np.float64)
    if results.size == 0:
        return np.zeros(0), np.zeros(0)
    agent = min(agent, results.shape[-1] - 1)
    return (results[..., agent] / np.maximum(lengths, 1)).ravel(), team_reward_curve(ev)


def _figure_panels(specs: list[RunSpec], records: dict[int, dict[str, Any]]) -> dict[str, dict[str, list[np.ndarray]]]:
    panels: dict[str, dict[str, list[np.ndarray]]] = {}
    for i, spec in enumerate(specs):
        panel = panels.setdefault(spec.setting, {}).setdefault(spec.column.title, [])
        if i in records:
            panel.append(_run_rewards(spec, 1)[1])
    return panels


def table1(specs: list[RunSpec], records: dict[int, dict[str, Any]], opts: ReproduceOptions) -> str:
    """Table 1 as Markdown: per goal setting, r(2), d_ev and d_ex of each column, measured (paper)."""
    by_label = {s.column.label: s.column for s in specs}  # Column holds a dict: not hashable
    columns = list(by_label.values())
    settings = list(dict.fromkeys(s.setting for s in specs))
    cfg0 = specs[0].cfg
    seeds = sorted({s.seed for s in specs})
    lines = [
        "# Table 1, reproduced",
        "",
        f"{cfg0.n_timesteps} timesteps per run (budget {opts.budget:g} of the protocol's "
        f"{round(cfg0.n_timesteps / opts.budget)}), seeds {seeds}; the paper: 1,000,000 timesteps, 8 seeds.",
        "r(2): mean ± std of agent_1's reward per step over every evaluation episode of every seed; "
        "d_ev / d_ex: successful evaluation / exploration episodes summed over the seeds. "
        "Each cell: measured (paper). '—': no finished run or no evaluation.",
        "",
        "| goals | metric | " + " | ".join(c.title for c in columns) + " |",
        "|---|---|" + "---|" * len(columns),
    ]
    for setting in settings:
        cells: dict[str, list[str]] = {"r(2)": [], "d_ev": [], "d_ex": [], "runs": []}
        for column in columns:
            runs = [(i, s) for i, s in enumerate(specs) if s.column.label == column.label and s.setting == setting]
            done = [(i, s) for i, s in runs if i in records]
            rps = np.concatenate([_run_rewards(s, 1)[0] for _, s in done]) if done else np.zeros(0)
            paper = PAPER_TABLE1.get(setting, {}).get(column.title)
            measured_r = f"{rps.mean():.2f} ± {rps.std():.2f}" if rps.size else "—"
            d_ev = str(sum(records[i]["d_ev"] for i, _ in done)) if done else "—"
            d_ex = str(sum(records[i]["d_ex"] for i, _ in done)) if done else "—"
            if paper is not None:
                (mean, std), p_ev, p_ex = paper
                measured_r += f" ({mean:.2f} ± {std:.2f})"
                d_ev += f" ({p_ev})"
                d_ex += f" ({p_ex})"
            cells["r(2)"].append(measured_r.replace("-", "−"))
            cells["d_ev"].append(d_ev)
            cells["d_ex"].append(d_ex)
            cells["runs"].append(f"{len(done)}/{len(runs)}")
        for metric, values in cells.items():
            lines.append(f"| {setting} | {metric} | " + " | ".join(values) + " |")
    return "\n".join(lines) + "\n"
