"""``sb3-br study``: a grid of runs described by a YAML file (``studies/*.yml``), its table and figure.

The file's format and its parser are :mod:`sb3_br.zoo.lab.study_file` (:func:`load_study`, also
importable from here). Every cell (setting x variant x seed) is validated with the zoo's machinery
(:func:`~sb3_br.zoo.config.load_run_config`) before anything runs; a bad key, column or env key is
one line naming it and the file. The cells run through :func:`~sb3_br.zoo.lab.grid.run_grid`, as
``reproduce``: into ``{out}/runs/{setting}/{variant}/seed_{seed}/``, each finished run's record
written right away into ``{records}/{setting}/{variant}/seed_{seed}.json`` (+ its npz), and every
recorded cell skipped, so a study resumes across sessions from the committed records. The report
is built from the records alone (``--report-only``: no training).
"""

from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from sb3_br.algos import ALGOS
from sb3_br.common.provenance import UNKNOWN, numerics_fingerprint
from sb3_br.common.utils import atomic_write
from sb3_br.zoo.config import RunConfig, load_run_config
from sb3_br.zoo.lab.grid import run_grid
from sb3_br.zoo.lab.run_summary import (
    RunSummary,
    load_random_records,
    settings_without_success,
    summary_path,
)
from sb3_br.zoo.lab.runs import RunSpec, read_record, require_evaluations, resolve_column
from sb3_br.zoo.lab.study_file import Study, StudySetting, StudyVariant, load_study
from sb3_br.zoo.lab.study_report import (
    across_settings_report,
    diagnostics_table,
    paired_report,
    random_baselines,
    settings_without_success_flag,
    study_second_references,
    study_table,
    study_teams_report,
)
from sb3_br.zoo.schema import validate_env_kwargs, validate_hyperparams
from sb3_br.zoo.utils import ZooError, write_text

DEFAULT_OUT = "studies_output"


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
    :param no_report: record the trained cells and write no report (several workers sharing one records
        folder each skip the report, which costs a full pass over every record; ``report_only`` writes it once)
    :param retrain_other_fingerprint: train again the chosen cells whose records were made with another
        numerics fingerprint than this machine's, or with none; each old record stays until its new
        one replaces it (:func:`~sb3_br.zoo.lab.grid.run_grid`)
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
    no_report: bool = False
    retrain_other_fingerprint: bool = False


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
            # --seeds over everything; else the setting's own seeds, else the study's.
            for seed in seeds if opts.seeds is not None or setting.seeds is None else setting.seeds:
                path = out / "runs" / setting.name / variant.name / f"seed_{seed}"
                specs.append(RunSpec(variant.column, setting.name, seed, path, cfg, records, command="study"))
    return specs


def chosen_cells(specs: list[RunSpec], opts: StudyOptions) -> list[RunSpec]:
    """The cells of ``specs`` that ``--variants`` and ``--settings`` leave to train (all by default)."""
    return [s for s in specs if (opts.variants is None or s.column.label in opts.variants)
            and (opts.settings is None or s.setting in opts.settings)]


def reusable_record(spec: RunSpec, reuse: list[pathlib.Path], fingerprint: str | None = None,
                    ) -> tuple[pathlib.Path, dict[str, Any], RunSummary, pathlib.Path] | None:
    """The record in a ``reuse`` folder made with exactly ``spec``'s settings, as ``(path, its data,
    its summary, its npz)``, or ``None`` (:func:`adopt_reused_records`); a one-line ``ZooError`` for
    a record there that is not one or has lost its evaluations file.

    :param fingerprint: today's numerics fingerprint: a record made with another one, or with none,
        does not count (``None``: any fingerprint counts, for counting what another fingerprint holds)
    """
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
        if fingerprint is not None and summary.fingerprint != fingerprint:
            continue  # the same cell, computed by other numerics: a draw, not this machine's run
        npz = summary.evaluations_path(source)
        if npz is None or not npz.is_file():
            raise ZooError(f"{source}: its evaluations file {summary.evaluations} is missing")
        return source, data, summary, npz
    return None


def plan_table(study: Study, specs: list[RunSpec], reuse: list[pathlib.Path], n_jobs: int = 1,
               fingerprint: str | None = None, retrain_other_fingerprint: bool = False) -> str:
    """``study --plan``: per setting and variant, the cells recorded (and how many of those come from
    another numerics fingerprint than today's, or from none), those a ``reuse`` folder holds with
    today's fingerprint (copied at the next run), those left to train, and the time they would take at
    the median wall time of the variant's known runs there (recorded or reusable), else of its runs in
    the other settings, else of the runs there of the variants of its column (``algo``). Nothing runs
    and nothing is written.

    :param fingerprint: today's fingerprint (``None``: :func:`~sb3_br.common.provenance.numerics_fingerprint`)
    :param retrain_other_fingerprint: the cells of another fingerprint's records count as to train
        (``study --retrain-other-fingerprint``)
    """
    fingerprint = numerics_fingerprint() if fingerprint is None else fingerprint
    rows = ["| setting | variant | cells | recorded | other fingerprint | from reuse | to train | median wall "
            "| to train: time |",
            "|---|---|---|---|---|---|---|---|---|"]
    known: dict[tuple[str, str], list[RunSummary]] = {}
    plan: list[tuple[str, str, int, int, int, int, int]] = []
    others: list[str] = []
    refused = 0
    for setting in study.settings:
        for variant in study.variants:
            mine = [sp for sp in specs if sp.setting == setting.name and sp.column.label == variant.name]
            if not mine:  # --variants left it out
                continue
            # read_record checks each record as the run would: another run's settings stop the plan too.
            recorded = [r.summary for r in (read_record(sp) for sp in mine) if r is not None]
            unrecorded = [sp for sp in mine if not sp.record_path.is_file()]
            reusable = [found[2] for found in (reusable_record(sp, reuse, fingerprint) for sp in unrecorded)
                        if found is not None]
            refused += sum(reusable_record(sp, reuse) is not None for sp in unrecorded) - len(reusable)
            foreign = [s for s in recorded if s.fingerprint != fingerprint]
            for found in sorted({s.fingerprint or UNKNOWN for s in foreign}):
                seeds = sorted(s.seed for s in foreign if (s.fingerprint or UNKNOWN) == found)
                others.append(f"- {setting.name} / {variant.name}: seeds {_seed_list(seeds)}, fingerprint {found}")
            known[(setting.name, variant.name)] = recorded + reusable
            left = len(mine) - len(recorded) - len(reusable) + (len(foreign) if retrain_other_fingerprint else 0)
            plan.append((setting.name, variant.name, len(mine), len(recorded), len(foreign), len(reusable), left))
    base = {v.name: v.base for v in study.variants}
    total, unknown, left_all = 0.0, 0, 0
    for setting, variant, cells, recorded, foreign, reusable, left in plan:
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
        rows.append(f"| {setting} | {variant} | {cells} | {recorded} | {foreign} | {reusable} | {left} "
                    f"| {'—' if wall is None else f'{wall:.0f} s'} | {time} |")
    jobs = max(1, n_jobs)
    summary = f"To train: {left_all} cell(s)"
    if left_all > unknown:
        summary += (f", about {total / 3600:.1f} h of runs at the median walls above"
                    f" ({total / 3600 / jobs:.1f} h on {jobs} job(s), if they run as fast side by side)")
    if unknown:
        summary += f"; {unknown} cell(s) of variants with no known run, not counted"
    lines = [f"study {study.name}: plan (nothing runs, nothing is written)", "", *rows, "", summary + "."]
    if refused:
        lines += ["", f"{refused} record(s) of identical runs in the reuse folders were made with another numerics "
                      "fingerprint than today's (or with none): not copied, their cells count as to train."]
    if others:
        lines += ["", f"Recorded cells from another numerics fingerprint than today's ({fingerprint}) or from none "
                      "(made before records stored one): the report treats their pairs with today's runs as unpaired "
                      "draws" + ("; --retrain-other-fingerprint trains them again (counted above)."
                                 if retrain_other_fingerprint else "; --retrain-other-fingerprint trains them again."),
                  *others]
    return "\n".join(lines)


def _seed_list(seeds: list[int]) -> str:
    """``0-7``, ``0, 2, 5-6``: seeds as runs of consecutive numbers."""
    parts: list[str] = []
    for seed in seeds:
        if parts and seed == int(parts[-1].rpartition("-")[2]) + 1:
            head = parts[-1].partition("-")[0]
            parts[-1] = f"{head}-{seed}"
        else:
            parts.append(str(seed))
    return ", ".join(parts)


def _walls(summaries: list[RunSummary]) -> list[float]:
    """The wall times the runs recorded."""
    return [float(s.wall_time_s) for s in summaries if s.wall_time_s is not None]


def adopt_reused_records(specs: list[RunSpec], reuse: list[pathlib.Path], fingerprint: str | None = None) -> int:
    """Copy into each unrecorded cell's record an identical run's record from a ``reuse`` folder, made
    with today's numerics fingerprint.

    A record counts only where its stored settings equal the cell's exactly (label, algorithm, env
    key, seed and every hyperparameter, ``n_envs`` and ``n_timesteps`` included) and its fingerprint
    equals ``fingerprint``: then it is the run this machine and this code would make of the cell, bit
    for bit, and training it again would spend CPU time on the same numbers. A seeded run repeats only
    where the same code computes the same floats: the records made up to 2026-12-17 do not repeat on
    the machine of the later ones, for any algorithm (br-TD3, ITD3 and br-SAC alike), while those made
    since repeat bit for bit (docs/results_studies.md). Every record now stores its provenance; records
    of another fingerprint, or of none (made before records stored it), are draws of the cell, and the
    cell trains. The copy keeps the run's own wall
    time and provenance and says where it came from (``copied_from``); the npz is written before the
    summary, as :func:`collect_run` does. Returns how many cells were adopted.

    :param fingerprint: today's fingerprint (``None``: :func:`~sb3_br.common.provenance.numerics_fingerprint`)
    """
    fingerprint = numerics_fingerprint() if fingerprint is None else fingerprint
    adopted = 0
    for spec in specs:
        if spec.record_path.is_file():
            continue
        found = reusable_record(spec, reuse, fingerprint)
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
    if opts.no_report and (opts.report_only or opts.plan):
        other = "--report-only" if opts.report_only else "--plan"
        raise ZooError(f"--no-report trains cells and writes no report: it cannot go with {other}")
    if opts.plan:
        print(plan_table(study, train, study.reuse, opts.n_jobs,
                         retrain_other_fingerprint=opts.retrain_other_fingerprint))
        return {}
    if study.reuse and not opts.report_only:
        adopted = adopt_reused_records(specs, study.reuse)
        if adopted:
            print(f"study: {adopted} cell(s) copied from identical runs in {', '.join(map(str, study.reuse))}")
        refused = sum(not s.record_path.is_file() and reusable_record(s, study.reuse) is not None for s in specs)
        if refused:
            print(f"study: {refused} identical run(s) in the reuse folders not copied: made with another numerics "
                  f"fingerprint than today's ({numerics_fingerprint()}) or with none")
    records = run_grid(train, opts.n_jobs, opts.device, opts.report_only, "study",
                       f", budget {budget:g}, output {out}", opts.backend, opts.ray_address,
                       retrain_other_fingerprint=opts.retrain_other_fingerprint)
    if opts.no_report:
        print(f"study: {len(records)} of the {len(train)} chosen cell(s) recorded in {records_dir}; no report written "
              "(--no-report): write it with --report-only")
        return {}
    if len(train) < len(specs):  # --variants, --settings: the report still covers every recorded cell
        records = run_grid(specs, report_only=True, name="study", detail=f", output {out}")
    if study.report == "benchmark":
        from sb3_br.zoo.lab.stats import load_random_baselines, write_benchmark_report

        random_baselines(study, specs, records_dir)
        runs = {r.path: r.summary for r in records.values()}
        if not runs:
            raise ZooError(f"{records_dir}: no recorded run of study {study.name!r} yet: nothing to report")
        try:
            reps = {} if study.bootstrap_reps is None else {"reps": study.bootstrap_reps}
            # Read once, handed to both the paired sections and the rliable report (which would read them again).
            no_success = settings_without_success(records_dir)
            random_returns = load_random_baselines(records_dir)
            extra = (paired_report(study, records, no_success) + "\n"
                     + across_settings_report(study, records, random_returns, no_success))
            written = write_benchmark_report(records_dir, out, random_returns=random_returns, runs=runs, **reps,
                                             no_success=no_success, extra=extra)
        except ValueError as exc:  # e.g. no run beats the random team yet: the normalized return is undefined
            raise ZooError(f"benchmark report of {study.name!r}: {exc}") from None
    elif study.report == "teams":
        from sb3_br.zoo.lab.team_report import team_returns_figure

        random_baselines(study, specs, records_dir)
        random = load_random_records(records_dir)
        text = study_teams_report(study, specs, records, random)
        text += "\n" + paired_report(study, records, settings_without_success(records_dir))
        table = write_text(out / f"{study.name}.md", text)
        figure = team_returns_figure([r.summary for r in records.values()], [s.name for s in study.settings],
                                     [v.name for v in study.variants], out / f"{study.name}.png",
                                     {k: r["agent_returns"] for k, r in random.items()})
        written = {"table": table, "figure": figure}
    elif study.report == "trap":
        written = write_trap_report(study, specs, records, out)
    else:
        from sb3_br.zoo.lab.stats import learning_curves_figure

        text = study_table(study, specs, records)
        text += ("\n" + paired_report(study, records, settings_without_success_flag(study, specs)) + "\n"
                 + diagnostics_table(study, records))
        written = {}
        if study.compare == "table1":
            from sb3_br.zoo.lab.paper_compare import comparison_figure, comparison_table, variant_rows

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


def write_trap_report(study: Study, specs: list[RunSpec], records: dict[int, Any], out: pathlib.Path
                      ) -> dict[str, pathlib.Path]:
    """``report: trap`` (:mod:`sb3_br.zoo.lab.trap_report`): where each team ends, what failed first on the
    game, every br variant paired with its independent twin, and a contour figure per game setting."""
    from sb3_br.zoo.lab.paired import SUMMARY_METRICS, paired_section
    from sb3_br.zoo.lab.trap_report import (
        GAME_ENV,
        diagnostics_means,
        game_payoff,
        in_basin,
        trajectory_figure,
        trap_table,
        twin_references,
    )

    runs = {r.path: r.summary for r in records.values()}
    if not runs:
        raise ZooError(f"study {study.name!r}: no recorded run yet: nothing to report")
    cfg_of = {s.setting: s.cfg for s in specs}
    settings, figures = [], {}
    for setting in study.settings:
        cfg = cfg_of[setting.name]
        env_kwargs = dict(cfg.hyperparams.get("env_kwargs") or {})
        game = cfg.env_id == GAME_ENV
        settings.append((setting.name, cfg.env_id, game_payoff(env_kwargs) if game else None))
    titles = [(v.name, v.column.title) for v in study.variants]
    text = [f"# Study {study.name}", "", study.description, "", trap_table(settings, titles, runs)]
    for name, _, payoff in settings:
        if payoff is None:
            continue
        text.append(diagnostics_means(name, titles, runs, payoff))
        scale = float((cfg_of[name].hyperparams.get("env_kwargs") or {}).get("action_scale", 10.0))
        figures[f"figure_{name}"] = trajectory_figure(runs, name, titles, payoff, scale, out / f"{study.name}_{name}.png")
        text += [f"![{name}: greedy joint actions over training]({study.name}_{name}.png)", ""]
    twins = twin_references([(v.name, v.column.algo) for v in study.variants], {v.name for v in study.variants})
    metrics = {"global basin": (in_basin, 2), **SUMMARY_METRICS}
    names = [v.name for v in study.variants]
    also = study_second_references(study)
    if twins:
        reference = next(iter(twins.values()))
        shown = [n for n in names if n in twins or n == reference or n in also]
        text.append(paired_section(list(runs.values()), reference, shown,
                                   [s.name for s in study.settings], metrics=metrics,
                                   titles=dict(titles), reference_of={k: v for k, v in twins.items() if v != reference},
                                   also=also))
    table = write_text(out / f"{study.name}.md", "\n".join(text))
    return {"table": table, **figures}
