"""The benchmark's statistics: IQM with stratified-bootstrap intervals, the table and the figures.

:func:`write_benchmark_report` turns a folder of run summaries (:mod:`sb3_br.zoo.run_summary`:
``{setting}/{label}/seed_{seed}.json`` and ``{setting}/random.json``) into ``benchmark.md`` (IQM and
95% intervals of the final greedy success rate and of the normalized return, the d_ev / d_ex sums of
Table 1), a performance profile and learning curves, with ``rliable`` (Agarwal et al., 2021): the
settings are its tasks and the seeds its runs.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import pathlib
from collections.abc import Collection, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from sb3_br.zoo.plots import (
    load_evaluations,
    mean_and_band,
    on_common_steps,
    save_figure,
    smooth,
    success_curve,
    team_reward_curve,
)
from sb3_br.zoo.reproduce import COLUMNS
from sb3_br.zoo.run_summary import (
    FINAL_K,
    RANDOM_FILE,
    RunSummary,
    collect_run,
    load_random_baselines,
    load_summaries,
    median_wall,
    random_team_return,
    settings_without_success,
    summary_from_evaluations,
    summary_path,
    write_random_baseline,
)
from sb3_br.zoo.utils import write_text

__all__ = [
    "FINAL_K", "Aggregate", "RunSummary", "aggregate", "benchmark_table", "collect_run", "event_totals",
    "learning_curves_figure", "load_random_baselines", "load_summaries", "normalization_bounds", "normalized_return",
    "performance_profile_figure", "random_team_return", "settings_without_success", "summary_from_evaluations",
    "summary_path", "undefined_normalization", "write_benchmark_report", "write_random_baseline",
]

BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
# The benchmark's row order; other labels follow, sorted.
BENCHMARK_LABELS = ("br_td3-d", "br_td3-n", "br_sac-d", "br_sac-n", "maddpg", "masac", "itd3", "isac")
METRICS = ("success_rate", "normalized_return", "team_return")


def _rliable() -> tuple[Any, Any]:
    """rliable's ``library`` and ``metrics`` modules, or an ``ImportError`` that says what to install."""
    try:
        from rliable import library, metrics
    except (ImportError, TypeError) as e:
        # arch 7 (rliable pins arch<8) calls pandas' deprecate_kwarg with the pre-3.0 signature.
        raise ImportError(f"rliable cannot be imported ({type(e).__name__}: {e}); it needs the 'benchmark' extra "
                          "with arch<8 and pandas<3: pip install 'rliable>=1.0' 'arch<8' 'pandas<3'") from e
    return library, metrics


def normalization_bounds(summaries: Sequence[RunSummary], random_returns: Mapping[str, float],
                         skip_undefined: bool = False) -> dict[str, tuple[float, float]]:
    """Setting -> ``(R_random, R_max)`` of the normalized return.

    ``R_max`` is the best final team return of any run in the setting: its rewards are all negative
    (distances to the goals) and no optimum is known, so the best run observed stands for it.

    :param skip_undefined: leave out a setting where no run beats the random team (its normalized
        return is undefined, e.g. a setting with its first runs only) instead of raising
    """
    bounds = {}
    for setting in sorted({s.setting for s in summaries}):
        if setting not in random_returns:
            raise ValueError(f"setting {setting!r}: no random-team return (its {RANDOM_FILE}, or pass it)")
        r_random = float(random_returns[setting])
        r_max = max(s.team_return for s in summaries if s.setting == setting)
        if not r_max > r_random:
            if skip_undefined:
                continue
            raise ValueError(f"setting {setting!r}: no run beats the random team ({r_max:g} <= {r_random:g}): "
                             "the normalized return is undefined")
        bounds[setting] = (r_random, r_max)
    return bounds


def undefined_normalization(summaries: Sequence[RunSummary], random_returns: Mapping[str, float]) -> list[str]:
    """The settings where no run beats the random team: their normalized return is undefined."""
    defined = normalization_bounds(summaries, random_returns, skip_undefined=True)
    return sorted({s.setting for s in summaries} - set(defined))


def _unscored_settings(summaries: Sequence[RunSummary], random_returns: Mapping[str, float],
                       no_success: Collection[str]) -> dict[str, set[str]]:
    """Metric -> the settings it cannot score: no success flag, or no run above the random team."""
    return {"success_rate": set(no_success), "normalized_return": set(undefined_normalization(summaries, random_returns))}


def normalized_return(summary: RunSummary, bounds: Mapping[str, tuple[float, float]]) -> float:
    """``(R - R_random) / (R_max - R_random)``: 0 for the random team, 1 for the setting's best run."""
    r_random, r_max = bounds[summary.setting]
    return (summary.team_return - r_random) / (r_max - r_random)


def event_totals(summaries: Sequence[RunSummary]) -> dict[tuple[str, str], tuple[int, int, int]]:
    """``(label, setting) -> (d_ev, d_ex, runs)``: Table 1's counts, summed over the seeds."""
    totals: dict[tuple[str, str], tuple[int, int, int]] = {}
    for s in summaries:
        d_ev, d_ex, n = totals.get((s.label, s.setting), (0, 0, 0))
        totals[(s.label, s.setting)] = (d_ev + s.d_ev, d_ex + s.d_ex, n + 1)
    return totals


def ordered_labels(summaries: Sequence[RunSummary]) -> list[str]:
    """The benchmark's labels first, in its order, then any other label, sorted."""
    labels = {s.label for s in summaries}
    return [*(lb for lb in BENCHMARK_LABELS if lb in labels), *sorted(labels - set(BENCHMARK_LABELS))]


def score_matrix(summaries: Sequence[RunSummary], label: str, metric: str, settings: Sequence[str],
                 random_returns: Mapping[str, float] | None = None) -> np.ndarray:
    """rliable's ``(runs, tasks)`` scores of ``label``: seeds (sorted) down, ``settings`` across."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
    bounds: Mapping[str, tuple[float, float]] = {}
    if metric == "normalized_return":
        if random_returns is None:
            raise ValueError("metric 'normalized_return' needs the random-team returns (random_returns)")
        bounds = normalization_bounds(summaries, random_returns, skip_undefined=True)
        for setting in settings:
            if setting not in bounds:  # raises the ValueError that names the setting
                normalization_bounds([s for s in summaries if s.setting == setting], random_returns)
    columns = []
    for setting in settings:
        runs = sorted((s for s in summaries if s.label == label and s.setting == setting), key=lambda s: s.seed)
        if not runs:
            raise ValueError(f"algorithm {label!r}: no run in setting {setting!r}")
        columns.append([normalized_return(s, bounds) if bounds else getattr(s, metric) for s in runs])
    if len({len(c) for c in columns}) > 1:
        counts = ", ".join(f"{st}: {len(c)}" for st, c in zip(settings, columns))
        raise ValueError(f"algorithm {label!r}: unequal runs per setting ({counts}); the stratified bootstrap needs equal")
    return np.asarray(columns, dtype=np.float64).T


@contextlib.contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    # rliable 1.2's StratifiedBootstrap.update_indices draws from np.random.choice (numpy's global
    # generator) and never uses the random_state it is given: seed the global one and put it back.
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


@dataclasses.dataclass(frozen=True)
class Aggregate:
    """One algorithm's aggregate of a metric over its runs and tasks, with bootstrap intervals."""

    iqm: float
    iqm_low: float
    iqm_high: float
    mean: float
    mean_low: float
    mean_high: float
    n_runs: int
    n_tasks: int


def aggregate(summaries: Sequence[RunSummary], metric: str, random_returns: Mapping[str, float] | None = None,
              settings: Sequence[str] | None = None, reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED,
              confidence: float = CONFIDENCE, labels: Sequence[str] | None = None) -> dict[str, Aggregate]:
    """Per algorithm: IQM and mean of ``metric``, each with a stratified-bootstrap interval.

    rliable's ``aggregate_iqm`` (the 25%-trimmed mean of all runs x tasks scores) and
    ``get_interval_estimates`` (percentile intervals, runs resampled within each task). Each
    algorithm's bootstrap starts from ``seed``, so its interval does not depend on the other rows.

    :param metric: ``success_rate``, ``normalized_return`` (needs ``random_returns``) or ``team_return``
    :param settings: the tasks; default: every setting of the summaries
    :param reps: bootstrap replications
    :param labels: the algorithms to aggregate; default: all (the normalization always uses every run)
    """
    library, metrics = _rliable()
    if reps < 1:
        raise ValueError(f"reps must be at least 1, got {reps}")
    settings = sorted({s.setting for s in summaries}) if settings is None else list(settings)
    out = {}
    for label in ordered_labels(summaries) if labels is None else labels:
        scores = score_matrix(summaries, label, metric, settings, random_returns)

        def iqm_and_mean(x: np.ndarray) -> np.ndarray:
            return np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)])

        with _global_numpy_seed(seed):
            points, intervals = library.get_interval_estimates(
                {label: scores}, iqm_and_mean, reps=reps, confidence_interval_size=confidence)
        (iqm, mean), ((iqm_low, mean_low), (iqm_high, mean_high)) = points[label], intervals[label]
        out[label] = Aggregate(float(iqm), float(iqm_low), float(iqm_high), float(mean), float(mean_low),
                               float(mean_high), *scores.shape)
    return out


def _balanced(summaries: Sequence[RunSummary], label: str, settings: Sequence[str]) -> bool:
    """Whether ``label`` has runs in every one of ``settings``, as many in each (what rliable's matrix needs)."""
    counts = {sum(1 for s in summaries if s.label == label and s.setting == st) for st in settings}
    return len(counts) == 1 and 0 not in counts


def _number(x: float) -> str:
    text = f"{x:.2f}"
    return "0.00" if text == "-0.00" else text


def format_interval(a: Aggregate) -> str:
    """``IQM [low, high]`` with two decimals, e.g. ``0.42 [0.31, 0.55]``."""
    return f"{_number(a.iqm)} [{_number(a.iqm_low)}, {_number(a.iqm_high)}]"


def _title(label: str) -> str:
    return COLUMNS[label].title if label in COLUMNS else label


def benchmark_table(summaries: Sequence[RunSummary], random_returns: Mapping[str, float],
                    reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, no_success: Collection[str] = ()) -> str:
    """The headline table (Markdown): per algorithm, IQM [95% CI] of the final success rate and of the
    normalized return in each setting and over all settings; '—' where an algorithm has no run (or,
    for 'all', not the same number of runs in every setting).

    :param no_success: settings whose env reports no success: their success cells are '—' and
        'all: success' is over the other settings. A setting where no run beats the random team has
        no normalized return (:func:`undefined_normalization`): its cells are '—' the same way.
    """
    settings = sorted({s.setting for s in summaries})
    labels = ordered_labels(summaries)
    unscored = _unscored_settings(summaries, random_returns, no_success)
    header = ["algorithm", "runs"]
    for setting in [*settings, "all"]:
        header += [f"{setting}: success", f"{setting}: norm. return"]
    lines = ["| " + " | ".join(header) + " |", "|---|---|" + "---|" * (len(header) - 2)]
    cells: dict[str, list[str]] = {label: [] for label in labels}
    for subset in [[s] for s in settings] + [settings]:
        for label in labels:
            if not _balanced(summaries, label, subset):
                cells[label] += ["—", "—"]
                continue
            for metric in ("success_rate", "normalized_return"):
                scored = [st for st in subset if st not in unscored[metric]]
                if not scored:
                    cells[label].append("—")
                    continue
                agg = aggregate(summaries, metric, random_returns, scored, reps, seed, labels=[label])[label]
                cells[label].append(format_interval(agg))
    for label in labels:
        n_runs = len([s for s in summaries if s.label == label])
        lines.append(f"| {_title(label)} | {n_runs} | " + " | ".join(cells[label]) + " |")
    return "\n".join(lines) + "\n"


def events_table(summaries: Sequence[RunSummary], no_success: Collection[str] = ()) -> str:
    """Markdown: per algorithm and setting, ``d_ev / d_ex`` summed over the seeds (Table 1's counts);
    '—' in the settings of ``no_success``, whose env reports no success to count."""
    settings = sorted({s.setting for s in summaries})
    totals = event_totals(summaries)
    lines = ["| algorithm | " + " | ".join(f"{st}: d_ev / d_ex" for st in settings) + " |",
             "|---|" + "---|" * len(settings)]
    for label in ordered_labels(summaries):
        row = [f"{totals[(label, st)][0]} / {totals[(label, st)][1]}"
               if (label, st) in totals and st not in no_success else "—" for st in settings]
        lines.append(f"| {_title(label)} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def wall_table(summaries: Sequence[RunSummary]) -> str:
    """Markdown: per algorithm and setting, the median wall time of a run (what each algorithm costs)."""
    settings = sorted({s.setting for s in summaries})
    lines = ["| algorithm | " + " | ".join(settings) + " |", "|---|" + "---|" * len(settings)]
    for label in ordered_labels(summaries):
        row = [median_wall(s for s in summaries if (s.label, s.setting) == (label, st)) for st in settings]
        lines.append(f"| {_title(label)} | " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n"


def score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """The fraction of ``scores`` (runs x tasks) above each threshold of ``taus``: rliable's
    ``score_distributions`` (``np.mean(scores > tau)`` per tau) in one comparison instead of a Python
    call per threshold, which made the bootstrap of a profile most of a benchmark report's time."""
    above = np.asarray(scores).reshape(-1, 1) > np.asarray(taus).reshape(1, -1)
    return above.mean(axis=0)


def performance_profile_figure(summaries: Sequence[RunSummary], random_returns: Mapping[str, float],
                               path: str | os.PathLike, reps: int = BOOTSTRAP_REPS,
                               seed: int = BOOTSTRAP_SEED, no_success: Collection[str] = ()) -> pathlib.Path:
    """Score distributions (rliable's performance profiles): the fraction of runs x settings with a
    final success rate, or a normalized return, above each threshold tau, with 95% bootstrap bands.

    Algorithms without the same number of runs in every setting are left out (no stratified bootstrap).

    :param no_success: settings whose env reports no success, left out of the success profile (and
        settings where no run beats the random team, out of the normalized-return profile)
    """
    import matplotlib.pyplot as plt

    library, _ = _rliable()
    settings = sorted({s.setting for s in summaries})
    labels = [lb for lb in ordered_labels(summaries) if _balanced(summaries, lb, settings)]
    unscored = _unscored_settings(summaries, random_returns, no_success)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), squeeze=False)
    for ax, metric, xlabel in zip(axes[0], ("success_rate", "normalized_return"),
                                  ("final greedy success rate", "normalized return")):
        scored = [st for st in settings if st not in unscored[metric]]
        scores = {lb: score_matrix(summaries, lb, metric, scored, random_returns) for lb in labels} if scored else {}
        low = min([0.0, *(float(x.min()) for x in scores.values())])
        taus = np.linspace(low, 1.0, 101)
        profiles: dict[str, np.ndarray] = {}
        cis: dict[str, np.ndarray] = {}
        if scores:
            with _global_numpy_seed(seed):
                profiles, cis = library.create_performance_profile(scores, taus, reps=reps,
                                                                   custom_profile_func=score_distribution)
        for lb in scores:
            (line,) = ax.plot(taus, profiles[lb], label=_title(lb))
            ax.fill_between(taus, cis[lb][0], cis[lb][1], color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_xlabel(f"{xlabel} (τ)")
        ax.set_ylabel("fraction of runs with score > τ")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if scores:
            ax.legend(fontsize=8)
        elif labels:  # every setting without a success flag, or without a run above the random team
            empty = "no setting reports success" if metric == "success_rate" else "no run beats the random team"
            ax.text(0.5, 0.5, empty, ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(f"Performance profiles over {len(settings)} setting(s) x seeds; bands: 95% stratified bootstrap "
                 f"({reps} reps)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return save_figure(fig, path)


def learning_curves_figure(runs: Mapping[pathlib.Path, RunSummary], path: str | os.PathLike,
                           no_success: Collection[str] = ()) -> pathlib.Path:
    """Success rate and team return against timesteps, one column per setting, one line per algorithm:
    each run Savitzky-Golay smoothed (``plots.smooth``), the mean over seeds and its 95% t band.

    :param runs: summary path -> summary (:func:`load_summaries`); runs without an npz are skipped
    :param no_success: settings whose env reports no success: no success curves there
    """
    import matplotlib.pyplot as plt

    summaries = list(runs.values())
    settings = sorted({s.setting for s in summaries})
    fig, axes = plt.subplots(2, max(len(settings), 1), figsize=(6 * max(len(settings), 1), 8), squeeze=False)
    for col, setting in enumerate(settings):
        for label in ordered_labels(summaries):
            mine = sorted(((p, s) for p, s in runs.items() if s.setting == setting and s.label == label),
                          key=lambda ps: ps[1].seed)
            data = [load_evaluations(npz) for p, s in mine if (npz := s.evaluations_path(p)) is not None]
            data = [d for d in data if len(d["timesteps"])]
            if not data:
                continue
            for row, curve in enumerate((success_curve, team_reward_curve)):
                if curve is success_curve and setting in no_success:
                    continue
                # Seeds evaluate at different timesteps where episodes end on success: one shared grid.
                x, curves = on_common_steps([d["timesteps"] for d in data], [smooth(curve(d))[0] for d in data])
                mean, low, high = mean_and_band(curves, level=CONFIDENCE)
                if curve is success_curve:  # a rate: the t band (and the smoothing) can overshoot [0, 1]
                    mean, low, high = (np.clip(a, 0.0, 1.0) for a in (mean, low, high))
                ax = axes[row][col]
                (line,) = ax.plot(x, mean, label=f"{_title(label)} ({len(data)} runs)")
                ax.fill_between(x, low, high, color=line.get_color(), alpha=0.15, linewidth=0)
        if setting in no_success:
            axes[0][col].text(0.5, 0.5, "no success flag in this world", ha="center", va="center",
                              transform=axes[0][col].transAxes)
        for row, ylabel in enumerate(("greedy success rate", "mean team return per episode")):
            ax = axes[row][col]
            ax.set_title(setting)
            ax.set_xlabel("timesteps")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
            if ax.lines and (row, col) == (0, 0):  # the same algorithms everywhere: one legend
                ax.legend(fontsize=8)
    fig.suptitle("Savitzky-Golay smoothed per run (window 31, shrunk for short runs); line: mean over seeds; "
                 f"band: {CONFIDENCE:.0%} CI of the mean (t over seeds)", fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return save_figure(fig, path)


def benchmark_report(runs: Mapping[pathlib.Path, RunSummary], random_returns: Mapping[str, float],
                     reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, no_success: Collection[str] = (),
                     extra: str = "") -> str:
    """``benchmark.md``: the headline table, the normalization, the d_ev / d_ex sums and the figures.

    :param no_success: settings whose env reports no success (see :func:`benchmark_table`)
    :param extra: Markdown put before the figures (a study's paired comparisons)
    """
    summaries = list(runs.values())
    if not summaries:
        raise ValueError("no run summary to aggregate")
    bounds = normalization_bounds(summaries, random_returns, skip_undefined=True)
    settings = {s.setting for s in summaries}
    undefined = sorted(settings - bounds.keys())  # what undefined_normalization gives, from these bounds
    final_ks = sorted({s.final_k for s in summaries})
    finals = sorted({s.final_episodes for s in summaries})
    if all(f > 0 for f in finals):
        scored = (f"Each run's final score comes from its final model's evaluation of "
                  f"{'/'.join(map(str, finals))} greedy episodes on fresh worlds.")
    else:
        scored = f"Each run's final score is the mean of its last {', '.join(map(str, final_ks))} greedy evaluations."
    lines = [
        "# Benchmark",
        "",
        f"{len(summaries)} runs: {len(ordered_labels(summaries))} algorithms x {len(settings)} settings x seeds. "
        f"{scored} "
        "Each cell: interquartile mean (IQM, rliable) over runs x settings, [95% stratified-bootstrap percentile "
        f"interval, {reps} reps, seed {seed}]. '—': no run, or (for 'all') not the same number of runs in every "
        "setting.",
        *([f"No success flag in {', '.join(sorted(no_success))}: success there is '—', 'all: success' is over the "
           "other settings, and the ranking rests on the normalized return."] if no_success else []),
        "",
        benchmark_table(summaries, random_returns, reps, seed, no_success),
        "Normalized return: (R - R_random) / (R_max - R_random), R the run's final mean team return per episode, "
        "R_random the random team's in the same setting, R_max the best final return of any run in that setting "
        "(the rewards are all negative and no optimum is known).",
        "",
        "| setting | R_random | R_max |",
        "|---|---|---|",
        *(f"| {st} | {r_random:.3f} | {r_max:.3f} |" for st, (r_random, r_max) in bounds.items()),
        *(f"| {st} | {random_returns[st]:.3f} | {max(s.team_return for s in summaries if s.setting == st):.3f} "
          "(undefined) |" for st in undefined),
        "",
        *([f"No run beats the random team yet in {', '.join(undefined)}: the normalized return is undefined there, "
           "its cells are '—', and 'all: norm. return' is over the other settings.", ""] if undefined else []),
        "## Successful episodes (Table 1's d_ev / d_ex, summed over the seeds)",
        "",
        events_table(summaries, no_success),
        "## Cost (median wall time of a run, two runs side by side on 2 cores)",
        "",
        wall_table(summaries),
        *([extra] if extra else []),
        "## Figures",
        "",
        "![performance profiles](performance_profile.png)",
        "",
        "![learning curves](learning_curves.png)",
        "",
    ]
    return "\n".join(lines)


def write_benchmark_report(summary_folder: str | os.PathLike, out_folder: str | os.PathLike,
                           random_returns: Mapping[str, float] | None = None, reps: int = BOOTSTRAP_REPS,
                           seed: int = BOOTSTRAP_SEED, runs: Mapping[pathlib.Path, RunSummary] | None = None,
                           no_success: Collection[str] | None = None, extra: str = "") -> dict[str, pathlib.Path]:
    """Read every run summary under ``summary_folder`` and write ``benchmark.md``,
    ``performance_profile.png`` and ``learning_curves.png`` into ``out_folder``.

    The same summaries give byte-identical Markdown (seeded bootstrap, sorted inputs, no dates).

    :param random_returns: setting -> random-team return; default: the folder's ``{setting}/random.json``
    :param runs: the summaries to report (path -> summary, e.g. one study's cells); default: every
        one under ``summary_folder``
    :param no_success: settings whose env reports no success; default: the folder's ``random.json``
        files that say so (:func:`settings_without_success`)
    :param extra: Markdown put into ``benchmark.md`` before the figures (a study's paired comparisons)
    """
    runs = load_summaries(summary_folder) if runs is None else dict(sorted(runs.items()))
    if not runs:
        raise ValueError(f"{summary_folder}: no run summary (seed_*.json)")
    if random_returns is None:
        random_returns = load_random_baselines(summary_folder)
    if no_success is None:
        no_success = settings_without_success(summary_folder)
    out = pathlib.Path(out_folder)
    summaries = list(runs.values())
    return {
        "benchmark": write_text(out / "benchmark.md", benchmark_report(runs, random_returns, reps, seed, no_success, extra)),
        "performance_profile": performance_profile_figure(summaries, random_returns, out / "performance_profile.png",
                                                          reps, seed, no_success),
        "learning_curves": learning_curves_figure(runs, out / "learning_curves.png", no_success),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m sb3_br.zoo.stats RESULTS [-o OUT]``: regenerate the benchmark report from the summaries."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", help="folder of run summaries ({setting}/{label}/seed_{seed}.json)")
    parser.add_argument("-o", "--out", default="docs/benchmark", help="where benchmark.md and the figures go")
    parser.add_argument("--reps", type=int, default=BOOTSTRAP_REPS, help="bootstrap replications")
    parser.add_argument("--seed", type=int, default=BOOTSTRAP_SEED, help="seed of the bootstrap")
    args = parser.parse_args(argv)
    for path in write_benchmark_report(args.results, args.out, reps=args.reps, seed=args.seed).values():
        print(f"Wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
