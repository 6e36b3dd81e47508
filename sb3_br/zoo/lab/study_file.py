"""A study file (``studies/*.yml``): its format, parsed and checked by :func:`load_study`.

A study file lists ``settings`` (a zoo env key with optional overrides) and ``variants`` (a column
of Table 1 -- ``br_td3-d``, ``maddpg``, ... -- with optional overrides that change one thing)::

    name: sensitivity           # the report's name; the committed records go to docs/results/{name}
    report: table               # 'table' (default), 'benchmark' (rliable IQM, stats.write_benchmark_report),
                                # 'teams' (return per team with 95% intervals, zoo/team_report.py) or
                                # 'trap' (global basin reached, what failed, contour figure: zoo/trap_report.py)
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
                                # 'paired_with: br_sac-d' compares it with that variant instead, and
                                # 'also_paired_with: isac' with that variant too, in a section of its own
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
        seeds: [0, 1]                           # optional: this setting's own seeds (default: the study's)
    variants:
      - name: br_td3-d.goal_radius=0.05
        algo: br_td3-d                          # a column label (reproduce.COLUMNS) or an algorithm
        env_kwargs: {goal_radius: 0.05}         # optional; hyperparams / eval_env_kwargs likewise

:mod:`sb3_br.zoo.lab.study` plans, runs and reports the cells of a parsed study.
"""

from __future__ import annotations

import difflib
import os
import pathlib
import re
from dataclasses import dataclass, field
from typing import Any

from sb3_br.zoo.config import read_yaml
from sb3_br.zoo.lab.paper_compare import COMPARES, GOAL_OF_ENV
from sb3_br.zoo.lab.runs import Column, resolve_column
from sb3_br.zoo.utils import ZooError

REPORTS = ("table", "benchmark", "teams", "trap")
STUDY_KEYS = ("name", "description", "report", "seeds", "budget", "n_envs", "hyperparams", "compare", "reuse",
              "reference", "bootstrap_reps", "settings", "variants", *(EVALUATION_KEYS := ("eval_episodes", "eval_worlds",
                                                                          "final_eval_episodes")))
SETTING_KEYS = ("name", "description", "env", "env_kwargs", "eval_env_kwargs", "hyperparams", "seeds")
VARIANT_KEYS = ("name", "description", "algo", "hyperparams", "env_kwargs", "eval_env_kwargs", "paired_with",
                "also_paired_with")
# Hyperparameters a study sets in its own way: the budget scales n_timesteps, n_envs is one key,
# env kwargs are merged (a hyperparams 'env_kwargs' would replace the entry's whole mapping).
STUDY_OWNED = {"n_timesteps": "budget", "n_envs": "n_envs", "env_kwargs": "env_kwargs",
               "eval_env_kwargs": "eval_env_kwargs", "env_id": "env (a zoo env key)"}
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
    seeds: list[int] | None = None  # the setting's own seeds (default: the study's)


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
    also_paired_with: tuple[str, ...] = ()  # other variants it is compared with too (none by default)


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


def _seeds(seeds: Any, where: str) -> list[int]:
    """A study's or a setting's ``seeds``: a non-empty list of non-negative integers, duplicates dropped."""
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise ZooError(f"{where}: 'seeds' must be a non-empty list of non-negative integers, got {seeds!r}")
    return list(dict.fromkeys(seeds))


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
    seeds = _seeds(data.get("seeds"), where)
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
        own_seeds = _seeds(entry["seeds"], at) if "seeds" in entry else None
        settings.append(StudySetting(setting_name, env_key, _mapping(entry, "env_kwargs", at),
                                     _mapping(entry, "eval_env_kwargs", at), _hyperparams(entry, at), at, own_seeds))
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
        also = entry.get("also_paired_with", [])
        also = [also] if isinstance(also, str) else also
        if not isinstance(also, list) or not all(isinstance(a, str) and a != variant_name for a in also):
            raise ZooError(f"{at}: 'also_paired_with' must name another variant, or a list of them, "
                           f"got {entry.get('also_paired_with')!r}")
        variants.append(StudyVariant(variant_name, Column(variant_name, base.algo, title, dict(base.params)),
                                     hyperparams, _mapping(entry, "env_kwargs", at),
                                     _mapping(entry, "eval_env_kwargs", at), at, base.label, paired_with, tuple(also)))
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
        for other in v.also_paired_with:
            if other not in names:
                raise ZooError(f"{v.where}: 'also_paired_with' must name one of the variants ({', '.join(names)}), "
                               f"got {other!r}")
            if other == (v.paired_with or reference):
                raise ZooError(f"{v.where}: 'also_paired_with': {other!r} is its reference already; "
                               "name another variant")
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
