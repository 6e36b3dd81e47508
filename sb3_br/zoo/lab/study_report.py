"""The reports of ``sb3-br study`` (:mod:`sb3_br.zoo.lab.study`), built from a study's records alone.

The table of a ``report: table`` study (:func:`study_table`), the per-team table of ``report: teams``
(:func:`study_teams_report`), the paired section every kind carries (:func:`paired_report`; the
benchmark's over all its settings at once, :func:`across_settings_report`), the final training
diagnostics (:func:`diagnostics_table`), and the random team each normalized report needs
(:func:`random_baselines`, measured once per setting and recorded beside the runs).
"""

from __future__ import annotations

import json
import math
import pathlib
from collections.abc import Collection, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_br.common.evaluation import has_success_flag
from sb3_br.zoo.config import make_envs
from sb3_br.zoo.exp_manager import EVAL_SEED_OFFSET
from sb3_br.zoo.lab.run_summary import (
    RANDOM_FILE,
    median_wall,
    random_team_evaluation,
    write_random_baseline,
)
from sb3_br.zoo.lab.runs import Record, RunSpec
from sb3_br.zoo.utils import ZooError

if TYPE_CHECKING:  # the study module imports this one
    from sb3_br.zoo.lab.study_file import Study

RANDOM_EPISODES = 100


def _mean_std(values: list[float], digits: int = 2) -> str:
    if not values:
        return "—"
    text = f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"
    return text.replace("-", "−")


def _final_words(records: Mapping[int, Record]) -> str:
    """How the records' final numbers were measured, for a report's legend."""
    episodes = sorted({r.summary.final_episodes for r in records.values()})
    if episodes and all(e > 0 for e in episodes):
        return f"the final model's greedy success rate and team return over {'/'.join(map(str, episodes))} episodes"
    return "final greedy success rate and team return (mean of the last evaluations)"


def _reward_per_step(record: Record) -> float:
    """Mean team reward per step over every evaluation episode of the run (Table 1's r, team mean)."""
    from sb3_br.zoo.lab.plots import load_evaluations

    path = record.evaluations
    if path is None:
        return math.nan
    ev = load_evaluations(path)
    results = np.asarray(ev["results"], dtype=np.float64)
    lengths = np.maximum(np.asarray(ev["ep_lengths"], dtype=np.float64), 1)
    return float((results.mean(axis=-1) / lengths).mean()) if results.size else math.nan


def _report_header(study: Study, specs: list[RunSpec]) -> list[str]:
    """The first lines of every study report: its title, description and grid (the same for each kind)."""
    timesteps = sorted({s.cfg.n_timesteps for s in specs})
    seeds = sorted({s.seed for s in specs})
    lines = [f"# Study: {study.name}", ""]
    if study.description:
        lines += [study.description, ""]
    return [*lines,
            f"{study.path.name}: {len(study.settings)} setting(s) x {len(study.variants)} variant(s) x seeds {seeds}, "
            f"{', '.join(map(str, timesteps))} timesteps per run."]


def study_table(study: Study, specs: list[RunSpec], records: dict[int, Record]) -> str:
    """The study's Markdown report: per setting and variant, the final success rate and return, the
    area under the success curve, r, d_ev and d_ex (mean ± std over the recorded seeds) and the count
    of recorded runs."""
    lines = [
        *_report_header(study, specs),
        f"success / return: {_final_words(records)}; AUC success: area under the success curve over every "
        "evaluation point, divided by the run length; r: mean team reward per step over every "
        "evaluation episode; d_ev / d_ex: successful evaluation / exploration episodes of a run. Each cell: mean ± std "
        "over the recorded seeds; wall: median wall time of a run. '—': no recorded run.",
        "",
        "| setting | variant | algorithm | runs | success | return | AUC success | r | d_ev | d_ex | wall |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    cells: dict[tuple[str, str], list[int]] = {}
    for i, spec in enumerate(specs):
        cells.setdefault((spec.setting, spec.column.label), []).append(i)
    algos = {v.name: v.column.algo for v in study.variants}
    for (setting, variant), indices in cells.items():
        done = [records[i] for i in indices if i in records]
        row = [setting, variant, algos[variant], f"{len(done)}/{len(indices)}",
               _mean_std([r.summary.success_rate for r in done]),
               _mean_std([r.summary.team_return for r in done], 1),
               _mean_std([r.summary.auc_success for r in done if r.summary.auc_success is not None]),
               _mean_std([_reward_per_step(r) for r in done], 3),
               _mean_std([float(r.summary.d_ev) for r in done], 1),
               _mean_std([float(r.summary.d_ex) for r in done], 1), median_wall(r.summary for r in done)]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", f"![learning curves]({study.name}.png)", ""]
    return "\n".join(lines)


def study_teams_report(study: Study, specs: list[RunSpec], records: dict[int, Record],
                       random: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """The ``report: teams`` Markdown: per setting, each variant's final return per team (teams read
    from the agent names, ``adversary_*`` / ``agent_*``), mean and 95% interval over the recorded seeds,
    and the final success rate where the env reports success; ``random``: setting -> its ``random.json``
    (the random team's reference row)."""
    from sb3_br.zoo.lab.team_report import teams_table

    planned: dict[tuple[str, str], int] = {}
    for spec in specs:
        planned[(spec.setting, spec.column.label)] = planned.get((spec.setting, spec.column.label), 0) + 1
    lines = [
        *_report_header(study, specs),
        "Each cell: a team's final return (the mean over its agents of each agent's mean episode return over the "
        "last evaluations), mean over the recorded seeds with the Student-t 95% interval of that mean; "
        "'—': no recorded run. success (worlds that report it): the final greedy success rate, likewise. "
        f"The random team's row: uniform random actions, {RANDOM_EPISODES} evaluation episodes, one value. "
        "wall: median wall time of a run.",
        "",
        *teams_table([r.summary for r in records.values()], [s.name for s in study.settings],
                     {v.name: v.column.algo for v in study.variants}, planned, random),
        f"![return per team]({study.name}.png)",
        "",
    ]
    return "\n".join(lines)


def study_twins(study: Study) -> dict[str, str]:
    """Best-response variant -> its independent twin in ``study`` (br-TD3-x -> ITD3, br-SAC-x -> ISAC, by
    the variants' algorithm column; :func:`~sb3_br.zoo.lab.paired.independent_twins`)."""
    from sb3_br.zoo.lab.paired import independent_twins

    return independent_twins([(v.name, v.column.algo) for v in study.variants])


def study_second_references(study: Study) -> dict[str, tuple[str, ...]]:
    """Variant -> the other references its ``also_paired_with`` names (the variants that have any)."""
    return {v.name: v.also_paired_with for v in study.variants if v.also_paired_with}


def paired_report(study: Study, records: Mapping[int, Record], no_success: Collection[str] = ()) -> str:
    """The report's paired section: every variant minus the study's reference, seed by seed, then each
    best-response variant minus its independent twin (:func:`~sb3_br.zoo.lab.paired.paired_section`)."""
    from sb3_br.zoo.lab.paired import SUMMARY_METRICS, paired_section

    titles = {v.name: v.column.title for v in study.variants}
    runs = [r.summary for r in records.values()]
    metrics = None
    if study.report == "teams":
        # Competing teams: each team's own return (the mean over every agent would mix the two sides).
        from sb3_br.zoo.lab.team_report import team_returns

        teams = list(dict.fromkeys(t for r in runs for t in team_returns(r)))
        metrics = {"final success": SUMMARY_METRICS["final success"],
                   **{f"{t} return": ((lambda s, t=t: team_returns(s).get(t)), 2) for t in teams}}
    reference_of = {v.name: v.paired_with for v in study.variants if v.paired_with and v.paired_with != study.reference}
    return paired_section(runs, study.reference, [v.name for v in study.variants], [s.name for s in study.settings],
                          no_success=sorted(no_success), metrics=metrics, titles=titles, reference_of=reference_of,
                          twins=study_twins(study), also=study_second_references(study))


def across_settings_report(study: Study, records: Mapping[int, Record], random_returns: Mapping[str, float],
                           no_success: Collection[str] = ()) -> str:
    """The benchmark's paired comparison over its settings at once, with the reference and with each best-
    response variant's independent twin (:func:`~sb3_br.zoo.lab.paired.across_settings_section`): final success
    over the settings with a success flag, normalized return over those where it is defined (the headline
    table's normalization)."""
    from sb3_br.zoo.lab.paired import across_settings_section
    from sb3_br.zoo.lab.scores import normalization_bounds, normalized_return

    runs = [r.summary for r in records.values()]
    bounds = normalization_bounds(runs, random_returns, skip_undefined=True)
    settings = [s.name for s in study.settings]
    metrics = {
        "final success": ((lambda s: s.success_rate), 3, [st for st in settings if st not in no_success]),
        "final norm. return": ((lambda s: normalized_return(s, bounds)), 3, [st for st in settings if st in bounds]),
    }
    return across_settings_section(runs, study.reference, [v.name for v in study.variants], metrics,
                                   {v.name: v.column.title for v in study.variants}, twins=study_twins(study),
                                   also=study_second_references(study))


def diagnostics_table(study: Study, records: Mapping[int, Record]) -> str:
    """Markdown: per setting and variant, the final value of each training diagnostic that its
    records hold (``br_error``, ...; the mean of the last rounds, :class:`~sb3_br.common.callbacks.TrainDiagnostics`),
    mean over agents, then mean ± std over seeds; empty when no record holds any."""
    from sb3_br.common.br.diagnostics import DIAGNOSTICS

    rows = []
    for setting in study.settings:
        for variant in study.variants:
            runs = [r.summary for r in records.values()
                    if r.summary.setting == setting.name and r.summary.label == variant.name and r.summary.diagnostics]
            if not runs:
                continue
            cells = []
            for key in DIAGNOSTICS:
                per_run = [float(np.mean(values)) for s in runs
                           if (values := [d[key] for d in (s.diagnostics or {}).values() if key in d])]
                cells.append(_mean_std(per_run, 3) if len(per_run) == len(runs) else "—")
            rows.append(f"| {setting.name} | {variant.name} | {len(runs)} | " + " | ".join(cells) + " |")
    if not rows:
        return ""
    return "\n".join([
        "## Training diagnostics at the end of the run",
        "",
        "Each learner's diagnostics (docs/algorithms.md, \"Diagnostics\") over its last 50 training rounds, mean over "
        "the agents, then mean ± std over seeds; '—' where a variant has no such part (no best response, no native "
        "critic). br_error_const is the error of the constant guess (the batch mean of a_-i) that br_error must beat.",
        "",
        "| setting | variant | runs | " + " | ".join(DIAGNOSTICS) + " |",
        "|---|---|---|" + "---|" * len(DIAGNOSTICS),
        *rows,
        "",
    ])


def settings_without_success_flag(study: Study, specs: list[RunSpec]) -> set[str]:
    """The settings whose evaluation env reports no success (one random step in each; nothing is
    written): a table study's paired report shows '—' for their success metrics and states the
    detectable difference in return, as the benchmark's does from its random-team records."""
    found = set()
    for setting in study.settings:
        cfg = next((s.cfg for s in specs if s.setting == setting.name), None)
        if cfg is None:
            continue
        env, eval_env, _ = make_envs(cfg, seed=0)
        if not has_success_flag(eval_env):
            found.add(setting.name)
        for e in (env, eval_env):
            close = getattr(e, "close", None)
            if callable(close):
                close()
    return found


def random_baselines(study: Study, specs: list[RunSpec], records: pathlib.Path) -> None:
    """Measure the random team's return once per setting (its evaluation env, seed 0's goals) into
    ``{records}/{setting}/random.json``, unless it is there with the same env settings."""
    for setting in study.settings:
        cfg = next(s.cfg for s in specs if s.setting == setting.name)
        _, eval_env, resolved = make_envs(cfg, seed=0)
        settings = json.loads(json.dumps({"env_key": cfg.env_key, "env_id": cfg.env_id, "eval": resolved["eval"]}))
        path = records / setting.name / RANDOM_FILE
        if path.is_file():
            stored = json.loads(path.read_text())
            if stored.get("settings") != settings:
                raise ZooError(f"{path} was measured in other env settings than this study's setting {setting.name!r}; "
                               "use another --records folder or delete it")
            if "agent_returns" in stored and "success_rate" in stored:
                continue
        evaluation = random_team_evaluation(eval_env, RANDOM_EPISODES, seed=EVAL_SEED_OFFSET)
        value = evaluation.mean_reward
        agent_returns = dict(zip(evaluation.agents, evaluation.episode_rewards.mean(axis=0).tolist()))
        write_random_baseline(records, setting.name, value, RANDOM_EPISODES, EVAL_SEED_OFFSET,
                              success_flag=has_success_flag(eval_env), settings=settings, agent_returns=agent_returns,
                              success_rate=evaluation.success_rate)
        print(f"study: random team in {setting.name}: mean team return {value:.3f} ({RANDOM_EPISODES} episodes)")
