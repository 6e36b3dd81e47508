"""Paired comparisons of a study's variants with its reference row, seed by seed.

Every variant of a study runs the same seeds, and a seed gives every variant the same training and
evaluation worlds, episode by episode: each world of a particle batch and of a VMAS batch draws
every start from its own stream (``accepts_world_seeds``), so a world's k-th episode starts alike
for every variant whenever the ones before it ended (VMAS records made before its per-world streams
share only each world's first episode: docs/guides/vmas.md). So the honest question is not "is
variant A's mean above variant B's" but "by how much does A beat B on the same seeds".
:func:`~sb3_br.zoo.lab.differences.paired_difference` answers it for one metric
(:mod:`sb3_br.zoo.lab.differences`: the mean of the per-seed differences, a 95% expanded-percentile
bootstrap interval over seeds, the seeds ahead and the smallest difference the seeds could have
detected). A difference whose interval contains 0 is printed as "no measurable difference", never
as a ranking. :func:`paired_section` turns the records of a study into that Markdown section, one
table per setting;
:func:`across_settings_section` pairs the same seeds over several settings at once (the benchmark's
"all" column, seed by seed). Both also pair each best-response variant with its independent twin
(br-TD3-x with ITD3, br-SAC-x with ISAC: the same learner without the best response and the native
critic) where given ``twins``.

A seed repeats a run only where the same code computes the same floats: records carry the numerics
fingerprint of the machine and code that made them (:mod:`sb3_br.common.provenance`). Two records of
one seed are paired only when both carry one and it is the same. A row (a variant against its
reference in a setting) with any seed whose two records differ in fingerprint, or lack one (records
made before records stored it), is reported **unpaired**, whole: its seeds are independent draws, the
difference of the two means gets an unpaired bootstrap interval
(:func:`~sb3_br.zoo.lab.differences.unpaired_difference`, each side resampled on its own) and no count of seeds ahead, and its cells say ``unpaired``. Mixing paired
and unpaired seeds within one row would weigh the seeds unequally and state neither interval.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from sb3_br.zoo.lab.differences import (  # noqa: F401  (re-exported: the paired sections' numbers)
    CONFIDENCE,
    MIN_RANK_SEEDS,
    NO_DIFFERENCE,
    PAIRED_REPS,
    PAIRED_SEED,
    POWER,
    TOO_FEW,
    UNPAIRED,
    PairedDifference,
    detectable_difference,
    detectable_unpaired,
    expanded_tail,
    paired_difference,
    unpaired_difference,
)
from sb3_br.zoo.lab.run_summary import RunSummary

Metric = Callable[[RunSummary], "float | None"]


def same_fingerprints(variant: Sequence[RunSummary], reference: Sequence[RunSummary]) -> bool:
    """Whether every seed both have was run with one known numerics fingerprint on both sides: the
    condition for pairing them (a record without a fingerprint pairs with nothing)."""
    ref = {(s.setting, s.seed): s.fingerprint for s in reference}
    return all(s.fingerprint is not None and s.fingerprint == ref[(s.setting, s.seed)]
               for s in variant if (s.setting, s.seed) in ref)


def difference(variant: Sequence[RunSummary], reference: Sequence[RunSummary], metric: Metric,
               reps: int = PAIRED_REPS, seed: int = PAIRED_SEED) -> PairedDifference | None:
    """``variant - reference`` in ``metric`` over the seeds both have: paired where
    :func:`same_fingerprints` holds, else the same seeds as independent draws (:func:`unpaired_difference`)."""
    mine, ref = by_seed(variant, metric), by_seed(reference, metric)
    if same_fingerprints(variant, reference):
        return paired_difference(mine, ref, reps, seed)
    shared = sorted(set(mine) & set(ref))
    return unpaired_difference([mine[s] for s in shared], [ref[s] for s in shared], reps, seed)


def by_seed(summaries: Sequence[RunSummary], metric: Metric) -> dict[int, float]:
    """seed -> the metric of each run (runs whose metric is ``None``, e.g. an old record's AUC, left out)."""
    out: dict[int, float] = {}
    for s in summaries:
        value = metric(s)
        if value is not None and math.isfinite(value):
            out[s.seed] = float(value)
    return out


# The metrics every paired section compares, with how many digits each prints.
SUMMARY_METRICS: dict[str, tuple[Metric, int]] = {
    "final success": (lambda s: s.success_rate, 3),
    "final return": (lambda s: s.team_return, 2),
    "AUC success": (lambda s: s.auc_success, 3),
    "AUC return": (lambda s: s.auc_return, 2),
}


def paired_section(runs: Sequence[RunSummary], reference: str, variants: Sequence[str], settings: Sequence[str],
                   no_success: Sequence[str] = (), metrics: Mapping[str, tuple[Metric, int]] | None = None,
                   titles: Mapping[str, str] | None = None, reps: int = PAIRED_REPS, seed: int = PAIRED_SEED,
                   reference_of: Mapping[str, str] | None = None, twins: Mapping[str, str] | None = None,
                   also: Mapping[str, Sequence[str]] | None = None) -> str:
    """Markdown: per setting, every variant minus ``reference`` on each metric, paired by seed, and what
    the seeds could detect.

    :param runs: the study's recorded runs (``label`` is the variant, ``setting`` the setting)
    :param no_success: settings whose env reports no success: their success metrics are '—'
    :param metrics: name -> (value of a run, digits); default :data:`SUMMARY_METRICS`
    :param titles: variant -> the name to print
    :param reference_of: variant -> the variant it is paired with instead of ``reference`` (e.g. an
        anchored br-SAC-d with br-SAC-d); each such reference gets its own section after the first
    :param twins: best-response variant -> its independent twin (:func:`independent_twins`): a last
        section pairs each with its twin, beside its pairing with ``reference``
    :param also: variant -> other references it is paired with too (the study's ``also_paired_with``:
        e.g. the on-policy rows with the best off-policy one), in a section per such reference
    """
    metrics = SUMMARY_METRICS if metrics is None else metrics
    titles = titles or {}
    reference_of = dict(reference_of or {})
    episodes = sorted({s.final_episodes for s in runs})
    final = ("the final model's evaluation of " + "/".join(map(str, episodes)) + " episodes"
             if all(e > 0 for e in episodes) else "the last evaluations (no final evaluation in some records)")
    main = [(v, reference) for v in variants if v not in reference_of and v != reference]
    body, unpaired = _paired_settings(runs, main, settings, no_success, metrics, titles, reps, seed)
    lines = [
        f"## Paired with {titles.get(reference, reference)}",
        "",
        f"Each cell: the variant minus {titles.get(reference, reference)} on the same seeds (same training and "
        f"evaluation worlds): mean difference [{CONFIDENCE:.0%} paired-bootstrap interval over seeds (expanded "
        f"percentile, for few seeds), {reps} reps, seed {seed}], and the seeds where the variant is ahead. "
        f"'{NO_DIFFERENCE}': the interval contains 0, so the two are not ranked; '{TOO_FEW}': fewer than {MIN_RANK_SEEDS} shared seeds, too few for the "
        f"interval to mean what it says (with no difference at all, n seeds all agree in sign with "
        f"probability 2^(1-n)). Final numbers: {final}; AUC: the area under the curve over every evaluation "
        "point, divided by the run length. detectable: the smallest difference in final success (in the first "
        f"return where the world reports no success) that these seeds detect with {POWER:.0%} power at α = "
        f"{1 - CONFIDENCE:.2f}, from the observed spread of the paired differences.",
        "",
        UNPAIRED_LEGEND,
        "",
        *_unpaired_count(unpaired, len(main) * len(settings)),
    ]
    lines += body
    for other in dict.fromkeys(reference_of[v] for v in variants if v in reference_of):
        members = [v for v in variants if reference_of.get(v) == other]
        body, unpaired = _paired_settings(runs, [(v, other) for v in members], settings, no_success, metrics, titles,
                                          reps, seed)
        lines += [f"## Paired with {titles.get(other, other)}", "",
                  f"As above, with {titles.get(other, other)} as the reference of "
                  + ", ".join(titles.get(v, v) for v in members) + ".", "",
                  *_unpaired_count(unpaired, len(members) * len(settings))]
        lines += body
    for other, members in _second_references(variants, also):
        body, unpaired = _paired_settings(runs, [(v, other) for v in members], settings, no_success, metrics, titles,
                                          reps, seed)
        lines += [f"## Paired with {titles.get(other, other)} too", "", _also_words(other, members, titles), "",
                  *_unpaired_count(unpaired, len(members) * len(settings))]
        lines += body
    pairs = _twin_pairs(variants, twins, reference, reference_of)
    if pairs:
        body, unpaired = _paired_settings(runs, pairs, settings, no_success, metrics, titles, reps, seed,
                                          pair_titles=True)
        lines += ["## Paired with the independent twin", "", _twin_words(pairs, titles) + " Wording as above.", "",
                  *_unpaired_count(unpaired, len(pairs) * len(settings))]
        lines += body
    return "\n".join(lines)


UNPAIRED_LEGEND = (
    f"'{UNPAIRED}': records from different numerics fingerprints (or without one: records made before records "
    "stored it). A seed gives both variants the same worlds, but only the same code on a machine that computes "
    "alike repeats a run, so where any seed's two records differ in fingerprint or lack one, the whole row's seeds "
    "are independent draws: the difference of the two means, with an unpaired bootstrap interval (each variant's "
    "runs resampled on their own, expanded percentile at the smaller side's seeds) and no count of seeds ahead.")

# The independent learner each best-response algorithm adds its model to (the columns' ``algo``).
TWIN_ALGOS = {"br_td3": "itd3", "br_sac": "isac"}


def independent_twins(variants: Sequence[tuple[str, str]]) -> dict[str, str]:
    """Best-response variant -> its independent twin, from ``(name, algorithm)`` pairs in the study's order:
    every ``br_td3`` variant -> the first ``itd3`` variant, every ``br_sac`` one -> the first ``isac``
    one, where the study has that twin (otherwise the variant has none)."""
    first: dict[str, str] = {}
    for name, algo in variants:
        first.setdefault(algo, name)
    return {name: first[TWIN_ALGOS[algo]] for name, algo in variants
            if algo in TWIN_ALGOS and TWIN_ALGOS[algo] in first}


def _second_references(variants: Sequence[str], also: Mapping[str, Sequence[str]] | None
                       ) -> list[tuple[str, list[str]]]:
    """``(other reference, its variants)`` in the study's order, from ``also`` (variant -> other references)."""
    also = also or {}
    return [(other, [v for v in variants if other in also.get(v, ())])
            for other in dict.fromkeys(o for v in variants for o in also.get(v, ()))]


def _also_words(other: str, members: Sequence[str], titles: Mapping[str, str]) -> str:
    """The legend of a second reference's section."""
    return (f"As above, with {titles.get(other, other)} as another reference of "
            + ", ".join(titles.get(v, v) for v in members) + ", beside their pairing with the study's reference.")


def _twin_pairs(variants: Sequence[str], twins: Mapping[str, str] | None, reference: str,
                reference_of: Mapping[str, str] | None = None) -> list[tuple[str, str]]:
    """``(variant, twin)`` for every variant with a twin that is not already its reference."""
    reference_of = reference_of or {}
    return [(v, twins[v]) for v in variants if twins and v in twins and reference_of.get(v, reference) != twins[v]]


def _twin_words(pairs: Sequence[tuple[str, str]], titles: Mapping[str, str]) -> str:
    """The twin section's legend: who is paired with whom."""
    by_twin: dict[str, list[str]] = {}
    for variant, twin in pairs:
        by_twin.setdefault(twin, []).append(titles.get(variant, variant))
    which = "; ".join(f"{', '.join(members)} minus {titles.get(twin, twin)}" for twin, members in by_twin.items())
    return (f"Each best-response variant minus its independent twin, the same learner without the best response and "
            f"the native critic, on the same seeds: {which}.")


def _unpaired_count(unpaired: int, rows: int) -> list[str]:
    """The line that says how many of a section's rows are unpaired (none where all are paired)."""
    if not unpaired:
        return []
    share = "every row" if unpaired == rows else f"{unpaired} of {rows} rows"
    return [f"Unpaired here: {share} (records from different numerics fingerprints, or without one).", ""]


def _paired_settings(runs: Sequence[RunSummary], pairs: Sequence[tuple[str, str]], settings: Sequence[str],
                     no_success: Sequence[str], metrics: Mapping[str, tuple[Metric, int]], titles: Mapping[str, str],
                     reps: int, seed: int, pair_titles: bool = False) -> tuple[list[str], int]:
    """The per-setting tables of ``(variant, reference)`` pairs (:func:`paired_section`) and how many of
    their rows are unpaired (:func:`same_fingerprints`).

    :param pair_titles: name each row ``variant − reference`` (pairs with several references) instead of ``variant``
    """
    lines: list[str] = []
    unpaired = 0
    references = list(dict.fromkeys(ref for _, ref in pairs))
    for setting in settings:
        mine = [s for s in runs if s.setting == setting]
        lines += [f"### {setting}", ""]
        if not any(s.label in references for s in mine):
            lines += [f"No recorded run of {', '.join(titles.get(r, r) for r in references)} in {setting} yet.", ""]
            continue
        names = [m for m in metrics if not (setting in no_success and _reads_success(m))]
        # Where no run succeeded in its final evaluation, success cannot separate anything: the
        # detectable difference is stated in the first other metric (the return), as for a world
        # without a success flag.
        none_succeeded = "final success" in names and not any(s.success_rate for s in mine)
        headline = next(m for m in names if not (none_succeeded and _reads_success(m)))
        lines += ["| variant | " + " | ".join(names) + " | detectable |", "|---|" + "---|" * (len(names) + 1)]
        detectables = []
        for variant, reference in pairs:
            var_runs = [s for s in mine if s.label == variant]
            ref_runs = [s for s in mine if s.label == reference]
            diffs = {name: (difference(var_runs, ref_runs, metrics[name][0], reps, seed), metrics[name][1])
                     for name in names}
            unpaired += _is_unpaired(diffs)
            title = titles.get(variant, variant)
            if pair_titles:
                title += f" − {titles.get(reference, reference)}"
            row, detect = _table_row(title, diffs, headline)
            lines.append(row)
            if detect is not None:
                detectables.append(detect)
        if none_succeeded:
            lines += ["", f"No run in {setting} succeeded in its final evaluation: final success cannot tell the "
                          f"variants apart there, and the detectable difference is stated in {headline}."]
        if detectables:
            lines += ["", f"In {setting}, differences in {headline} smaller than about {np.median(detectables):.3g} "
                          "(the median detectable difference of the rows) go undetected with these seeds."]
        lines.append("")
    return lines, unpaired


def _reads_success(metric: str) -> bool:
    """Whether the metric named ``metric`` is computed from the success flags (final and AUC success, and
    the trap study's seeds in the global basin, a share of successful final episodes): one that cannot
    separate runs where none succeeded."""
    return "success" in metric or "global basin" in metric


def _is_unpaired(diffs: Mapping[str, tuple[PairedDifference | None, int]]) -> bool:
    """Whether any of a row's comparisons is unpaired (the row is then marked so)."""
    return any(diff is not None and not diff.paired for diff, _ in diffs.values())


def _table_row(title: str, diffs: Mapping[str, tuple[PairedDifference | None, int]],
               headline: str) -> tuple[str, float | None]:
    """One variant's Markdown row (each metric's difference, then the detectable difference in
    ``headline``) and that detectable difference (``None`` where there is none)."""
    cells = ["—" if diff is None else diff.text(digits) for diff, digits in diffs.values()]
    diff, digits = diffs[headline]
    detect = diff.detectable if diff is not None and math.isfinite(diff.detectable) else None
    shown = "—" if detect is None else f"{detect:.{digits}f}"
    return f"| {title} | " + " | ".join(cells) + f" | {shown} |", detect


def _per_seed_over_settings(runs: Sequence[RunSummary], settings: Sequence[str], metric: Metric) -> list[dict[int, float]]:
    """Per setting, seed -> the metric of the runs in it."""
    return [by_seed([s for s in runs if s.setting == setting], metric) for setting in settings]


def across_settings(variant: Sequence[RunSummary], reference: Sequence[RunSummary], settings: Sequence[str],
                    metric: Metric) -> dict[int, float]:
    """seed -> the mean over ``settings`` of ``variant - reference`` in that seed's runs, for the seeds
    both have in every one of the settings (each setting weighs the same).

    A seed's runs in two settings are separate runs, so the per-seed means are independent across seeds
    and the bootstrap over seeds (:func:`paired_difference`) stays valid for them.
    """
    mine, ref = _per_seed_over_settings(variant, settings, metric), _per_seed_over_settings(reference, settings, metric)
    per_setting = [{seed: m[seed] - r[seed] for seed in set(m) & set(r)} for m, r in zip(mine, ref)]
    if not per_setting:
        return {}
    seeds = sorted(set.intersection(*(set(d) for d in per_setting)))
    return {seed: float(np.mean([d[seed] for d in per_setting])) for seed in seeds}


def across_settings_difference(variant: Sequence[RunSummary], reference: Sequence[RunSummary],
                               settings: Sequence[str], metric: Metric, reps: int = PAIRED_REPS,
                               seed: int = PAIRED_SEED) -> PairedDifference | None:
    """``variant - reference`` over ``settings`` (:func:`across_settings`), paired by seed where
    :func:`same_fingerprints` holds in every setting; else each side's per-seed mean over the settings,
    on the same seeds, as independent draws (:func:`unpaired_difference`)."""
    per_seed = across_settings(variant, reference, settings, metric)
    if not per_seed:
        return None
    chosen = [s for s in variant if s.setting in settings]
    if same_fingerprints(chosen, [s for s in reference if s.setting in settings]):
        return paired_difference(per_seed, dict.fromkeys(per_seed, 0.0), reps, seed)
    mine, ref = _per_seed_over_settings(variant, settings, metric), _per_seed_over_settings(reference, settings, metric)
    return unpaired_difference([float(np.mean([m[k] for m in mine])) for k in per_seed],
                               [float(np.mean([r[k] for r in ref])) for k in per_seed], reps, seed)


def across_settings_section(runs: Sequence[RunSummary], reference: str, variants: Sequence[str],
                            metrics: Mapping[str, tuple[Metric, int, Sequence[str]]],
                            titles: Mapping[str, str] | None = None, reps: int = PAIRED_REPS,
                            seed: int = PAIRED_SEED, twins: Mapping[str, str] | None = None,
                            also: Mapping[str, Sequence[str]] | None = None) -> str:
    """Markdown: every variant minus ``reference`` over several settings at once, paired by seed
    (:func:`across_settings_difference`), with the detectable difference in the last metric.

    :param metrics: name -> (value of a run, digits, the settings it is averaged over)
    :param titles: variant -> the name to print
    :param twins: best-response variant -> its independent twin: a second table pairs each with its twin
    :param also: variant -> other references it is paired with too (:func:`paired_section`)
    """
    titles = titles or {}
    ref = titles.get(reference, reference)
    names = list(metrics)
    main = [(v, reference) for v in variants if v != reference]
    rows, unpaired = _across_rows(runs, main, metrics, titles, reps, seed)
    lines = [
        f"## Paired with {ref}, over the settings",
        "",
        f"Each cell: per seed, the variant minus {ref} in each setting, averaged over the settings (each the same "
        "weight), then the mean of those per-seed values over the seeds both have in every setting, with the "
        "interval, the seeds ahead and the wording of the per-setting tables. "
        + " ".join(f"{name}: over {', '.join(metrics[name][2])}." for name in names)
        + f" detectable: as above, in {names[-1]}. Unpaired where any seed's two records differ in fingerprint "
        "in any of the settings (or lack one): then each variant's per-seed means over the settings, as "
        "independent draws.",
        "",
        *_unpaired_count(unpaired, len(main)),
        "| variant | " + " | ".join(names) + " | detectable |",
        "|---|" + "---|" * (len(names) + 1),
        *rows,
        "",
    ]
    for other, members in _second_references(variants, also):
        rows, unpaired = _across_rows(runs, [(v, other) for v in members], metrics, titles, reps, seed)
        lines += [f"## Paired with {titles.get(other, other)} too, over the settings", "",
                  _also_words(other, members, titles) + " Over the settings as above.", "",
                  *_unpaired_count(unpaired, len(members)),
                  "| variant | " + " | ".join(names) + " | detectable |", "|---|" + "---|" * (len(names) + 1),
                  *rows, ""]
    pairs = _twin_pairs(variants, twins, reference)
    if pairs:
        rows, unpaired = _across_rows(runs, pairs, metrics, titles, reps, seed, pair_titles=True)
        lines += ["## Paired with the independent twin, over the settings", "",
                  _twin_words(pairs, titles) + " Over the settings as above.", "",
                  *_unpaired_count(unpaired, len(pairs)),
                  "| variant | " + " | ".join(names) + " | detectable |", "|---|" + "---|" * (len(names) + 1),
                  *rows, ""]
    return "\n".join(lines)


def _across_rows(runs: Sequence[RunSummary], pairs: Sequence[tuple[str, str]],
                 metrics: Mapping[str, tuple[Metric, int, Sequence[str]]], titles: Mapping[str, str], reps: int,
                 seed: int, pair_titles: bool = False) -> tuple[list[str], int]:
    """The over-settings rows of ``(variant, reference)`` pairs and how many are unpaired."""
    names = list(metrics)
    rows, unpaired = [], 0
    for variant, reference in pairs:
        var_runs = [s for s in runs if s.label == variant]
        ref_runs = [s for s in runs if s.label == reference]
        diffs = {name: (across_settings_difference(var_runs, ref_runs, metrics[name][2], metrics[name][0], reps, seed),
                        metrics[name][1]) for name in names}
        unpaired += _is_unpaired(diffs)
        title = titles.get(variant, variant) + (f" − {titles.get(reference, reference)}" if pair_titles else "")
        rows.append(_table_row(title, diffs, names[-1])[0])
    return rows, unpaired
