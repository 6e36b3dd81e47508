"""``sb3-br study``: a grid of runs described by a YAML file (``studies/*.yml``), its table and figure.

A study file lists ``settings`` (a zoo env key with optional overrides) and ``variants`` (a column
of Table 1 -- ``br_td3-d``, ``maddpg``, ... -- with optional overrides that change one thing)::

    name: sensitivity           # the report's name; the committed records go to docs/results/{name}
    report: table               # 'table' (default), 'benchmark' (rliable IQM, stats.write_benchmark_report)
                                # or 'teams' (return per team with 95% intervals, zoo/team_report.py)
    seeds: [0, 1, 2]
    budget: 1.0                 # scale factor on each entry's n_timesteps (1.0: the zoo config's)
    n_envs: 64                  # optional: worlds per run for every cell (default: each entry's)
    compare: table1             # optional ('table' reports on the protocol's worlds): r(2), d_ev and
                                # d_ex of each variant beside the paper's Table 1 (zoo/paper_compare.py)
    reuse: [../docs/results/table1]  # optional: records folders of other grids (relative to this
                                # file's folder); a record there made with exactly a cell's settings
                                # is copied in instead of training that cell again (adopt_reused_records)
    hyperparams: {}             # optional: over every cell
    reference: br_td3-d         # optional: the variant every other is compared with, seed by seed
                                # (zoo/paired.py; default: the first variant); a variant's own
                                # 'paired_with: br_sac-d' compares it with that variant instead
    bootstrap_reps: 2000        # optional, 'report: benchmark' only: rliable's bootstrap replications
                                # (default stats.BOOTSTRAP_REPS; a test's tiny study needs fewer)
    eval_episodes: 50           # optional: greedy episodes per evaluation point (default: each entry's)
    eval_worlds: 50             # optional: worlds each evaluation spreads its episodes over (default 1)
    final_eval_episodes: 200    # optional: episodes of the final model's evaluation, on fresh worlds
                                # (default 0: the last evaluations stand for the final model)
    settings:
      - name: static
        env: CooperativeCollectionStatic-v0    # an entry of zoo_configs/{algo}.yml
        env_kwargs: {}                          # optional, over the entry's
        eval_env_kwargs: {}                     # optional
        hyperparams: {}                         # optional
    variants:
      - name: br_td3-d.goal_radius=0.05
        algo: br_td3-d                          # a column label (reproduce.COLUMNS) or an algorithm
        env_kwargs: {goal_radius: 0.05}         # optional; hyperparams / eval_env_kwargs likewise

Every cell (setting x variant x seed) is validated with the zoo's machinery
(:func:`~sb3_br.zoo.config.load_run_config`) before anything runs; a bad key, column or env key is
one line naming it and the file. The cells run through :func:`~sb3_br.zoo.reproduce.run_grid`, as
``reproduce``: into ``{out}/runs/{setting}/{variant}/seed_{seed}/``, each finished run's record
written right away into ``{records}/{setting}/{variant}/seed_{seed}.json`` (+ its npz), and every
recorded cell skipped, so a study resumes across sessions from the committed records. The report
is built from the records alone (``--report-only``: no training).
"""

from __future__ import annotations

import json
import os
import pathlib
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_br.algos import ALGOS
from sb3_br.common.utils import atomic_write
from sb3_br.zoo.config import RunConfig, load_run_config, read_yaml
from sb3_br.zoo.paper_compare import COMPARES, GOAL_OF_ENV
from sb3_br.zoo.reproduce import (
    Column,
    RunSpec,
    read_record,
    require_evaluations,
    resolve_column,
    run_grid,
)
from sb3_br.zoo.run_summary import (
    RunSummary,
    load_random_records,
    settings_without_success,
    summary_path,
)
from sb3_br.zoo.schema import validate_env_kwargs, validate_hyperparams
from sb3_br.zoo.study_report import (
    diagnostics_table,
    paired_report,
    random_baselines,
    settings_without_success_flag,
    study_table,
    study_teams_report,
)
from sb3_br.zoo.utils import ZooError, write_text

REPORTS = ("table", "benchmark", "teams")
STUDY_KEYS = ("name", "description", "report", "seeds", "budget", "n_envs", "hyperparams", "compare", "reuse",
              "reference", "bootstrap_reps", "settings", "variants", *(EVALUATION_KEYS := ("eval_episodes", "eval_worlds",
                                                                          "final_eval_episodes")))
SETTING_KEYS = ("name", "description", "env", "env_kwargs", "eval_env_kwargs", "hyperparams")
VARIANT_KEYS = ("name", "description", "algo", "hyperparams", "env_kwargs", "eval_env_kwargs", "paired_with")
# Hyperparameters a study sets in its own way: the budget scales n_timesteps, n_envs is one key,
# env kwargs are merged (a hyperparams 'env_kwargs' would replace the entry's whole mapping).
STUDY_OWNED = {"n_timesteps": "budget", "n_envs": "n_envs", "env_kwargs": "env_kwargs",
               "eval_env_kwargs": "eval_env_kwargs", "env_id": "env (a zoo env key)"}
DEFAULT_OUT = "studies_output"
# Names become folder names of the records: one portable path component each.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+=-]*")


@dataclass(frozen=True)
class StudySetting:
    """One setting of a study: a zoo env key and the overrides every variant shares there."""

    name: str
    env_key: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    hyperparams: dict[str, Any] = field(default_factory=dict)
    where: str = "settings"


@dataclass(frozen=True)
class StudyVariant:
    """One variant of a study: a column (algorithm and its fixed settings) with its own overrides."""

    name: str
    column: Column
    hyperparams: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    where: str = "variants"
    base: str = ""  # the column label it varies ('algo'), e.g. br_td3-d
    paired_with: str = ""  # the variant its paired comparison subtracts ('' : the study's reference)


@dataclass
class Study:
    """A parsed study file (:func:`load_study`)."""

    name: str
    path: pathlib.Path
    report: str
    seeds: list[int]
    budget: float
    settings: list[StudySetting]
    variants: list[StudyVariant]
    n_envs: int | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    reuse: list[pathlib.Path] = field(default_factory=list)
    compare: str | None = None
    reference: str = ""
    bootstrap_reps: int | None = None


def _check_keys(data: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
    import difflib

    for key in data:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known: {', '.join(allowed)}"
            raise ZooError(f"{where}: unknown key {key!r}{hint}")


def _mapping(data: dict[str, Any], key: str, where: str) -> dict[str, Any]:
    value = data.get(key) or {}
    if not isinstance(value, dict):
        raise ZooError(f"{where}: {key!r} must be a mapping, got {value!r}")
    return dict(value)


def _hyperparams(data: dict[str, Any], where: str) -> dict[str, Any]:
    value = _mapping(data, "hyperparams", where)
    for key in value:
        if key in STUDY_OWNED:
            raise ZooError(f"{where}: hyperparams: {key!r} is set by the study's {STUDY_OWNED[key]!r} key, "
                           "not in hyperparams")
    return value


def _name(data: dict[str, Any], where: str) -> str:
    name = data.get("name")
    if not isinstance(name, str) or _NAME.fullmatch(name) is None:
        raise ZooError(f"{where}: 'name' must be a folder name (letters, digits and _ . + = -), got {name!r}")
    return name


def _entries(data: dict[str, Any], key: str, where: str) -> list[dict[str, Any]]:
    value = data.get(key)
    if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
        raise ZooError(f"{where}: {key!r} must be a non-empty list of mappings")
    return value


def load_study(path: str | pathlib.Path) -> Study:
    """Parse and check a study file's structure (the cells themselves are checked by :func:`plan_study`)."""
    path = pathlib.Path(path)
    data = read_yaml(path)
    where = str(path)
    _check_keys(data, STUDY_KEYS, where)
    name = _name(data, where)
    report = data.get("report", "table")
    if report not in REPORTS:
        raise ZooError(f"{where}: 'report' must be one of {', '.join(REPORTS)}, got {report!r}")
    seeds = data.get("seeds")
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise ZooError(f"{where}: 'seeds' must be a non-empty list of non-negative integers, got {seeds!r}")
    budget = data.get("budget", 1.0)
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not budget > 0:
        raise ZooError(f"{where}: 'budget' must be a positive number, got {budget!r}")
    n_envs = data.get("n_envs")
    if n_envs is not None and (isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1):
        raise ZooError(f"{where}: 'n_envs' must be a positive integer, got {n_envs!r}")
    reuse = data.get("reuse") or []
    if not isinstance(reuse, list) or not all(isinstance(r, str) for r in reuse):
        raise ZooError(f"{where}: 'reuse' must be a list of records folders, got {reuse!r}")
    reuse = [pathlib.Path(os.path.normpath(path.parent / r)) for r in reuse]  # from the study file, so that any working directory will do
    missing = [r for r in reuse if not r.is_dir()]
    if missing:
        raise ZooError(f"{where}: 'reuse': {missing[0]} is not a folder (paths are relative to the study file)")
    compare = data.get("compare")
    if compare is not None and (report != "table" or compare not in COMPARES):
        raise ZooError(f"{where}: 'compare' must be one of {', '.join(COMPARES)} in a 'report: table' study, "
                       f"got {compare!r} (report {report!r})")
    settings = []
    for j, entry in enumerate(_entries(data, "settings", where)):
        at = f"{where}: settings[{j}]"
        setting_name = _name(entry, at)
        at = f"{at} ({setting_name})"
        _check_keys(entry, SETTING_KEYS, at)
        env_key = entry.get("env")
        if not isinstance(env_key, str):
            raise ZooError(f"{at}: 'env' must name a zoo env key (e.g. CooperativeCollection-v0), got {env_key!r}")
        if compare is not None and env_key not in GOAL_OF_ENV:
            raise ZooError(f"{at}: 'compare: {compare}' needs the paper's worlds ({', '.join(GOAL_OF_ENV)}), "
                           f"got env {env_key!r}")
        settings.append(StudySetting(setting_name, env_key, _mapping(entry, "env_kwargs", at),
                                     _mapping(entry, "eval_env_kwargs", at), _hyperparams(entry, at), at))
    variants = []
    for i, entry in enumerate(_entries(data, "variants", where)):
        at = f"{where}: variants[{i}]"
        variant_name = _name(entry, at)
        at = f"{at} ({variant_name})"
        _check_keys(entry, VARIANT_KEYS, at)
        label = entry.get("algo")
        if not isinstance(label, str):
            raise ZooError(f"{at}: 'algo' must be a column label such as br_td3-d or maddpg, got {label!r}")
        try:
            base = resolve_column(label)
        except ZooError as exc:
            raise ZooError(f"{at}: 'algo': {exc}") from None
        hyperparams = _hyperparams(entry, at)
        for key, value in base.params.items():
            if key in hyperparams and hyperparams[key] != value:
                raise ZooError(f"{at}: hyperparams: {key!r} is {value!r} in column {label!r}; choose another column")
        title = base.title if variant_name == base.label else variant_name
        paired_with = entry.get("paired_with", "")
        if not isinstance(paired_with, str) or paired_with == variant_name:
            raise ZooError(f"{at}: 'paired_with' must name another variant, got {paired_with!r}")
        variants.append(StudyVariant(variant_name, Column(variant_name, base.algo, title, dict(base.params)),
                                     hyperparams, _mapping(entry, "env_kwargs", at),
                                     _mapping(entry, "eval_env_kwargs", at), at, base.label, paired_with))
    for kind, names in (("settings", [s.name for s in settings]), ("variants", [v.name for v in variants])):
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ZooError(f"{where}: {kind}: name {twice[0]!r} is used twice")
    names = [v.name for v in variants]
    reference = data.get("reference", variants[0].name)
    if reference not in names:
        raise ZooError(f"{where}: 'reference' must name one of the variants ({', '.join(names)}), got {reference!r}")
    for v in variants:
        if v.paired_with and v.paired_with not in names:
            raise ZooError(f"{v.where}: 'paired_with' must name one of the variants ({', '.join(names)}), "
                           f"got {v.paired_with!r}")
        if v.paired_with and v.name == reference:
            raise ZooError(f"{v.where}: 'paired_with': the study's reference is compared with nothing; "
                           "drop the key or choose another reference")
    reps = data.get("bootstrap_reps")
    if reps is not None and (report != "benchmark" or isinstance(reps, bool) or not isinstance(reps, int) or reps < 1):
        raise ZooError(f"{where}: 'bootstrap_reps' must be a positive integer in a 'report: benchmark' study, "
                       f"got {reps!r} (report {report!r})")
    hyperparams = _hyperparams(data, where)
    for key in EVALUATION_KEYS:
        if key in data:
            if key in hyperparams:
                raise ZooError(f"{where}: {key!r} is given twice, as a study key and in hyperparams; keep one")
            hyperparams[key] = data[key]  # checked with every cell's hyperparams (schema.ZOO_KEYS)
    return Study(name=name, path=path, report=report, seeds=list(dict.fromkeys(seeds)), budget=float(budget),
                 settings=settings, variants=variants, n_envs=n_envs, hyperparams=hyperparams,
                 description=str(data.get("description", "")).strip(), reuse=reuse,
                 compare=compare, reference=reference, bootstrap_reps=reps)


@dataclass
class StudyOptions:
    """``study`` flags.

    :param config: the study file
    :param out: output folder (default ``studies_output/{name}``)
    :param records: records folder (default ``{out}/records``)
    :param seeds: override the study's seeds
    :param budget: override the study's budget
    :param backend: ``local`` (processes of this machine) or ``ray`` (a Ray task per cell, :func:`run_grid`)
    :param ray_address: ``HOST:PORT`` of a Ray cluster for ``backend="ray"`` (``None``: a local Ray)
    :param variants: train only these variants (by name; the report still covers every recorded cell)
    :param settings: train only in these settings (by name; the report still covers every recorded cell)
    """

    config: str
    out: str | None = None
    records: str | None = None
    n_jobs: int = 1
    report_only: bool = False
    seeds: list[int] | None = None
    budget: float | None = None
    device: str = "auto"
    backend: str = "local"
    ray_address: str | None = None
    variants: list[str] | None = None
    settings: list[str] | None = None
    plan: bool = False


def cell_config(study: Study, setting: StudySetting, variant: StudyVariant, budget: float) -> RunConfig:
    """The validated run configuration of one cell: the zoo entry, then the study's, the setting's
    and the variant's overrides, the column's fixed settings last; ``n_timesteps`` scaled by ``budget``."""
    algo_cls = ALGOS[variant.column.algo]
    # Each part first on its own, so that an error names the part of the file it is in.
    for part, at in ((study.hyperparams, f"{study.path}"), (setting.hyperparams, setting.where),
                     (variant.hyperparams, variant.where)):
        validate_hyperparams(part, algo_cls, f"{at}: hyperparams ({variant.column.algo})")
    hyperparams = {**study.hyperparams, **setting.hyperparams, **variant.hyperparams, **variant.column.params}
    where = f"{study.path}: settings {setting.name!r} x variants {variant.name!r}"
    try:  # the zoo entry alone first: its env id says which env keywords the setting may give
        env_id = load_run_config(variant.column.algo, setting.env_key).env_id
    except ZooError as exc:
        raise ZooError(f"{where}: {exc}") from None
    for owner in (setting, variant):
        validate_env_kwargs(owner.env_kwargs, f"{owner.where}: env_kwargs", env_id)
        validate_env_kwargs(owner.eval_env_kwargs, f"{owner.where}: eval_env_kwargs", env_id)
    try:
        cfg = load_run_config(variant.column.algo, setting.env_key, hyperparams=hyperparams,
                              env_kwargs={**setting.env_kwargs, **variant.env_kwargs},
                              eval_env_kwargs={**setting.eval_env_kwargs, **variant.eval_env_kwargs})
    except ZooError as exc:
        raise ZooError(f"{where}: {exc}") from None
    cfg.hyperparams["n_timesteps"] = max(1, round(cfg.n_timesteps * budget))
    if study.n_envs is not None:
        cfg.hyperparams["n_envs"] = study.n_envs
    require_evaluations(cfg, where)
    return cfg


def plan_study(study: Study, opts: StudyOptions) -> list[RunSpec]:
    """Validate every cell of ``study`` and list them, settings outermost (nothing is written)."""
    if opts.n_jobs < 1:
        raise ZooError(f"--n-jobs must be at least 1, got {opts.n_jobs}")
    budget = study.budget if opts.budget is None else opts.budget
    if not budget > 0:
        raise ZooError(f"--budget must be positive, got {budget}")
    seeds = study.seeds if opts.seeds is None else list(dict.fromkeys(opts.seeds))
    if not seeds:
        raise ZooError("--seeds: give at least one seed")
    out, records = output_folders(study, opts)
    names = [v.name for v in study.variants]
    unknown = [v for v in opts.variants or [] if v not in names]
    if unknown:
        raise ZooError(f"--variants: {unknown[0]!r} is not a variant of {study.path}; known: {', '.join(names)}")
    setting_names = [s.name for s in study.settings]
    unknown = [s for s in opts.settings or [] if s not in setting_names]
    if unknown:
        raise ZooError(f"--settings: {unknown[0]!r} is not a setting of {study.path}; known: {', '.join(setting_names)}")
    specs = []
    for setting in study.settings:
        for variant in study.variants:
            cfg = cell_config(study, setting, variant, budget)
            for seed in seeds:
                path = out / "runs" / setting.name / variant.name / f"seed_{seed}"
                specs.append(RunSpec(variant.column, setting.name, seed, path, cfg, records, command="study"))
    return specs


def chosen_cells(specs: list[RunSpec], opts: StudyOptions) -> list[RunSpec]:
    """The cells of ``specs`` that ``--variants`` and ``--settings`` leave to train (all by default)."""
    return [s for s in specs if (opts.variants is None or s.column.label in opts.variants)
            and (opts.settings is None or s.setting in opts.settings)]


def reusable_record(spec: RunSpec, reuse: list[pathlib.Path]) -> tuple[pathlib.Path, dict[str, Any], RunSummary,
                                                                       pathlib.Path] | None:
    """The record in a ``reuse`` folder made with exactly ``spec``'s settings, as ``(path, its data,
    its summary, its npz)``, or ``None`` (:func:`adopt_reused_records`); a one-line ``ZooError`` for
    a record there that is not one or has lost its evaluations file."""
    wanted = spec.stored_settings()
    for folder in reuse:
        source = summary_path(folder, spec.setting, spec.column.label, spec.seed)
        if not source.is_file():
            continue
        try:
            data = json.loads(source.read_text())
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
            if data.get("settings") != wanted:
                continue  # the same name, another run (a different budget, world count, ...)
            summary = RunSummary.from_dict(data, source=str(source))
        except ValueError as exc:  # json's errors are ValueErrors too
            raise ZooError(f"{source}: not a run record: {exc}") from None
        npz = summary.evaluations_path(source)
        if npz is None or not npz.is_file():
            raise ZooError(f"{source}: its evaluations file {summary.evaluations} is missing")
        return source, data, summary, npz
    return None


def plan_table(study: Study, specs: list[RunSpec], reuse: list[pathlib.Path], n_jobs: int = 1) -> str:
    """``study --plan``: per setting and variant, the cells recorded, those a ``reuse`` folder holds
    (copied at the next run), those left to train, and the time they would take at the median wall
    time of the variant's known runs there (recorded or reusable), else of its runs in the other
    settings, else of the runs there of the variants of its column (``algo``). Nothing runs and
    nothing is written."""
    rows = ["| setting | variant | cells | recorded | from reuse | to train | median wall | to train: time |",
            "|---|---|---|---|---|---|---|---|"]
    known: dict[tuple[str, str], list[RunSummary]] = {}
    plan: list[tuple[str, str, int, int, int, int]] = []
    for setting in study.settings:
        for variant in study.variants:
            mine = [sp for sp in specs if sp.setting == setting.name and sp.column.label == variant.name]
            if not mine:  # --variants left it out
                continue
            # read_record checks each record as the run would: another run's settings stop the plan too.
            recorded = [r.summary for r in (read_record(sp) for sp in mine) if r is not None]
            reusable = [found[2] for found in (reusable_record(sp, reuse) for sp in mine if not sp.record_path.is_file())
                        if found is not None]
            known[(setting.name, variant.name)] = recorded + reusable
            plan.append((setting.name, variant.name, len(mine), len(recorded), len(reusable),
                         len(mine) - len(recorded) - len(reusable)))
    base = {v.name: v.base for v in study.variants}
    total, unknown, left_all = 0.0, 0, 0
    for setting, variant, cells, recorded, reusable, left in plan:
        # Its own runs there; else its runs in other settings; else those of its column's variants there.
        walls = (_walls(known[(setting, variant)])
                 or _walls([p for (_, v), ps in known.items() if v == variant for p in ps])
                 or _walls([p for (st, v), ps in known.items() if st == setting and base[v] == base[variant] for p in ps]))
        wall = float(np.median(walls)) if walls else None
        left_all += left
        if left and wall is None:
            unknown += left
        total += left * (wall or 0.0)
        time = f"{left * wall / 3600:.1f} h" if left and wall is not None else "—"
        rows.append(f"| {setting} | {variant} | {cells} | {recorded} | {reusable} | {left} "
                    f"| {'—' if wall is None else f'{wall:.0f} s'} | {time} |")
    jobs = max(1, n_jobs)
    summary = f"To train: {left_all} cell(s)"
    if left_all > unknown:
        summary += (f", about {total / 3600:.1f} h of runs at the median walls above"
                    f" ({total / 3600 / jobs:.1f} h on {jobs} job(s), if they run as fast side by side)")
    if unknown:
        summary += f"; {unknown} cell(s) of variants with no known run, not counted"
    return "\n".join([f"study {study.name}: plan (nothing runs, nothing is written)", "", *rows, "", summary + "."])


def _walls(summaries: list[RunSummary]) -> list[float]:
    """The wall times the runs recorded."""
    return [float(s.wall_time_s) for s in summaries if s.wall_time_s is not None]


def adopt_reused_records(specs: list[RunSpec], reuse: list[pathlib.Path]) -> int:
    """Copy into each unrecorded cell's record an identical run's record from a ``reuse`` folder.

    A record counts only where its stored settings equal the cell's exactly (label, algorithm, env
    key, seed and every hyperparameter, ``n_envs`` and ``n_timesteps`` included): a seeded run on
    CPU is reproducible, so that run *is* this cell's run, and training it again would spend its
    CPU time for the same numbers. The copy keeps the run's own wall time and says where it came
    from (``copied_from``); the npz is written before the summary, as :func:`collect_run` does.
    Returns how many cells were adopted.
    """
    adopted = 0
    for spec in specs:
        if spec.record_path.is_file():
            continue
        found = reusable_record(spec, reuse)
        if found is None:
            continue
        source, data, _, npz = found
        payload = npz.read_bytes()
        atomic_write(spec.record_path.parent / npz.name, lambda f, b=payload: f.write(b))
        write_text(spec.record_path, json.dumps({**data, "copied_from": source.as_posix()}, indent=2,
                                                sort_keys=True) + "\n")
        adopted += 1
    return adopted


def output_folders(study: Study, opts: StudyOptions) -> tuple[pathlib.Path, pathlib.Path]:
    """``(out, records)``: ``-f`` (default ``studies_output/{name}``) and ``--records`` (default ``{out}/records``)."""
    out = pathlib.Path(opts.out) if opts.out is not None else pathlib.Path(DEFAULT_OUT, study.name)
    return out, pathlib.Path(opts.records) if opts.records is not None else out / "records"


def run_study(opts: StudyOptions) -> dict[str, pathlib.Path]:
    """Run the study's unrecorded cells, then write its report from the records; returns the files written."""
    study = load_study(opts.config)
    specs = plan_study(study, opts)
    out, records_dir = output_folders(study, opts)
    budget = study.budget if opts.budget is None else opts.budget
    train = chosen_cells(specs, opts)
    if opts.plan:
        print(plan_table(study, train, study.reuse, opts.n_jobs))
        return {}
    if study.reuse and not opts.report_only:
        adopted = adopt_reused_records(specs, study.reuse)
        if adopted:
            print(f"study: {adopted} cell(s) copied from identical runs in {', '.join(map(str, study.reuse))}")
    records = run_grid(train, opts.n_jobs, opts.device, opts.report_only, "study",
                       f", budget {budget:g}, output {out}", opts.backend, opts.ray_address)
    if len(train) < len(specs):  # --variants, --settings: the report still covers every recorded cell
        records = run_grid(specs, report_only=True, name="study", detail=f", output {out}")
    if study.report == "benchmark":
        from sb3_br.zoo.stats import write_benchmark_report

        random_baselines(study, specs, records_dir)
        runs = {r.path: r.summary for r in records.values()}
        if not runs:
            raise ZooError(f"{records_dir}: no recorded run of study {study.name!r} yet: nothing to report")
        try:
            reps = {} if study.bootstrap_reps is None else {"reps": study.bootstrap_reps}
            written = write_benchmark_report(records_dir, out, runs=runs, **reps,
                                             extra=paired_report(study, records, settings_without_success(records_dir)))
        except ValueError as exc:  # e.g. no run beats the random team yet: the normalized return is undefined
            raise ZooError(f"benchmark report of {study.name!r}: {exc}") from None
    elif study.report == "teams":
        from sb3_br.zoo.team_report import team_returns_figure

        random_baselines(study, specs, records_dir)
        random = load_random_records(records_dir)
        text = study_teams_report(study, specs, records, random)
        text += "\n" + paired_report(study, records, settings_without_success(records_dir))
        table = write_text(out / f"{study.name}.md", text)
        figure = team_returns_figure([r.summary for r in records.values()], [s.name for s in study.settings],
                                     [v.name for v in study.variants], out / f"{study.name}.png",
                                     {k: r["agent_returns"] for k, r in random.items()})
        written = {"table": table, "figure": figure}
    else:
        from sb3_br.zoo.stats import learning_curves_figure

        text = study_table(study, specs, records)
        text += ("\n" + paired_report(study, records, settings_without_success_flag(study, specs)) + "\n"
                 + diagnostics_table(study, records))
        written = {}
        if study.compare == "table1":
            from sb3_br.zoo.paper_compare import comparison_figure, comparison_table, variant_rows

            rows = variant_rows(specs, records, {v.name: v.base for v in study.variants},
                                {v.base: resolve_column(v.base).title for v in study.variants})
            written["paper_figure"] = comparison_figure(rows, out / f"{study.name}_paper.png")
            text += f"\n{comparison_table(rows)}\n![against the paper]({study.name}_paper.png)\n"
        written["table"] = write_text(out / f"{study.name}.md", text)
        written["figure"] = learning_curves_figure({r.path: r.summary for r in records.values()},
                                                   out / f"{study.name}.png")
    for path in written.values():
        print(f"Wrote {path}")
    return written
